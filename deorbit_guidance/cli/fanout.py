"""The one work-distribution helper of the CLI: jobs in worker processes, a few at a time.

    fan_out(jobs, target, n_workers, timeout_s=..., on_done=..., on_message=..., on_tick=...)

Each job runs `target(send, *job.args)` in a worker process of its own (fork where available, so
the workers run the code the parent has imported), at most `n_workers` at a time, in the order
given. In the worker SIGINT is ignored (the parent handles Ctrl-C and stops the workers) and
SIGTERM ends it; `send(*msg)` posts a message to the parent (`on_message(job, msg)`), the
target's return value is the job's result. In the parent, as each job ends (in the order they
end), `on_done(job, outcome, value)` gets:

    "result"    value = what the target returned
    "error"     value = "Type: message" of the exception the target raised
    "died"      value = the worker's exit code (it ended without a result)
    "timeout"   value = None: the job ran longer than timeout_s of wall time and was killed

`job.age_s` is its wall time so far, `job.wall_s` the wall time at its end (when it was found
finished or timed out), `job.state` a dict for the caller's bookkeeping.
`on_tick(running_jobs)` is called after each poll (at least every poll_s). A KeyboardInterrupt
(or any exception) in the parent stops the running workers and propagates.
"""
from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import signal
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional


@dataclass
class Job:
    """One unit of work: `target(send, *args)` in a worker; `name` names the process."""
    key: Any
    args: tuple = ()
    name: str = ""
    state: dict = field(default_factory=dict)
    start: float = 0.0
    wall_s: float = 0.0            # its wall time when it ended (set before on_done)
    _proc: Any = None
    _conn: Any = None
    _eof: bool = False
    _result: Optional[tuple] = None

    @property
    def age_s(self) -> float:
        return time.monotonic() - self.start


def _context():
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def _worker(target, args, conn):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def send(*msg):
        try:
            conn.send(("msg", msg))
        except OSError:
            pass
    try:
        value = target(send, *args)
        conn.send(("result", value))
    except BaseException as exc:  # the parent reports it
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:
            pass
    finally:
        conn.close()


def _stop(job: Job, grace_s: float = 5.0):
    """SIGTERM, then SIGKILL after grace_s."""
    if job._proc.is_alive():
        job._proc.terminate()
    job._proc.join(timeout=grace_s)
    if job._proc.is_alive():
        job._proc.kill()
        job._proc.join(timeout=grace_s)


def _drain(job: Job, on_message):
    """Reads what the worker sent; sets job._result on its last message, job._eof at EOF."""
    try:
        while job._result is None and not job._eof and job._conn.poll():
            kind, payload = job._conn.recv()
            if kind == "msg":
                if on_message is not None:
                    on_message(job, payload)
            else:
                job._result = (kind, payload)
    except (EOFError, OSError):
        job._eof = True


def fan_out(jobs, target: Callable, n_workers: int, *, timeout_s: float,
            on_done: Callable, on_message: Optional[Callable] = None,
            on_tick: Optional[Callable] = None, poll_s: float = 1.0) -> None:
    """Runs `jobs` (see the module doc); returns when every job has ended."""
    ctx = _context()
    pending = list(jobs)
    running: list = []
    try:
        while pending or running:
            while pending and len(running) < max(1, n_workers):
                job = pending.pop(0)
                rx, tx = ctx.Pipe(duplex=False)
                job._proc = ctx.Process(target=_worker, args=(target, job.args, tx),
                                        name=job.name or None, daemon=True)
                job.start = time.monotonic()
                job._proc.start()
                tx.close()
                job._conn = rx
                running.append(job)
            waitables = [j._conn for j in running if not j._eof] + [j._proc.sentinel for j in running]
            mp.connection.wait(waitables, timeout=poll_s)
            for job in list(running):
                _drain(job, on_message)
                age = job.age_s
                if job._result is not None:
                    job._proc.join(timeout=10.0)
                    if job._proc.is_alive():
                        job._proc.kill()
                    outcome, value = job._result
                elif not job._proc.is_alive():
                    _drain(job, on_message)             # it may have just sent its result
                    if job._result is not None:
                        continue                        # handled in the next round
                    outcome, value = "died", job._proc.exitcode
                elif age > timeout_s:
                    outcome, value = "timeout", None
                    _stop(job)
                else:
                    continue
                job.wall_s = age
                job._conn.close()
                running.remove(job)
                on_done(job, outcome, value)
            if on_tick is not None and running:
                on_tick(list(running))
    finally:
        for job in running:                  # interrupted: stop the workers still running
            if job._proc.is_alive():
                job._proc.terminate()
        for job in running:
            job._proc.join(timeout=5.0)
            if job._proc.is_alive():
                job._proc.kill()
                job._proc.join(timeout=5.0)

"""The CLI's work distribution on dask.distributed: jobs in worker processes, a few at a time.

    fan_out(jobs, target, n_workers, timeout_s=..., on_done=..., on_message=..., on_tick=...,
            scheduler=None)

The jobs are tasks of dask.distributed (montecarlo.distributed: a LocalCluster of `n_workers`
single-threaded worker processes, or the workers of an existing `scheduler`), the engine of
`deorbit montecarlo` too. In its task each job runs `target(send, *job.args)` in a process of
its own, forked from the worker (so a job that crashes, exits or hangs takes only that process
with it, and is killed after timeout_s): SIGINT is ignored there (the parent handles Ctrl-C),
SIGTERM ends it. `send(*msg)` posts a message to the parent (`on_message(job, msg)`, through
the scheduler's event log; every message reaches the parent before its job's end); the
target's return value is the job's result. In the parent, as each job ends (in the order they
end), `on_done(job, outcome, value)` gets:

    "result"    value = what the target returned
    "error"     value = "Type: message" of the exception the target raised
    "died"      value = the job process's exit code (it ended without a result)
    "timeout"   value = None: the job ran longer than timeout_s of wall time and was killed

`job.age_s` is its wall time so far (from its start on a worker), `job.wall_s` the wall time at
its end, `job.state` a dict for the caller's bookkeeping. `on_tick(running_jobs)` is called
after each poll (at least every poll_s) with the jobs that have started. A KeyboardInterrupt (or
any exception) in the parent cancels the jobs, closes the cluster and propagates.
"""
from __future__ import annotations

import itertools
import multiprocessing as mp
import multiprocessing.connection
import os
import queue
import signal
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from deorbit_guidance.montecarlo.distributed import open_client

KILL_GRACE_S = 5.0


@dataclass
class Job:
    """One unit of work: `target(send, *args)` in a worker; `name` names the process."""
    key: Any
    args: tuple = ()
    name: str = ""
    state: dict = field(default_factory=dict)
    start: float = 0.0
    wall_s: float = 0.0            # its wall time when it ended (set before on_done)
    started: bool = False

    @property
    def age_s(self) -> float:
        return time.monotonic() - self.start if self.started else 0.0


def _die_with_parent():
    """Linux: the job process gets SIGTERM when its worker dies (no orphans)."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _job_process(target, args, conn):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()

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


def _kill(proc, grace_s=KILL_GRACE_S):
    if proc.is_alive():
        proc.terminate()
    proc.join(timeout=grace_s)
    if proc.is_alive():
        proc.kill()
        proc.join(timeout=grace_s)


def _supervise(target, args, timeout_s, topic, index, name):
    """The dask task of one job (in a worker): fork the job process, forward its messages as
    events, enforce the timeout; returns (outcome, value, messages sent, wall s)."""
    from distributed import get_worker
    worker = get_worker()
    # dask runs its workers as daemonic processes, which multiprocessing forbids to have
    # children; the job process is reaped here (joined, killed on timeout, PDEATHSIG).
    me = mp.current_process()
    if me.daemon:
        me._config["daemon"] = False           # noqa: SLF001 - multiprocessing has no API for it
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    rx, tx = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_job_process, args=(target, args, tx), name=name or None, daemon=True)
    t0 = time.monotonic()
    worker.log_event(topic, (index, "start", None))
    proc.start()
    tx.close()
    sent, result, eof = [], None, False
    try:
        while True:
            ready = mp.connection.wait([rx, proc.sentinel], timeout=0.2)
            if rx in ready and not eof:
                try:
                    while rx.poll():
                        kind, payload = rx.recv()
                        if kind == "msg":
                            sent.append(payload)
                            worker.log_event(topic, (index, "msg", (len(sent), payload)))
                        else:
                            result = (kind, payload)
                            break
                except (EOFError, OSError):
                    eof = True
            if result is not None:
                proc.join(timeout=10.0)
                if proc.is_alive():
                    proc.kill()
                break
            if not proc.is_alive() and (eof or not rx.poll()):
                proc.join()
                result = ("died", proc.exitcode)
                break
            if time.monotonic() - t0 > timeout_s:
                _kill(proc)
                result = ("timeout", None)
                break
    finally:
        if proc.is_alive():
            _kill(proc)
        rx.close()
    return result[0], result[1], sent, time.monotonic() - t0


def fan_out(jobs, target: Callable, n_workers: int, *, timeout_s: float,
            on_done: Callable, on_message: Optional[Callable] = None,
            on_tick: Optional[Callable] = None, poll_s: float = 1.0,
            scheduler: Optional[str] = None) -> None:
    """Runs `jobs` (see the module doc); returns when every job has ended."""
    jobs = list(jobs)
    if not jobs:
        return
    topic = f"fanout-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    events: queue.Queue = queue.Queue()
    with open_client(workers=max(1, min(int(n_workers), len(jobs))), scheduler=scheduler) as client:
        client.subscribe_topic(topic, lambda ev: events.put(ev[1]))
        futures = {}
        for i, job in enumerate(jobs):
            fut = client.submit(_supervise, target, job.args, float(timeout_s), topic, i, job.name,
                                key=f"{topic}-{i}", pure=False, retries=0, priority=-i)
            futures[fut] = i
        delivered = {i: 0 for i in range(len(jobs))}
        running: dict = {}
        ended: set = set()
        backlog: list = []
        cap = max(1, sum(client.nthreads().values()))
        pending = set(futures)
        try:
            from distributed import wait
            while pending:
                try:
                    done_now, _ = wait(list(pending), timeout=poll_s, return_when="FIRST_COMPLETED")
                except TimeoutError:                # nothing finished within poll_s
                    done_now = set()
                _drain(events, backlog, cap, jobs, running, delivered, ended, on_message)
                for fut in sorted(done_now, key=lambda f: futures[f]):
                    pending.discard(fut)
                    i = futures[fut]
                    job = jobs[i]
                    try:
                        outcome, value, sent, wall = fut.result()
                    except Exception as exc:  # the worker itself died or the task failed
                        outcome, value, sent, wall = "died", None, [], job.age_s
                        value = f"{type(exc).__name__}: {exc}"
                    if not job.started:
                        job.started, job.start = True, time.monotonic() - wall
                    for n, msg in zip(itertools.count(1), sent, strict=False):
                        if n > delivered[i]:
                            delivered[i] = n
                            if on_message is not None:
                                on_message(job, msg)
                    job.wall_s = wall
                    running.pop(i, None)
                    ended.add(i)
                    fut.release()
                    on_done(job, outcome, value)
                if on_tick is not None and running:
                    on_tick(list(running.values()))
        finally:
            for fut in pending:
                fut.cancel()
            try:
                client.unsubscribe_topic(topic)
            except Exception:
                pass


def _drain(events, backlog, cap, jobs, running, delivered, ended, on_message):
    """Deliver the events (start, messages) that arrived, in order, at most once each. A job's
    start is held back while `cap` jobs are running in the parent's view (a worker can report
    its next job before the parent has seen the completion of its last one)."""
    while True:
        try:
            backlog.append(events.get_nowait())
        except queue.Empty:
            break
    keep, held = [], set()
    for ev in backlog:
        i, kind, payload = ev
        job = jobs[i]
        if i in ended:
            continue
        if i in held or (i not in running and (kind != "start" or len(running) >= cap)):
            held.add(i)
            keep.append(ev)
            continue
        if kind == "start":
            if not job.started:
                job.started, job.start = True, time.monotonic()
            running[i] = job
        elif kind == "msg":
            n, msg = payload
            if n == delivered[i] + 1:
                delivered[i] = n
                if on_message is not None:
                    on_message(job, msg)
    backlog[:] = keep

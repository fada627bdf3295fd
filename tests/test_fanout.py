"""cli.fanout: every job ends exactly once with its outcome (result, error, died, timeout), messages
reach the parent before the job's end, at most n_workers run at a time."""
import os
import time

from deorbit_guidance.cli.fanout import Job, fan_out


def _target(send, kind, x):
    send("started", x, os.getpid())
    if kind == "ok":
        send("half", x / 2)
        return x * x
    if kind == "raise":
        raise ValueError(f"bad {x}")
    if kind == "exit":
        os._exit(3)
    time.sleep(60)                         # "hang": killed by the timeout


def _run(jobs, n_workers=2, timeout_s=20.0):
    done, messages, ticks = [], {}, []
    active, most = set(), [0]        # jobs seen started and not yet ended (the parent's view)

    def on_done(job, outcome, value):
        done.append((job.key, outcome, value, job.wall_s))
        active.discard(job.key)

    def on_message(job, msg):
        messages.setdefault(job.key, []).append(msg)
        active.add(job.key)
        most[0] = max(most[0], len(active))

    fan_out(jobs, _target, n_workers, timeout_s=timeout_s, on_done=on_done,
            on_message=on_message, on_tick=lambda running: ticks.append(len(running)),
            poll_s=0.05)
    assert 1 <= most[0] <= n_workers and all(n <= n_workers for n in ticks)
    return done, messages, ticks


def test_outcomes_and_messages():
    jobs = [Job("a", ("ok", 3.0)), Job("b", ("raise", 1.0)), Job("c", ("exit", 2.0)),
            Job("d", ("ok", 5.0))]
    done, messages, _ = _run(jobs)
    by = {k: (o, v) for k, o, v, _ in done}
    assert sorted(by) == ["a", "b", "c", "d"] and len(done) == 4
    assert by["a"] == ("result", 9.0) and by["d"] == ("result", 25.0)
    assert by["b"] == ("error", "ValueError: bad 1.0")
    assert by["c"] == ("died", 3)
    assert messages["a"][0][:2] == ("started", 3.0) and messages["a"][1] == ("half", 1.5)
    assert len({messages[k][0][2] for k in "abcd"}) == 4          # one process per job
    assert all(w >= 0.0 for *_, w in done)


def test_timeout_kills_the_worker():
    t0 = time.monotonic()
    done, messages, _ = _run([Job("slow", ("hang", 0.0)), Job("fast", ("ok", 2.0))],
                             n_workers=1, timeout_s=0.5)
    assert [(k, o) for k, o, _, _ in done] == [("slow", "timeout"), ("fast", "result")]
    assert 0.5 <= done[0][3] < 5.0 and time.monotonic() - t0 < 20.0
    pid = messages["slow"][0][2]
    try:
        os.kill(pid, 0)
        alive = True
    except ProcessLookupError:
        alive = False
    assert not alive

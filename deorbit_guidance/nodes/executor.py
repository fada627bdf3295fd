"""The executor every process of the loop spins: rclpy's EventsExecutor where it exists.

The loop is message-bound (issue 17): with SingleThreadedExecutor each spin rebuilds the wait set
in Python, which cost about half the CPU of every node per 1 Hz step; the EventsExecutor
(rclpy.experimental, C++) dispatches each ready entity directly. `DEORBIT_EXECUTOR=single`
selects the SingleThreadedExecutor (for comparison in `deorbit bench`, or if a user's rclpy
lacks the EventsExecutor, which it then falls back to anyway).
"""
from __future__ import annotations

import os

EXECUTOR_ENV = "DEORBIT_EXECUTOR"
KINDS = ("events", "single")


def executor_kind() -> str:
    """'events' or 'single', from DEORBIT_EXECUTOR (default events; ValueError if unknown)."""
    kind = os.environ.get(EXECUTOR_ENV, "events").strip().lower() or "events"
    if kind not in KINDS:
        raise ValueError(f"{EXECUTOR_ENV} must be one of {', '.join(KINDS)}, got {kind!r}")
    return kind


def make_executor(context=None):
    """A new executor of `executor_kind()` on `context` (rclpy's default context if None)."""
    from rclpy.executors import SingleThreadedExecutor
    if executor_kind() == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:           # an rclpy without it (before Jazzy's backport)
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_shutdown(node):
    """Spin `node` on a new executor until its context shuts down (a signal, or shutdown()).
    spin_once in a loop, not spin(): the EventsExecutor's spin() (Jazzy) ignores signals and
    keeps other Python threads (the guidance node's solve) from running."""
    import rclpy
    executor = make_executor(node.context)
    executor.add_node(node)
    while rclpy.ok(context=node.context):
        executor.spin_once(timeout_sec=0.1)

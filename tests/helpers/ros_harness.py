"""Test harness for node-level DDS tests: isolated domain, child processes, a probe node.

    with RosProbe(tmp_path, offset=3) as probe:     # own rclpy Context in a unique domain
        child = probe.start("guidance", [sys.executable, "-m", "..."])
        probe.wait(lambda: pub.get_subscription_count() > 0, 20, "guidance matched")

Everything waits on a condition (matching, a message), never on a fixed sleep.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from domains import domain_id

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable
__all__ = ["PY", "REPO", "Child", "RosProbe", "domain_id", "ros_env"]


def ros_env(tmp_path, domain: int) -> dict:
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(Path(tmp_path) / "ros_log"), PYTHONUNBUFFERED="1")
    return env


class Child:
    def __init__(self, name, cmd, env, log_path, cwd=REPO):
        self.name, self.log_path = name, Path(log_path)
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=self._log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout=10.0):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class RosProbe:
    """An rclpy node of the test in its own Context/domain, plus the child processes."""

    def __init__(self, tmp_path, offset=0):
        self.tmp = Path(tmp_path)
        self.domain = domain_id(offset)
        self.env = ros_env(tmp_path, self.domain)
        self.children: list[Child] = []

    def __enter__(self):
        for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            os.environ[k] = self.env[k]
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=self.domain)
        self.node = rclpy.create_node(f"test_probe_{os.getpid()}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        return self

    def __exit__(self, *exc):
        for c in reversed(self.children):
            c.stop()
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)
        return False

    def start(self, name, cmd) -> Child:
        c = Child(name, cmd, self.env, self.tmp / f"{name}.log")
        self.children.append(c)
        return c

    def spin(self, seconds=0.05):
        self.executor.spin_once(timeout_sec=seconds)

    def wait(self, cond, timeout_s, what, children=None):
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                logs = "\n".join(f"--- {c.name} (rc {c.proc.poll()}) ---\n{c.text()}"
                                 for c in self.children)
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}\n{logs}")
            for c in (children or []):
                if c.proc.poll() is not None:
                    raise AssertionError(f"{c.name} exited ({c.proc.returncode}) while waiting "
                                         f"for {what}:\n{c.text()}")
            self.spin(0.05)

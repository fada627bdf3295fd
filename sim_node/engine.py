"""The plant's engine controller: which command the engine obeys in each step.

It accepts only commands that pass `interfaces.check_command` and holds the last valid one.
"""
from __future__ import annotations

from deorbit_guidance.interfaces import Command, check_command


class CommandHolder:
    """The plant's command logic: accept valid commands, hold the last valid one."""

    def __init__(self):
        self.current: Command | None = None
        self.rejected = 0
        self.last_reason = ""

    def offer(self, cmd: Command) -> str | None:
        reason = check_command(cmd)
        if reason is None:
            self.current = cmd
        else:
            self.rejected += 1
            self.last_reason = reason
        return reason

    def controls(self, t_s: float):
        """(engine_on, direction or None, switch_after_s) for a step starting at t_s.

        A command answers the state at its stamp; held past it, a switch that has already
        happened is applied and the remaining time to a later switch is shortened.
        """
        c = self.current
        if c is None:
            return False, None, -1.0
        on, sw = bool(c.engine_on), float(c.switch_after_s)
        elapsed = t_s - c.stamp_s
        if elapsed > 0.0 and sw >= 0.0:
            if sw <= elapsed:
                on, sw = not on, -1.0
            else:
                sw -= elapsed
        return on, tuple(float(x) for x in c.direction), sw

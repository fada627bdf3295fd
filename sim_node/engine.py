"""The plant's engine controller: which command the engine obeys, and when it must not.

A command answers the state stamped `stamp_s` and is good for `hold_s` from that stamp and
never longer. It is accepted only if `interfaces.check_command` passes and it is not older
than the one held. When no fresh valid command covers a moment of a step, the engine takes
the safe action for the rest of the step (default: engine off) and the step counts as a
command timeout, split by phase: `timeouts_burning` when the expired command would have
kept (or turned) the engine on, `timeouts_coasting` otherwise. The sim node and the
in-process loop (deorbit_guidance.closed_loop.fly) both step the plant through `step_plant`,
so they apply the same rule.
"""
from __future__ import annotations

import math

from deorbit_guidance.interfaces import Command, check_command

SAFE_ACTIONS = ("engine_off", "hold_last")
"""engine_off (default): no thrust without a fresh command. hold_last: the old behaviour,
the last valid command held however old it is (unsafe; kept only for comparisons)."""
EXPIRY_TOL_S = 1e-6      # stamps carry ns: a command covering a step to within this covers it


class CommandHolder:
    """The plant's command logic: accept valid commands, obey one only while it is fresh."""

    def __init__(self, safe_action: str = "engine_off"):
        if safe_action not in SAFE_ACTIONS:
            raise ValueError(f"safe_action must be one of {', '.join(SAFE_ACTIONS)}, got {safe_action!r}")
        self.safe_action = safe_action
        self.current: Command | None = None
        self.rejected = 0
        self.stale = 0                 # valid commands older than the one held (out of order)
        self.last_reason = ""
        self.timeouts_burning = 0      # steps cut short while the engine was (to be) on
        self.timeouts_coasting = 0     # steps without a fresh command while coasting
        self.last_timeout_s: float | None = None
        self.last_step_fresh = False   # the last step ran on a fresh command throughout
        self.firing = False            # the engine at the end of the last step (step_plant)

    @property
    def command_timeouts(self) -> int:
        return self.timeouts_burning + self.timeouts_coasting

    def counts(self) -> dict:
        """The counters, for the run report and the published status."""
        return {"command_timeouts": self.command_timeouts, "timeouts_burning": self.timeouts_burning,
                "timeouts_coasting": self.timeouts_coasting, "rejected_commands": self.rejected,
                "stale_commands": self.stale, "safe_action": self.safe_action}

    def offer(self, cmd: Command) -> str | None:
        """Take `cmd` if usable; else count it and return the reason."""
        reason = check_command(cmd)
        if reason is None and self.current is not None and cmd.stamp_s < self.current.stamp_s:
            self.stale += 1
            return (f"command for t = {cmd.stamp_s:.3f} s is older than the held one "
                    f"(t = {self.current.stamp_s:.3f} s)")
        if reason is None:
            self.current = cmd
        else:
            self.rejected += 1
            self.last_reason = reason
        return reason

    # --- what the engine does ----------------------------------------------------------------
    def valid_until_s(self) -> float:
        """End of the held command's validity (-inf with none, inf for hold_last)."""
        c = self.current
        if c is None:
            return -math.inf
        if self.safe_action == "hold_last":
            return math.inf
        return c.stamp_s + c.hold_s

    @staticmethod
    def _at(c: Command, t_s: float):
        """The command's (engine_on, switch_after_s) seen from t_s: a switch that has
        already happened is applied, the time to a later one shortened."""
        on, sw = bool(c.engine_on), float(c.switch_after_s)
        elapsed = t_s - c.stamp_s
        if elapsed > 0.0 and sw >= 0.0:
            if sw <= elapsed:
                on, sw = not on, -1.0
            else:
                sw -= elapsed
        return on, sw

    def controls(self, t_s: float):
        """(engine_on, direction or None, switch_after_s) at t_s; the safe action (engine
        off) when no fresh command covers t_s. Counts nothing (see segments)."""
        c = self.current
        if c is None or self.valid_until_s() <= t_s + EXPIRY_TOL_S:
            return False, None, -1.0
        on, sw = self._at(c, t_s)
        return on, tuple(float(x) for x in c.direction), sw

    def segments(self, t_s: float, dt_s: float) -> list:
        """The step [t_s, t_s + dt_s) as [(duration_s, engine_on, direction, switch_after_s)]:
        the held command while it is fresh, then the safe action; a step that needs the
        safe action is counted as one command timeout (burning or coasting)."""
        c = self.current
        until = self.valid_until_s()
        if c is None or until <= t_s + EXPIRY_TOL_S:
            self._timeout(t_s, c)
            return [(dt_s, False, None, -1.0)]
        on, sw = self._at(c, t_s)
        d = tuple(float(x) for x in c.direction)
        good = until - t_s
        if good >= dt_s - EXPIRY_TOL_S:
            self.last_step_fresh = True
            return [(dt_s, on, d, sw)]
        self._timeout(until, c)
        return [(good, on, d, sw if sw < good else -1.0), (dt_s - good, False, None, -1.0)]

    def _timeout(self, at_s: float, c: Command | None):
        self.last_step_fresh = False
        self.last_timeout_s = at_s
        burning = c is not None and self._at(c, at_s)[0]
        if burning:
            self.timeouts_burning += 1
        else:
            self.timeouts_coasting += 1


def step_plant(plant, holder: CommandHolder, dt_s: float):
    """Advance `plant` by dt_s under `holder`'s command (cut to the safe action where the
    command is not fresh); returns the last StepResult."""
    res = None
    for dur, on, d, sw in holder.segments(plant.t_s, dt_s):
        if dur <= 0.0:
            continue
        res = plant.advance(dur, on, d, sw)
        holder.firing = (not on) if 0.0 <= sw < dur else on      # the engine at the segment's end
        if plant.done:
            break
    return res

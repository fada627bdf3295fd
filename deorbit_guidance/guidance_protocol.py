"""The guidance contract: what every guidance kind offers the loops, nodes, replay and Monte Carlo.

The optimal (guidance.Guidance), convex (convex.ConvexGuidance) and Shuttle-style
(shuttle.ShuttleGuidance) guidance derive from `GuidanceBase`, and so do test doubles and
wrappers (`GuidanceWrapper`). Callers use these members and never probe for others: a kind
without restarts says so (`can_resume` False), one without a drawable plan leaves `plan` None.
A guidance's state between cycles is its own; the `Plan` values it hands out are read, not
written, by its callers.
"""
from __future__ import annotations

import abc
from typing import Any

import numpy as np

from .interfaces import GuidanceOutput, Phase


class GuidanceBase(abc.ABC):
    """One vehicle's guidance across cycles: `update(state)` -> the command for the next hold.

    Attributes every kind keeps (explicit defaults, set by __init__):
      config          the GuidanceConfig it flies
      plan            the plan flown now, with arcs and directions (None: none, or not drawable)
      first_plan      the first plan (reports: planned EI time, burn, propellant)
      target_point    unit vector of the site at the landing time, fixed at the first plan
      plan_id         increments with every adopted plan (0: none yet)
      sequence_flown  the burn sequence flown (None before the first plan)
      committed       the planning.opportunities.Opportunity flown (None: not by opportunity)
      retargets       each re-target taken, and why
      stale_cycles    cycles flown open loop on a stale plan after a failed re-solve
      recoveries      cold re-plans of the rest of a plan after failed re-solves
    """

    can_resume: bool = False      # resume()/kept() carry a plan across a restart (restart.py)

    def __init__(self, config: Any):
        self.config = config
        self.plan: Any = None
        self.first_plan: Any = None
        self.target_point: np.ndarray | None = None
        self.plan_id = 0
        self.sequence_flown: str | None = None
        self.committed: Any = None
        self.retargets: list[str] = []
        self.stale_cycles = 0
        self.recoveries = 0

    @abc.abstractmethod
    def update(self, t_s: float, r_m, v_mps, mass_kg: float) -> GuidanceOutput:
        """The command for [t_s, t_s + HOLD_S) from the state at t_s (SI, ECI)."""

    def step(self, t_s, r_m, v_mps, mass_kg) -> tuple[GuidanceOutput | None, str]:
        """One cycle as the loops and the node run it: update(), with an exception turned into
        (None, reason) so the loop survives a guidance failure (the plant's safe action follows)."""
        try:
            out = self.update(float(t_s), np.array(r_m, dtype=float), np.array(v_mps, dtype=float),
                              float(mass_kg))
        except Exception as exc:  # noqa: BLE001  (any failure of the guidance is a reported fault)
            return None, f"guidance update failed: {type(exc).__name__}: {exc}"
        return out, out.reason

    @property
    def has_plan(self) -> bool:
        """A plan is being flown (False before the first plan, or after it failed)."""
        return self.plan is not None

    def will_solve(self, t_s: float) -> bool:
        """Whether update(t_s) may solve rather than answer from the held plan (a node answers
        the held-plan cycles at once and runs only the solves off its executor thread)."""
        return True

    def hold_answer(self, t_s: float) -> GuidanceOutput:
        """The command for t_s from the current plan without solving (a node answers with it
        while the update for an earlier state still runs); invalid when there is none."""
        return GuidanceOutput(phase=Phase.FAULT, plan_id=self.plan_id,
                              reason="a solve is running; no plan to answer from")

    def kept(self) -> Any:
        """What a restarted guidance needs to resume the current plan (restart.KeptPlan), or None."""
        return None

    def resume(self, kept: Any) -> None:
        """Resume `kept` at the next update instead of a first plan (only when can_resume)."""
        raise NotImplementedError(f"{type(self).__name__} cannot resume a kept plan")

    def plan_summary(self) -> dict:
        """What the guidance planned and kept, for the run report: the first plan's EI time
        (absolute), burn and propellant, the opportunity flown, the re-targets, the cycles flown
        open loop on a stale plan and the cold recoveries."""
        fp = self.first_plan
        nan = float("nan")
        ei_t = burn = prop = nan
        if fp is not None and fp.converged:
            burn, prop = float(fp.burn_time_s), float(fp.propellant_kg)
            if fp.ei is not None:
                ei_t = float(fp.t0_s + fp.ei["time_s"])
        opp = self.committed
        return {"planned_ei_time_s": ei_t, "planned_burn_time_s": burn, "planned_propellant_kg": prop,
                "opportunity": None if opp is None else opp.as_dict(),
                "retargets": len(self.retargets), "retarget_log": list(self.retargets),
                "stale_cycles": int(self.stale_cycles), "recoveries": int(self.recoveries)}


class GuidanceWrapper(GuidanceBase):
    """A guidance that forwards the whole contract to `inner` (a tap that records the cycles,
    a fault injector that swaps the guidance mid-flight); subclasses override update()."""

    def __init__(self, inner: GuidanceBase):      # no base __init__: the attributes are forwarded
        self.inner = inner

    def update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        return self.inner.update(t_s, r_m, v_mps, mass_kg)

    def will_solve(self, t_s):
        return self.inner.will_solve(t_s)

    def hold_answer(self, t_s):
        return self.inner.hold_answer(t_s)

    def kept(self):
        return self.inner.kept()

    def resume(self, kept):
        self.inner.resume(kept)

    def plan_summary(self):
        return self.inner.plan_summary()

    @property
    def config(self):
        return self.inner.config

    @property
    def plan(self):
        return self.inner.plan

    @property
    def first_plan(self):
        return self.inner.first_plan

    @property
    def target_point(self):
        return self.inner.target_point

    @property
    def plan_id(self):
        return self.inner.plan_id

    @property
    def sequence_flown(self):
        return self.inner.sequence_flown

    @property
    def committed(self):
        return self.inner.committed

    @property
    def retargets(self):
        return self.inner.retargets

    @property
    def stale_cycles(self):
        return self.inner.stale_cycles

    @property
    def recoveries(self):
        return self.inner.recoveries

    @property
    def can_resume(self):
        return self.inner.can_resume

    @property
    def has_plan(self):
        return self.inner.has_plan

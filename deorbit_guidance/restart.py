"""Restart mid-flight (issue 15): what a guidance keeps so that a restarted one resumes (ROS-free).

A guidance that dies and is restarted must not plan from scratch: the outer loop would look
for a new burn opportunity from the current state, although the vehicle may be half-way
through its burn. What a restart needs is small: the target point fixed by the first plan,
the sequence flown, the current plan's arcs in absolute time (which arc is in progress), the
EI range angle it holds and its solved shooting problem (costates, node states, durations:
the warm start of the next 1 Hz re-solve). `KeptPlan` carries these; `kept_plan` turns one
back into a Plan, so a restarted Guidance re-solves from the current state warm-started from
the plan that was being flown, exactly as the dead one would have (guidance.Guidance.resume).
Without a solved problem, `resume_plan` solves the part of the sequence still ahead cold
from the current state toward the kept target point, the burn in progress (engine on,
ignition in the past) as a burn starting now: by Bellman's principle the rest of an optimal
plan is optimal for the remaining problem (exact for a single burn; the cold guess does not
cover every multi-burn remainder, hence the solved problem).

The node keeps a KeptPlan in a checkpoint file (written atomically at every new plan), since
a TRANSIENT_LOCAL topic is served by its publisher and dies with it.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .budget import Budget
from .config import GuidanceConfig
from .planning import Solver
from .planning.opportunities import Opportunity
from .planning.problem import engine_for
from .sequences import BURN, COAST, from_kinds, is_sequence, sequence
from .solution import EI_KEYS, EIConditions, Plan, SolvedProblem
from .units import Scales

CHECKPOINT_VERSION = 1
# the configuration a plan was made for: a checkpoint of another one is not resumed
_FINGERPRINT_PREFIXES = ("vehicle.", "site.", "profile.", "targets.", "ei_constraints.", "guidance.")


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed from (unreadable, malformed, another config)."""


def fingerprint(config: GuidanceConfig) -> dict:
    """The parameters a kept plan depends on (vehicle, site, profile, targets, sequence, ...)."""
    return {k: v for k, v in config.to_params().items()
            if k.startswith(_FINGERPRINT_PREFIXES)}


@dataclass(frozen=True)
class KeptPlan:
    """What a restarted guidance resumes from. `arcs`: (kind, start_s, duration_s) with
    start_s in absolute (stamp) time, the current plan's (the end of `sequence`); `range_pin_rad`: the EI range angle the plan holds
    (on a bound of the EI range window), or None."""
    target_unit: tuple
    sequence: str
    arcs: tuple
    plan_id: int
    t0_s: float
    range_pin_rad: float | None = None
    config: dict | None = None
    plan_sequence: str = ""            # the current plan's sequence (the part of `sequence` it covers)
    mass_kg: float = 0.0               # at t0_s
    ei: tuple | None = None            # the plan's EIConditions (time from t0_s), EI_KEYS order
    solved: dict | None = None         # its SolvedProblem (nondimensional), JSON-able
    manual_end_s: float | None = None  # end of the first plan's manual coast
    held_range: bool = False           # the first plan held Θ_EI on a window bound
    made_s: float | None = None        # stamp of the state last answered with this plan
    opportunity: dict | None = None    # the committed opportunity (Opportunity.as_dict)
    retargets: int = 0                 # re-targets taken so far

    @classmethod
    def of(cls, plan: Plan, target_unit, sequence: str, plan_id: int, config: GuidanceConfig,
           manual_end_s=None, held_range=False, made_s=None, opportunity=None, retargets=0) -> KeptPlan:
        inner = plan._inner
        pin = None if inner is None or inner.range_pin_rad is None else float(inner.range_pin_rad)
        arcs = tuple((a.kind, float(plan.t0_s + a.start_s), float(a.duration_s)) for a in plan.arcs)
        solved = None
        if inner is not None:
            solved = {"seq": inner.seq, "z": [float(x) for x in inner.z], "lead": float(inner.lead),
                      "r0": [float(x) for x in inner.r0], "v0": [float(x) for x in inner.v0],
                      "m0": float(inner.m0), "n_seg": [int(n) for n in inner.n_seg], "t0_s": float(inner.t0_s),
                      "j2_offset": None if inner.j2_offset is None else [float(x) for x in inner.j2_offset],
                      "j2_time_offset_s": float(inner.j2_time_offset_s),
                      "coast_gradient": None if inner.coast_gradient is None else float(inner.coast_gradient),
                      "final_coast_pin": None if inner.final_coast_pin is None else float(inner.final_coast_pin)}
        ei = None if plan.ei is None else tuple(float(plan.ei[k]) for k in EI_KEYS)
        return cls(tuple(float(c) for c in target_unit), sequence, arcs, int(plan_id), float(plan.t0_s), pin,
                   fingerprint(config), plan.sequence, float(plan.mass_kg), ei, solved,
                   None if manual_end_s is None else float(manual_end_s), bool(held_range),
                   None if made_s is None else float(made_s),
                   None if opportunity is None else opportunity.as_dict(), int(retargets))

    def plan(self, config: GuidanceConfig) -> Plan | None:
        """The kept plan as a converged Plan with its solved problem (the warm start of the
        restarted guidance's first re-solve); None without a solved problem."""
        d = self.solved
        if d is None or self.ei is None:
            return None
        sc = Scales(config.profile.mu_m3ps2, config.vehicle.mass_kg, config.profile.r_ref_m)
        arr = np.asarray
        inner = SolvedProblem(d["seq"], arr(d["z"], float), d["lead"], arr(d["r0"], float), arr(d["v0"], float),
                              d["m0"], sc, list(d["n_seg"]), d["t0_s"], engine_for(config, sc),
                              None if d["j2_offset"] is None else arr(d["j2_offset"], float), d["j2_time_offset_s"],
                              d["coast_gradient"], self.range_pin_rad, d.get("final_coast_pin"))
        p = Plan(True, "", self.plan_sequence or self.sequence, config.targets.name, self.t0_s,
                 target_unit=arr(self.target_unit, float), mass_kg=self.mass_kg, ei=EIConditions(*self.ei))
        from .solution import Arc
        p.arcs = [Arc(k, s - self.t0_s, du) for k, s, du in self.arcs]
        p._inner = inner
        return p

    def final_coast_s(self, config: GuidanceConfig) -> float | None:
        """The final coast the plan holds (s), or None."""
        c = None if self.solved is None else self.solved.get("final_coast_pin")
        if c is None:
            return None
        return c * Scales(config.profile.mu_m3ps2, config.vehicle.mass_kg, config.profile.r_ref_m).time_s

    def committed(self):
        """The committed Opportunity, or None (the thesis's rule, or an older checkpoint)."""
        return None if self.opportunity is None else Opportunity.from_dict(self.opportunity)

    def remaining(self, t_s: float) -> str:
        """The part of the sequence still ahead at t_s ('' once the last burn is over), as
        planning.remaining_sequence."""
        return from_kinds((k for k, s, d in self.arcs if s + d > t_s + 1e-9), need_burn=True)

    def burn_started(self, t_s: float) -> bool:
        """A burn of the plan has started by t_s (the leading coast is over)."""
        return any(k == "burn" and s <= t_s + 1e-9 for k, s, _ in self.arcs)

    # --- the checkpoint file ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"version": CHECKPOINT_VERSION, "target_unit": list(self.target_unit), "sequence": self.sequence,
                "arcs": [list(a) for a in self.arcs], "plan_id": self.plan_id, "t0_s": self.t0_s,
                "range_pin_rad": self.range_pin_rad, "config": self.config, "plan_sequence": self.plan_sequence,
                "mass_kg": self.mass_kg, "ei": None if self.ei is None else list(self.ei), "solved": self.solved,
                "manual_end_s": self.manual_end_s, "held_range": self.held_range, "made_s": self.made_s,
                "opportunity": self.opportunity, "retargets": self.retargets}

    @classmethod
    def from_dict(cls, d) -> KeptPlan:
        """The KeptPlan of a checkpoint dict; CheckpointError if it is not one."""
        try:
            if d.get("version") != CHECKPOINT_VERSION:
                raise CheckpointError(f"checkpoint version {d.get('version')!r}, expected {CHECKPOINT_VERSION}")
            tu = tuple(float(c) for c in d["target_unit"])
            arcs = tuple((str(k), float(s), float(du)) for k, s, du in d["arcs"])
            pin = d.get("range_pin_rad")
            ei, solved, man, made = d.get("ei"), d.get("solved"), d.get("manual_end_s"), d.get("made_s")
            if solved is not None:
                solved = _checked_solved(solved)
            kept = cls(tu, str(d["sequence"]), arcs, int(d["plan_id"]), float(d["t0_s"]),
                       None if pin is None else float(pin), d.get("config"), str(d.get("plan_sequence", "")),
                       float(d.get("mass_kg", 0.0)), None if ei is None else tuple(float(x) for x in ei),
                       solved, None if man is None else float(man), bool(d.get("held_range", False)),
                       None if made is None else float(made), d.get("opportunity"), int(d.get("retargets", 0)))
            if kept.opportunity is not None:
                Opportunity.from_dict(kept.opportunity)          # well-formed, or CheckpointError
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, CheckpointError):
                raise
            raise CheckpointError(f"malformed checkpoint: {type(exc).__name__}: {exc}") from None
        n = float(np.linalg.norm(tu)) if len(tu) == 3 and all(map(math.isfinite, tu)) else math.nan
        if not abs(n - 1.0) < 1e-6:
            raise CheckpointError("checkpoint target point is not a finite unit vector")
        if not is_sequence(kept.sequence) or any(
                k not in (BURN, COAST) or not (math.isfinite(s) and math.isfinite(du) and du >= 0)
                for k, s, du in arcs) or not kept.sequence.endswith(from_kinds(k for k, _, _ in arcs)):
            raise CheckpointError("checkpoint arcs are not the end of its sequence")
        return kept


def _checked_solved(d) -> dict:
    """A solved-problem dict with the expected keys and finite numbers (else ValueError)."""
    z, r0, v0 = ([float(x) for x in d[k]] for k in ("z", "r0", "v0"))
    m0, lead, t0 = float(d["m0"]), float(d["lead"]), float(d["t0_s"])
    n = len(str(d["seq"]))
    if (len(r0) != 3 or len(v0) != 3 or n == 0 or len(z) != 6 + 12 * (n - 1) + n        # solution.pack_z
            or not all(map(math.isfinite, [*z, *r0, *v0, m0, lead, t0]))):
        raise ValueError("solved problem with a non-finite or misshapen vector")
    return {"seq": str(d["seq"]), "z": z, "lead": lead, "r0": r0, "v0": v0, "m0": m0,
            "n_seg": [int(n) for n in d["n_seg"]], "t0_s": t0,
            "j2_offset": None if d.get("j2_offset") is None else [float(x) for x in d["j2_offset"]],
            "j2_time_offset_s": float(d.get("j2_time_offset_s", 0.0)),
            "coast_gradient": None if d.get("coast_gradient") is None else float(d["coast_gradient"]),
            "final_coast_pin": None if d.get("final_coast_pin") is None else float(d["final_coast_pin"])}


def save_checkpoint(path, kept: KeptPlan) -> None:
    """Write `kept` to `path` atomically (a temporary file renamed over it): a process killed
    while writing leaves the previous checkpoint."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(kept.to_dict()), encoding="utf-8")
    os.replace(tmp, path)


def load_checkpoint(path, config: GuidanceConfig) -> KeptPlan | None:
    """The KeptPlan in `path`, None when there is none; CheckpointError when it is unreadable
    or was made for another configuration."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path}: {exc}") from None
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise CheckpointError(f"checkpoint {path}: not JSON ({exc})") from None
    if not isinstance(d, dict):
        raise CheckpointError(f"checkpoint {path}: not a JSON object")
    kept = KeptPlan.from_dict(d)
    if kept.config is not None and kept.config != fingerprint(config):
        diff = sorted(k for k in set(kept.config) | set(fingerprint(config))
                      if kept.config.get(k) != fingerprint(config).get(k))
        raise CheckpointError(f"checkpoint {path} is for another configuration ({', '.join(diff[:4])})")
    return kept


def resume_plan(config: GuidanceConfig, kept: KeptPlan, t_s, r_m, v_mps, mass_kg,
                budget: Budget | None = None) -> tuple[Plan | None, Solver]:
    """The plan of the rest of `kept` from the state at t_s, toward its target point: a cold
    solve of the remaining sequence (a burn in progress starts now; a coast between burns is
    a shooting arc ended by its switching condition, as in the 1 Hz re-solves), holding the
    kept EI range angle. (None, solver) once the last burn is over (nothing to solve).
    The solver is the one the restarted guidance re-solves with."""
    solver = Solver(config, kept.sequence, np.asarray(kept.target_unit, float))
    seq = kept.remaining(t_s)
    if not seq:
        return None, solver
    between = sequence(seq).coast_first and kept.burn_started(t_s)
    plan = solver.solve(t_s, r_m, v_mps, mass_kg, sequence=seq, between_burns=between,
                        budget=budget if budget is not None else config.first_plan_budget(),
                        range_pin_rad=kept.range_pin_rad, final_coast_s=kept.final_coast_s(config))
    return plan, solver

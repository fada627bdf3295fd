"""What a solve produces: the Plan (SI), its arcs, the EI conditions it predicts, and the
nondimensional solved problem behind it (kept for warm starts).

The shooting vector's layout is defined here once (thesis Appendix C, completed):
z = (p0, [x_i, λ_i] for each interior node, arc durations), 13(N-1)+7 numbers for N arcs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .arcs import burn_segment
from .ei import EI_KEYS, EIConditions, Usability, assess_usability, target_is_ahead  # noqa: F401 (re-exported)
from .ei import ei_conditions as _ei_conditions
from .sequences import sequence
from .units import Engine, Scales


# --- the shooting vector ------------------------------------------------------------------
def z_size(n_arcs: int) -> int:
    return 13 * (n_arcs - 1) + 7


def unpack_z(z, n_arcs: int):
    """(p0, [(x_i, λ_i)], durations) views of z (leading batch axes allowed)."""
    p0 = z[..., :6]
    nodes = [(z[..., 6 + 12 * i:12 + 12 * i], z[..., 12 + 12 * i:18 + 12 * i]) for i in range(n_arcs - 1)]
    return p0, nodes, z[..., -n_arcs:]


def pack_z(p0, nodes, durations):
    parts = [np.asarray(p0, float)]
    for x, lam in nodes:
        parts += [np.asarray(x, float), np.asarray(lam, float)]
    parts.append(np.asarray(durations, float))
    return np.concatenate(parts)


def rotate_z(z, n_arcs: int, axis, angle: float):
    """Rotate every 3-vector of a shooting vector about `axis` (durations unchanged)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    out = z.copy()
    out[:-n_arcs] = (z[:-n_arcs].reshape(-1, 3) @ R.T).ravel()
    return out


# --- EI conditions and usability: the formulas live in ei.py (shared with the plant) --------
def ei_conditions(r_m, v_mps, time_s, t_abs_s, config, target_unit) -> EIConditions:
    """ei.ei_conditions with a GuidanceConfig's site and profile (the guidance's call)."""
    return _ei_conditions(r_m, v_mps, time_s, t_abs_s, config.site, config.profile, target_unit)


# --- plans ---------------------------------------------------------------------------------
@dataclass
class Arc:
    kind: str               # "coast" | "burn"
    start_s: float          # from the plan's state time
    duration_s: float


@dataclass
class SolvedProblem:
    """The solved shooting problem behind a plan (nondimensional), for warm starts."""
    seq: str
    z: np.ndarray
    lead: float
    r0: np.ndarray
    v0: np.ndarray
    m0: float
    scales: Scales
    n_seg: list
    t0_s: float               # absolute time of the problem's start
    eng: Engine
    j2_offset: np.ndarray | None = None     # J2-aware guidance: EI state offset (RTN, nondim)
    j2_time_offset_s: float = 0.0           # and the J2 EI time less the Keplerian one
    coast_gradient: float | None = None     # dBT/dc of a leading coast at this solution
    range_pin_rad: float | None = None      # EI range held at this bound (the window's active bound)
    final_coast_pin: float | None = None    # final coast held at this (nondim; the minimum final coast)

    @property
    def eng_q(self):
        return self.eng.q


@dataclass
class Plan:
    """A solved (or failed) deorbit plan from one state (SI; times from the state's t0_s)."""
    converged: bool
    reason: str
    sequence: str
    targets: str
    t0_s: float
    arcs: list = field(default_factory=list)
    ei: EIConditions | None = None
    burn_time_s: float = 0.0
    propellant_kg: float = 0.0
    delta_v_mps: float = 0.0
    iterations: int = 0
    solve_time_ms: float = 0.0
    manual_coast_s: float = 0.0
    target_unit: np.ndarray | None = None
    mass_kg: float = 0.0
    _inner: SolvedProblem | None = None   # the solved problem, for warm starts
    candidates: list = field(default_factory=list)   # --sequence auto: every candidate
    note: str = ""                    # e.g. a requested sequence that degenerated
    usability: Usability | None = None   # the operational EI constraints (None: not converged)
    runners_up: list = field(default_factory=list, repr=False)   # the search's next-best plans (plan_j2)
    watchdog: bool = False            # failed because the wall-clock watchdog fired (a fault, budget.py)
    opportunity: Any = None           # the planning.opportunities.Opportunity planned (None: thesis rule)
    # failed for a reason no retry from a later state of this flight can change (propellant,
    # geometry, configuration): set by Guidance on a first plan, which then is not retried
    permanent: bool = False

    @property
    def usable(self) -> bool:
        return self.converged and self.usability is not None and self.usability.usable

    @property
    def valid(self) -> bool:
        return self.converged

    @property
    def range_pin_rad(self) -> float | None:
        """Θ_EI held on an EI window bound by the solved problem (ei_window.py), or None."""
        return None if self._inner is None else self._inner.range_pin_rad

    @property
    def solved(self) -> SolvedProblem:
        """The solved problem behind a converged plan (warm starts, sensitivities)."""
        if self._inner is None:
            raise ValueError("the plan carries no solved problem")
        return self._inner

    def as_dict(self) -> dict:
        return {
            "converged": self.converged, "reason": self.reason, "sequence": self.sequence,
            "targets": self.targets, "manual_coast_s": self.manual_coast_s,
            "arcs": [{"kind": a.kind, "start_s": a.start_s, "duration_s": a.duration_s} for a in self.arcs],
            "burn_time_s": self.burn_time_s, "propellant_kg": self.propellant_kg,
            "delta_v_mps": self.delta_v_mps, "ei": None if self.ei is None else dict(self.ei),
            "iterations": self.iterations, "solve_time_ms": self.solve_time_ms,
            **({"watchdog": True} if self.watchdog else {}),
            **({"opportunity": self.opportunity.as_dict()} if self.opportunity is not None else {}),
            **({"candidates": self.candidates} if self.candidates else {}),
            **({"note": self.note} if self.note else {}),
            **({"usable": self.usable, "usability": self.usability.as_dict()} if self.usability else {}),
        }

    def direction_at(self, dt_s: float):
        """Unit ECI thrust direction (primer vector) dt_s after the plan's state, or None
        outside burns. Uses the same burn segments as the solution."""
        inner = self._inner
        if inner is None:
            return None
        sc = inner.scales
        tau = dt_s / sc.time_s - inner.lead
        p0, nodes, d = unpack_z(inner.z, len(inner.seq))
        cum = np.concatenate([[0.0], np.cumsum(d)])
        k = int(np.searchsorted(cum, tau, side="right") - 1)
        arcs = sequence(inner.seq)
        if tau < 0 or not arcs.is_burn(k):
            return None
        lam = p0 if k == 0 else nodes[k - 1][1]
        x = np.r_[inner.r0, inner.v0] if k == 0 else nodes[k - 1][0]
        m = inner.m0 - inner.eng_q * sum(d[a] for a in range(k) if arcs.burns[a])
        r, v, pr, pv = x[:3], x[3:], lam[:3], lam[3:]
        h = d[k] / inner.n_seg[k]
        left = tau - cum[k]
        while left > 1e-15:
            step = min(h, left)
            r, v, m, pr, pv, _ = burn_segment(r, v, m, pr, pv, step, inner.eng)
            left -= step
        return pv / np.linalg.norm(pv)

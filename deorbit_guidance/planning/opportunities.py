"""Deorbit opportunities: the passes over the landing site within a horizon, and the policy
that picks the one to fly (docs/opportunities.md).

An opportunity is one revolution's EI aimed at one of the two target points 1_HAC (site.py),
inside a window of EI times in which the site's crossrange is within tolerance and that
contains a pass of the site through that point. In the Keplerian model the target point is
fixed in inertial space, so the deorbit to it is the same trajectory every revolution,
shifted by whole periods: one BC plan per target point (the template) sizes every
opportunity of that point, and only the crossrange (where the site is at EI) tells them
apart. The estimate is cheap (a few solves per point and a vectorised crossrange scan); the
planner then solves only the opportunity the policy picks (outer_loop.plan_deorbit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import ConfigError, OpportunityPolicy
from ..kepler import coast_si, orbital_period_s
from ..site import plane_intersections, site_crossrange_rad, time_to_direction
from ..solution import Plan
from .ei_window import slide_until
from .search import first_plan, refine_burn_start
from .solver import Solver
from .warm_start import shifted

DEFAULT_HORIZON_S = 86400.0
SCAN_STEP_S = 30.0            # the crossrange scan of the horizon
TIE_RATIO = 0.02              # `cheapest`: estimates this close to the least count as equal (the
                              # Keplerian revolutions of one point are): the earliest of them
WINDOW_MARGIN_RAD = 0.02      # a template outside the EI range window: placed this far inside
TEMPLATE_REFINE_S = 1.0       # its burn start refined to this: an estimate (the burn time is flat
                              # at the optimum, so 1 s moves it by micro-seconds)


@dataclass(frozen=True)
class Opportunity:
    """One pass: the estimated ignition, EI and cost of a deorbit to `point` (SI, absolute
    times). `burn_start_window_s`: the burn starts that keep Θ_EI in the EI range window
    (the whole revolution when the window is off)."""
    index: int
    point: int                       # 0: the target point the site passes first, 1: the other
    target_unit: tuple = field(repr=False)
    site_pass_s: float               # the site's pass through the target point
    ignition_s: float
    burn_start_window_s: tuple
    ei_time_s: float
    range_angle_rad: float
    crossrange_km: float
    burn_time_s: float
    propellant_kg: float
    usable: bool
    reason: str = ""
    final_coast_s: float = math.nan  # the estimate's, from cutoff to EI
    final_coast_short: bool = False  # below ei_constraints.min_final_coast_s: the plan must move its
                                     # burn to lengthen it (or fly another branch), so the estimate
                                     # is optimistic and the pass may have no usable plan
    # the template moved to this revolution (exact in the Keplerian model): the search's first
    # plan (search.seeded_first_plan); planning data of the listing's state, never serialised
    seed: Plan | None = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        return {"index": self.index, "point": self.point, "target_unit": list(self.target_unit),
                "site_pass_s": self.site_pass_s,
                "ignition_s": self.ignition_s, "burn_start_window_s": list(self.burn_start_window_s),
                "ei_time_s": self.ei_time_s, "range_angle_rad": self.range_angle_rad,
                "crossrange_km": self.crossrange_km, "burn_time_s": self.burn_time_s,
                "propellant_kg": self.propellant_kg, "usable": self.usable, "reason": self.reason,
                "final_coast_s": self.final_coast_s, "final_coast_short": self.final_coast_short}

    @classmethod
    def from_dict(cls, d: dict) -> "Opportunity":
        """The inverse of as_dict (with target_unit): a kept commitment (restart.KeptPlan)."""
        return cls(int(d["index"]), int(d["point"]), tuple(float(x) for x in d["target_unit"]),
                   float(d["site_pass_s"]), float(d["ignition_s"]),
                   tuple(float(x) for x in d["burn_start_window_s"]), float(d["ei_time_s"]),
                   float(d["range_angle_rad"]), float(d["crossrange_km"]), float(d["burn_time_s"]),
                   float(d["propellant_kg"]), bool(d["usable"]), str(d.get("reason", "")),
                   float(d.get("final_coast_s", math.nan)), bool(d.get("final_coast_short", False)))

    def without_seed(self) -> "Opportunity":
        """The opportunity as data (a commitment kept across states): no seed, since the
        seed is the template of the listing's state."""
        return replace(self, seed=None)

    def label(self) -> str:
        return f"#{self.index} (point {self.point}, EI {self.ei_time_s:.0f} s)"


def _template(t_s, r, v, mass_kg, config, unit, period, budget):
    """The least-burn BC plan toward `unit` in one revolution. A first cheap cold solve
    (search.first_plan) gives the time the deorbit takes from ignition to EI; the burn
    start that puts the EI mid-window (Θ_EI) before the point is solved cold (then slid
    there, ei_window.slide_until, when it lands off) and refined over its burn start
    (search.refine_burn_start) while Θ_EI stays in the window. Burn starts before t_s are
    allowed: only the revolution's geometry is wanted (each opportunity is this plan
    shifted by whole periods)."""
    mu = config.profile.mu_m3ps2
    solver = Solver(config, "BC", unit, budget=budget)
    first = first_plan(solver, t_s, r, v, mass_kg, 0.0, period, False)
    win = config.ei_constraints
    if not first.converged or not win.window_active:
        best = first
    else:
        mid = 0.5 * (win.ei_range_min_rad + win.ei_range_max_rad)
        best = first
        if not win.in_window(first.ei.range_angle_rad, -WINDOW_MARGIN_RAD):
            travel = first.ei.time_s                 # ignition -> EI (BC burns at once): about the orbit's
            aim = (time_to_direction(r, v, np.asarray(unit), mu) - mid * period / (2.0 * math.pi) - travel) % period
            rc, vc = coast_si(r, v, aim, mu)
            plan = solver.solve(t_s + aim, rc, vc, mass_kg, cheap=True)
            plan.manual_coast_s = aim
            if plan.converged and not win.in_window(plan.ei.range_angle_rad, -WINDOW_MARGIN_RAD):
                plan = slide_until(solver, plan, lambda p: p.ei.range_angle_rad, mid, t_s, r, v, mu, 0.05) or plan
            if plan.converged and (win.in_window(plan.ei.range_angle_rad) or not win.in_window(best.ei.range_angle_rad)):
                best = plan
    if not best.converged:
        return best
    ref = refine_burn_start(solver, best, t_s, r, v, mass_kg, mu, tol_s=TEMPLATE_REFINE_S)
    if ref.converged and ref.burn_time_s < best.burn_time_s and (
            not win.window_active or win.in_window(ref.ei.range_angle_rad, -WINDOW_MARGIN_RAD)):
        best = ref
    return best


def _windows(ok):
    """Index ranges [i0, i1) of the True runs of a boolean array."""
    d = np.diff(np.r_[0, ok.astype(int), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def list_opportunities(t_s, r_m, v_mps, mass_kg, config, horizon_s=DEFAULT_HORIZON_S, budget=None):
    """Every opportunity whose EI falls within `horizon_s` of t_s, in EI order, each with its
    estimate and whether it is usable (or why not). Keplerian: J2's nodal regression moves
    the crossrange by tens of km a day (plan_j2 corrects the plan it makes)."""
    if not (math.isfinite(horizon_s) and 0 < horizon_s <= 7 * 86400.0):
        raise ConfigError(f"the opportunity horizon must be in (0, 7 days], got {horizon_s!r} s")
    kcfg = replace(config, gravity="kepler")
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    mu = config.profile.mu_m3ps2
    period = orbital_period_s(r, v, mu)
    n_mean = 2.0 * math.pi / period
    lim, win = config.limits, config.ei_constraints
    normal = np.cross(r, v)
    normal /= np.linalg.norm(normal)
    sidereal_s = 2.0 * math.pi / config.profile.omega_earth_radps
    ts = t_s + np.arange(0.0, horizon_s + SCAN_STEP_S, SCAN_STEP_S)
    points = plane_intersections(r, v, config.site, config.profile, t_s, mu)
    found = []
    for k, pt in enumerate(points):
        if k == 1 and np.allclose(pt.unit, points[0].unit):
            break                     # the latitude circle misses the plane: one point only
        cr = site_crossrange_rad(ts, kcfg, pt.unit, normal) * config.profile.r_ref_m
        passes = pt.site_time_s + sidereal_s * np.arange(-1, int(horizon_s // sidereal_s) + 2)
        spans = [(ts[i0], ts[i1 - 1]) for i0, i1 in _windows(cr <= lim.crossrange_tol_m)
                 if any(ts[i0] - SCAN_STEP_S <= p <= ts[i1 - 1] + SCAN_STEP_S for p in passes)]
        if not spans:
            continue
        tpl = _template(t_s, r, v, mass_kg, kcfg, pt.unit, period, budget)
        if not tpl.converged:
            found += [_failed(k, pt, s, e, tpl.reason) for s, e in spans]
            continue
        ign = tpl.t0_s + next(a.start_s for a in tpl.arcs if a.kind == "burn")
        ei_t, theta = tpl.t0_s + tpl.ei.time_s, tpl.ei.range_angle_rad
        if win.window_active:
            aim = min(max(theta, win.ei_range_min_rad + WINDOW_MARGIN_RAD), win.ei_range_max_rad - WINDOW_MARGIN_RAD)
            shift = (theta - aim) / n_mean          # a later burn start: EI nearer the point
            ign, ei_t, theta = ign + shift, ei_t + shift, aim
            early, late = (win.ei_range_max_rad - theta) / n_mean, (theta - win.ei_range_min_rad) / n_mean
        else:
            early = late = 0.5 * period
        short = tpl.usability is not None and tpl.usability.final_coast_s < win.min_final_coast_s
        # a template whose EI is past the point (Θ_EI is unsigned: a mirror plan; `deorbit
        # opportunities --case elliptic-3 --targets set3`: #0 446 s, where `deorbit solve ...
        # --sequence BC --opportunity index:0` burns 824 s) seeds no search
        ahead = tpl.usability is not None and (tpl.usability.target_ahead or not win.window_active)
        on_board = mass_kg - config.vehicle.dry_mass_kg
        why = (f"estimated burn {tpl.burn_time_s:.0f} s above limits.burn_time_max_s {lim.burn_time_max_s:.0f} s"
               if tpl.burn_time_s > lim.burn_time_max_s else
               f"needs about {tpl.propellant_kg:.0f} kg of propellant, {on_board:.0f} kg on board"
               if tpl.propellant_kg > on_board else "")
        j0 = math.ceil((t_s - (ign - early)) / period)
        for j in range(j0, j0 + int(horizon_s // period) + 2):
            e_j = ei_t + j * period
            if e_j > t_s + horizon_s:
                break
            if not any(s <= e_j <= e for s, e in spans):
                continue
            site_pass = min(passes, key=lambda p: abs(p - e_j))
            cr_j = float(site_crossrange_rad(np.array([e_j]), kcfg, pt.unit, normal)[0]) * config.profile.r_ref_m
            i_j = ign + j * period
            found.append(Opportunity(-1, k, tuple(pt.unit), float(site_pass), float(i_j),
                                     (float(max(i_j - early, t_s)), float(i_j + late)), float(e_j), float(theta),
                                     cr_j / 1e3, float(tpl.burn_time_s), float(tpl.propellant_kg), not why, why,
                                     float(tpl.usability.final_coast_s) if tpl.usability else math.nan, short,
                                     seed=shifted(tpl, j * period) if ahead else None))
    found.sort(key=lambda o: (o.ei_time_s, o.point))
    return [replace(o, index=i) for i, o in enumerate(found)]


def _failed(k, pt, start_s, end_s, why):
    mid = 0.5 * (start_s + end_s)
    return Opportunity(-1, k, tuple(pt.unit), pt.site_time_s, math.nan, (start_s, end_s), float(mid), math.nan,
                       math.nan, math.nan, math.nan, False, f"no converged estimate toward this point ({why})")


def ranked(opportunities, policy: OpportunityPolicy):
    """The opportunities `policy` would fly, most preferred first (the planner tries them in
    this order until one gives a usable plan). `cheapest`: the least estimated propellant,
    estimates within TIE_RATIO of it by EI time (the Keplerian revolutions of one point cost
    the same, so a tie-break on cost would let a dispersion pick the revolution), then the
    rest by propellant; `earliest`: usable ones by EI time;
    `index:N`: that one only; `not_before:T`: usable ones igniting at or after T, by time."""
    usable = [o for o in opportunities if o.usable]
    if policy.kind == "index":
        return [o for o in opportunities if o.index == int(policy.value)]
    if policy.kind == "earliest":
        return usable
    if policy.kind == "not_before":
        return [o for o in usable if o.ignition_s >= policy.value]
    if policy.kind == "cheapest":
        if not usable:
            return []
        least = min(o.propellant_kg for o in usable)
        tie = [o for o in usable if o.propellant_kg <= least * (1.0 + TIE_RATIO)]
        rest = [o for o in usable if o not in tie]
        return sorted(tie, key=lambda o: o.ei_time_s) + sorted(
            rest, key=lambda o: (o.propellant_kg, o.ei_time_s))
    raise ValueError(f"policy {policy.kind!r} ranks no opportunities")


def search_span(opp: Opportunity, t_s: float, period_s: float):
    """The burn-start coasts (from t_s) the planner searches for `opp`: a whole revolution
    around the estimated ignition, since the planner's sequence may reach this EI on another
    branch than the BC template (circular-5, Set 5, CBC: 900 s from ignition to EI where the
    template takes 3,100 s); outer_loop.in_opportunity keeps the plans whose EI is this pass's."""
    return max(opp.ignition_s - 0.5 * period_s - t_s, 0.0), opp.ignition_s + 0.5 * period_s - t_s

"""Plans: solve one burn sequence from a state (with warm start), validate it, and the
thesis outer loop (target-point choice, manual coast, crossrange search; Sec. 3.4).

Public inputs and outputs are SI/ECI; the shooting problem inside is nondimensional.
CBC is solved as BC from the end of the initial coast, with the coast length found by a
secant iteration on the burn-start switching function S(τ1) = 0: on circular orbits with
fixed EI conditions the optimum is a whole family in the coast length and S(τ1) is then
redundant (docs/shooting.md), which a simultaneous Newton cannot handle well.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from . import guess as _guess
from .arcs import burn_arc, coast_arc, segments_for
from .config import GuidanceConfig
from .kepler import propagate, time_to_radius
from .shooting import ShootingProblem, solve as lm_solve, solve
from .site import crossrange_rad, range_angle_rad, plane_intersections
from .targets import TerminalConditions
from .units import Scales, Engine

_DEBUG_CONT = False
S_TOL = 1e-8              # |S(τ1)|/q below which the initial coast is taken as optimal


@dataclass
class Arc:
    kind: str               # "coast" | "burn"
    start_s: float          # from the plan's state time
    duration_s: float


@dataclass
class Plan:
    """A solved (or failed) deorbit plan from one state."""
    converged: bool
    reason: str
    sequence: str
    targets: str
    t0_s: float
    arcs: list = field(default_factory=list)
    ei: dict | None = None
    burn_time_s: float = 0.0
    propellant_kg: float = 0.0
    delta_v_mps: float = 0.0
    iterations: int = 0
    solve_time_ms: float = 0.0
    manual_coast_s: float = 0.0
    target_unit: np.ndarray | None = None
    mass_kg: float = 0.0
    # solver internals (nondimensional) for warm starts and steering
    _z: np.ndarray | None = None
    _seq_inner: str = ""
    _lead_coast: float = 0.0          # CBC initial coast (nondim)
    _scales: Scales | None = None
    _nseg: list = field(default_factory=list)

    @property
    def valid(self) -> bool:
        return self.converged

    def as_dict(self) -> dict:
        return {
            "converged": self.converged, "reason": self.reason, "sequence": self.sequence,
            "targets": self.targets, "manual_coast_s": self.manual_coast_s,
            "arcs": [{"kind": a.kind, "start_s": a.start_s, "duration_s": a.duration_s} for a in self.arcs],
            "burn_time_s": self.burn_time_s, "propellant_kg": self.propellant_kg,
            "delta_v_mps": self.delta_v_mps, "ei": self.ei, "iterations": self.iterations,
            "solve_time_ms": self.solve_time_ms,
        }

    def thrust_at(self, dt_s: float):
        """(engine_on, unit ECI direction) dt_s after the plan's state (first arc only)."""
        if not self.converged or not self.arcs:
            return False, None
        first = self.arcs[0]
        if first.kind != "burn" or dt_s >= first.duration_s:
            return False, None
        sc = self._scales
        p0 = self._z[:6]
        tau = dt_s / sc.time_s
        # closed-form primer at τ with the ω of the first segment (exact at τ = 0)
        r = self._r0n
        w = np.linalg.norm(r) ** -1.5
        pv = math.cos(w * tau) * p0[3:] - math.sin(w * tau) * p0[:3] / w
        return True, pv / np.linalg.norm(pv)


class PlanError(ValueError):
    """Input that cannot be planned for (message says why)."""


def check_state(r_m, v_mps, mass_kg, config: GuidanceConfig):
    """Reject bad input with a clear message (NaN, below EI, escape, mass)."""
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    if r.shape != (3,) or v.shape != (3,):
        raise PlanError("state must be 3 position and 3 velocity components")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(v)) and math.isfinite(mass_kg)):
        raise PlanError("state or mass is not finite")
    if not mass_kg > 0:
        raise PlanError(f"mass must be positive, got {mass_kg}")
    if mass_kg <= config.vehicle.dry_mass_kg:
        raise PlanError(f"mass {mass_kg} kg is at or below the dry mass {config.vehicle.dry_mass_kg} kg")
    mu = config.profile.mu_m3ps2
    r_ei = config.profile.r_ref_m + config.targets.ei_altitude_m
    if np.linalg.norm(r) <= r_ei:
        raise PlanError(f"state is at or below EI (altitude {(np.linalg.norm(r) - config.profile.r_ref_m) / 1e3:.1f} km)")
    if 0.5 * v @ v - mu / np.linalg.norm(r) >= 0:
        raise PlanError("state is on an escape trajectory (energy >= 0)")
    return r, v


def _engine(config, scales):
    return Engine.from_vehicle(config.vehicle, scales)


class Solver:
    """Solves one sequence from states in SI; keeps the nondimensional set-up."""

    def __init__(self, config: GuidanceConfig, sequence: str, target_unit):
        self.config = config
        self.sequence = sequence
        self.target_unit = None if target_unit is None else np.asarray(target_unit, float)

    # ------------------------------------------------------------------------------------
    def solve(self, t_s, r_m, v_mps, mass_kg, warm: Plan | None = None) -> Plan:
        t_start = time.perf_counter()
        cfg = self.config
        sc = Scales(cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg, cfg.profile.r_ref_m)
        m0 = mass_kg / sc.mass_kg
        _guess._TIME_UNIT_S[0] = sc.time_s
        eng = _engine(cfg, sc)
        r = np.asarray(r_m, float) / sc.length_m
        v = np.asarray(v_mps, float) / sc.velocity_mps
        term = TerminalConditions(cfg.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        seq = self.sequence
        try:
            if seq == "CBC":
                res = self._solve_cbc(r, v, m0, eng, term, sc, warm, t_s)
            else:
                res = self._solve_direct(r, v, m0, eng, term, sc, seq, warm, t_s)
        except (FloatingPointError, np.linalg.LinAlgError) as exc:
            res = None, f"numerical failure: {exc}", 0, 0.0
        z, reason, iters, lead = res
        plan = Plan(False, reason, seq, cfg.targets.name, t_s, target_unit=self.target_unit, mass_kg=mass_kg)
        plan.iterations = iters
        if z is not None:
            self._finish(plan, z, lead, r, v, m0, eng, term, sc, t_s)
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        return plan

    # ------------------------------------------------------------------------------------
    def _inner_seq(self, seq):
        return seq[1:] if seq == "CBC" else seq

    def _cold_z(self, r, v, m0, eng, term, seq):
        traj = _guess.reduced_plan(r, v, m0, eng, seq, term)
        if traj is None:
            return None, None
        x, out = traj
        lams = _guess.fit_costate(out, seq, eng, term)
        nseg = [segments_for(d * _guess._TIME_UNIT_S[0]) if c == "B" else 1 for d, c in zip(out["durations"], seq)]
        prob = ShootingProblem(r, v, m0, eng, seq, term, nseg)
        nodes = []
        for a in range(1, len(seq)):
            rr, vv, _ = out["nodes"][a]
            nodes.append((np.r_[rr, vv], lams[a]))
        return prob.pack(lams[0], nodes, out["durations"]), prob

    def _problem(self, r, v, m0, eng, term, seq, z):
        d = z[-len(seq):]
        nseg = [segments_for(di * _guess._TIME_UNIT_S[0]) if c == "B" else 1 for di, c in zip(d, seq)]
        return ShootingProblem(r, v, m0, eng, seq, term, nseg)

    def _solve_cold(self, r, v, m0, eng, term, seq):
        """Cold solve from the reduced guess. Above the transfer-orbit apogee limit the
        guess meets only the flight-path angle; the solve then starts at the EI speed it
        reaches and is continued (pseudo-arclength) to the target speed."""
        z0, prob = self._cold_z(r, v, m0, eng, term, seq)
        if z0 is None:
            return None, 0, "no initial trajectory meets the EI conditions"
        starts, ends, _ = prob.arcs(z0)
        delta = term.offset_for(ends[-1].r, ends[-1].v) if abs(
            term.offset_for(ends[-1].r, ends[-1].v)) > 1e-9 else 0.0
        term.speed_offset = delta
        res = lm_solve(prob, z0)
        iters = res.iterations
        z = res.z if res.converged else None
        if z is not None and delta != 0.0:
            def set_param(_prob, d):
                term.speed_offset = d

            z = _continue(lambda zz: self._problem(r, v, m0, eng, term, seq, zz), set_param, z, delta, 0.0)
        term.speed_offset = 0.0
        if z is None:
            return None, iters, f"shooting did not converge ({res.reason}, |F| = {res.residual_norm:.1e})"
        prob = self._problem(r, v, m0, eng, term, seq, z)      # segments for the final lengths
        res = lm_solve(prob, z)
        iters += res.iterations
        if not res.converged:
            return None, iters, f"shooting did not converge ({res.reason})"
        return res.z, iters, ""

    def _warm_z(self, warm: Plan, t_s, seq, eng):
        """Shift the previous solution to the new state time (nodes are absolute in time)."""
        if warm is None or not warm.converged or warm._z is None or warm._seq_inner != seq:
            return None
        sc = warm._scales
        dt = (t_s - warm.t0_s) / sc.time_s - (warm._lead_coast if warm.sequence == "CBC" else 0.0)
        z = warm._z.copy()
        n = len(seq)
        if dt < 0 or dt > z[-n] + 1e-12:
            return None
        p0 = z[:6]
        if seq[0] == "C":
            _, _, pr, pv = coast_arc(warm._r0n, warm._v0n, p0[:3], p0[3:], dt)
        else:
            _, _, _, pr, pv, _ = burn_arc(warm._r0n, warm._v0n, warm._m0n, p0[:3], p0[3:], dt, 1, eng)
        z[:6] = np.r_[pr, pv]
        z[-n] -= dt
        return z

    def _solve_direct(self, r, v, m0, eng, term, sc, seq, warm, t_s):
        z0 = self._warm_z(warm, t_s, seq, eng) if warm is not None else None
        iters = 0
        if z0 is not None:
            prob = self._problem(r, v, m0, eng, term, seq, z0)
            res = lm_solve(prob, z0)
            iters += res.iterations
            if res.converged:
                return res.z, "", iters, 0.0
        z, it, reason = self._solve_cold(r, v, m0, eng, term, seq)
        return z, reason, iters + it, 0.0

    def _s1(self, z, prob):
        """Burn-start switching function S/q of a BC-type solution (T|p_V|/(m q) - 1 + J)."""
        starts, ends, js = prob.arcs(z)
        pv = z[3:6]
        jb = sum(j for j, c in zip(js, prob.seq) if c == "B")
        return float(prob.engine.thrust * np.linalg.norm(pv) / (prob.m0 * prob.engine.q) - 1.0 + jb)

    def _solve_cbc(self, r, v, m0, eng, term, sc, warm, t_s):
        """Outer secant on the initial coast c (S(τ1) = 0), inner BC solves."""
        iters = 0
        c0 = 0.0
        zin = None
        if warm is not None and warm.converged and warm._seq_inner == "BC" and warm._z is not None:
            c0 = warm._lead_coast - (t_s - warm.t0_s) / sc.time_s
            zin = warm._z.copy() if c0 >= 0 else self._warm_z(warm, t_s, "BC", eng)
            c0 = max(c0, 0.0)

        def inner(c, zstart):
            nonlocal iters
            rc, vc, _ = propagate(r, v, c, want_stm=False) if c > 0 else (r, v, None)
            if zstart is not None:
                prob = self._problem(rc, vc, m0, eng, term, "BC", zstart)
                res = lm_solve(prob, zstart)
                iters += res.iterations
                if res.converged:
                    return res.z, prob
            z, it, _ = self._solve_cold(rc, vc, m0, eng, term, "BC")
            iters += it
            return (z, self._problem(rc, vc, m0, eng, term, "BC", z)) if z is not None else (None, None)

        z, prob = inner(c0, zin)
        if z is None:
            return None, "BC from the coasted state did not converge", iters, 0.0
        s = self._s1(z, prob)
        c = c0
        if abs(s) < S_TOL:
            return z, "", iters, c
        # secant on S1(c); S1 > 0 means the burn should start earlier
        step = -math.copysign(20.0 / sc.time_s, s)
        c_prev, s_prev, z_prev = c, s, z
        for _ in range(25):
            c_new = max(c + step, 0.0)
            if c_new == c:          # at the bound and it wants to go below: BC is optimal
                return z, "", iters, c
            z_new, prob_new = inner(c_new, z)
            if z_new is None:
                step *= 0.5
                continue
            s_new = self._s1(z_new, prob_new)
            c_prev, s_prev = c, s
            c, s, z = c_new, s_new, z_new
            if abs(s) < S_TOL or abs(c - c_prev) < 1e-6 / sc.time_s:
                return z, "", iters, c
            ds = s - s_prev
            step = -s * (c - c_prev) / ds if ds != 0 else step
            step = float(np.clip(step, -600.0 / sc.time_s, 600.0 / sc.time_s))
        return z, "", iters, c

    # ------------------------------------------------------------------------------------
    def _finish(self, plan, z, lead, r, v, m0, eng, term, sc, t_s):
        cfg = self.config
        seq_in = self._inner_seq(plan.sequence)
        if lead > 0:
            r0, v0, _ = propagate(r, v, lead, want_stm=False)
        else:
            r0, v0 = r, v
        prob = self._problem(r0, v0, m0, eng, term, seq_in, z)
        starts, ends, js = prob.arcs(z)
        d = z[-len(seq_in):]
        arcs, t = [], 0.0
        if plan.sequence == "CBC":
            arcs.append(Arc("coast", 0.0, lead * sc.time_s))
            t = lead * sc.time_s
        for di, c in zip(d, seq_in):
            arcs.append(Arc("burn" if c == "B" else "coast", t, di * sc.time_s))
            t += di * sc.time_s
        plan.arcs = arcs
        plan._z, plan._seq_inner, plan._lead_coast, plan._scales = z, seq_in, lead, sc
        plan._nseg = prob.n_seg
        plan._r0n, plan._v0n, plan._m0n = r0, v0, m0
        burn_s = sum(a.duration_s for a in arcs if a.kind == "burn")
        plan.burn_time_s = burn_s
        plan.propellant_kg = burn_s * cfg.vehicle.mass_flow_kgps
        m_end = plan.mass_kg - plan.propellant_kg
        plan.delta_v_mps = cfg.vehicle.delta_v_mps(plan.mass_kg, m_end) if m_end > 0 else float("inf")
        f = ends[-1]
        r_ei_m, v_ei_m = f.r * sc.length_m, f.v * sc.velocity_mps
        t_ei = t_s + t
        plan.ei = ei_conditions(r_ei_m, v_ei_m, t_ei - t_s, t_ei, cfg, self.target_unit)
        # validity: durations, switching signs, path constraint, propellant
        reason = _validity(plan, prob, z, starts, ends, js, d, term, sc, cfg, lead, r, v)
        plan.converged = reason == ""
        plan.reason = reason


def _continue(make_problem, set_param, z, p0, p1, max_steps=150):
    """Pseudo-arclength continuation of F(z; p) = 0 from p = p0 to p = p1.

    Arclength (not p) is the step parameter, so turning points do not stop it; p is
    scaled so both parts of the tangent weigh alike. Returns z at p1 or None.
    """
    W = None
    p = float(p0)
    direction = np.sign(p1 - p0)
    tan_prev = None
    ds = 0.25

    def fz_fp(prob, zz, pp):
        set_param(prob, pp)
        F, J = prob.jacobian(zz)
        set_param(prob, pp + 1e-7)
        Fp = (prob.residual(zz) - F) / 1e-7
        set_param(prob, pp)
        return F, J, Fp

    for _ in range(max_steps):
        prob = make_problem(z)
        F0, J, Fp = fz_fp(prob, z, p)
        if W is None:
            W = max(np.linalg.norm(np.linalg.solve(J, -Fp)), 1.0)
        t = np.linalg.svd(np.hstack([J, (Fp / W)[:, None]]))[2][-1]
        if tan_prev is None:
            t = t if t[-1] * direction > 0 else -t
        elif t @ tan_prev < 0:
            t = -t
        X0 = np.concatenate([z, [p * W]])
        for _ in range(12):
            Xp = X0 + ds * t
            X = Xp.copy()
            ok = False
            for it in range(8):
                Fz, Jz, Fpz = fz_fp(prob, X[:-1], X[-1] / W)
                if not np.all(np.isfinite(Fz)):
                    break
                if np.max(np.abs(Fz)) < 1e-10 and it > 0:
                    ok = True
                    break
                M = np.vstack([np.hstack([Jz, (Fpz / W)[:, None]]), t[None, :]])
                try:
                    X = X - np.linalg.solve(M, np.concatenate([Fz, [t @ (X - Xp)]]))
                except np.linalg.LinAlgError:
                    break
            if ok and np.all(X[-(prob.N + 1):-1] >= 0):
                break
            ds *= 0.5
        else:
            return None
        znew, pnew = X[:-1], X[-1] / W
        if _DEBUG_CONT:
            print("arc", p, pnew, ds, znew[-prob.N:] * 806.8)
        if (pnew - p1) * direction >= 0:
            w = (p1 - p) / (pnew - p)
            zz = z + w * (znew - z)
            prob = make_problem(zz)
            set_param(prob, p1)
            res = solve(prob, zz)
            return res.z if res.converged else None
        z, p, tan_prev = znew, pnew, t
        ds = ds * (2.0 if it <= 3 else (1.0 if it <= 5 else 0.6))
    return None


def _validity(plan, prob, z, starts, ends, js, d, term, sc, cfg, lead, r, v):
    if np.any(d < -1e-9) or lead < 0:
        return "negative arc duration"
    if plan.mass_kg - plan.propellant_kg < cfg.vehicle.dry_mass_kg:
        return f"needs {plan.propellant_kg:.0f} kg of propellant, only {plan.mass_kg - cfg.vehicle.dry_mass_kg:.0f} kg on board"
    lim = cfg.limits
    if plan.burn_time_s > lim.burn_time_max_s:
        return f"burn time {plan.burn_time_s:.0f} s above the {lim.burn_time_max_s:.0f} s bound"
    r_ei = term.r_ei
    # path constraint: no pass below the EI radius before EI
    seq = prob.seq
    for a, c in enumerate(seq):
        s, e = starts[a], ends[a]
        if c == "C":
            if a == len(seq) - 1:
                tof = time_to_radius(np.real(s.r), np.real(s.v), r_ei, descending=True)
                if not np.isfinite(tof) or abs(tof - d[a]) > 1e-6:
                    return "trajectory passes below EI altitude before the EI crossing"
            elif _min_radius(s.r, s.v, d[a]) < r_ei:
                return "intermediate coast passes below EI altitude"
        elif min(np.linalg.norm(s.r), np.linalg.norm(e.r)) < r_ei - 1e-9 and a != len(seq) - 1:
            return "burn passes below EI altitude"
    if lead > 0 and _min_radius(r, v, lead) < r_ei:
        return "initial coast passes below EI altitude"
    return ""


def _min_radius(r, v, dt):
    """Smallest radius on a two-body coast of length dt (nondimensional)."""
    ts = np.linspace(0.0, float(dt), 33)
    rr, _, _ = propagate(np.broadcast_to(r, (33, 3)), np.broadcast_to(v, (33, 3)), ts, want_stm=False)
    return float(np.min(np.linalg.norm(rr, axis=1)))


def ei_conditions(r_m, v_mps, time_s, t_abs_s, config, target_unit) -> dict:
    """EI report in SI: the keys used by every interface (CLI, ROS, bags)."""
    r = np.asarray(np.real(r_m), float)
    v = np.asarray(np.real(v_mps), float)
    rn, vn = np.linalg.norm(r), np.linalg.norm(v)
    out = {
        "time_s": float(time_s),
        "altitude_m": float(rn - config.profile.r_ref_m),
        "speed_mps": float(vn),
        "fpa_deg": float(math.degrees(math.asin(r @ v / (rn * vn)))),
        "range_angle_rad": float("nan"),
        "crossrange_km": float("nan"),
    }
    if target_unit is not None:
        out["range_angle_rad"] = range_angle_rad(r, target_unit)
        out["crossrange_km"] = crossrange_rad(r, v, t_abs_s, config.site, config.profile,
                                              target_unit) * config.profile.r_ref_m / 1e3
    return out

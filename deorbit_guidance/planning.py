"""Plans: solve one burn sequence from a state (with warm start), validate it, and the
thesis outer loop (target-point choice, manual coast, crossrange search; Sec. 3.4).

Public inputs and outputs are SI/ECI; the shooting problem inside is nondimensional.
CBC is solved as BC from the end of the initial coast, with the coast length found by a
secant iteration on the burn-start switching function S(τ1) = 0: on circular orbits with
fixed EI conditions the optimum is a whole family in the coast length and S(τ1) is then
redundant (docs/shooting.md), which a simultaneous Newton cannot handle well.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time

import numpy as np

from . import guess as _guess
from .arcs import burn_segment, coast_arc, peak_turn_rate, segments_for
from .config import GuidanceConfig
from .constants import J2, R_EQ_J2_M
from .perturbed import coast_j2, coast_to_radius_j2
from .kepler import propagate, time_to_radius
from .shooting import ShootingProblem, solve as lm_solve, solve
from .site import crossrange_rad, range_angle_rad, plane_intersections
from .targets import TerminalConditions
from .units import Scales, Engine

G_TOL = 1e-7              # |dBT/dc| below which the leading coast is optimal
LAST_BURN_RETARGET_S = 60.0   # a shorter last burn is not re-targeted when Newton fails
KINK_BLEND_RAD = 0.05         # kinks of the targeting functions blended on a stopped continuation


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
    _inner: object = None             # planning._Inner: the solved problem, for warm starts
    candidates: list = field(default_factory=list)   # --sequence auto: every candidate
    note: str = ""                    # e.g. a requested sequence that degenerated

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
            **({"candidates": self.candidates} if self.candidates else {}),
            **({"note": self.note} if self.note else {}),
        }

    def direction_at(self, dt_s: float):
        """Unit ECI thrust direction (primer vector) dt_s after the plan's state, or None
        outside burns. Uses the same burn segments as the solution."""
        inner = self._inner
        if inner is None:
            return None
        sc = inner.scales
        tau = dt_s / sc.time_s - inner.lead
        p0, nodes, d = _unpack(inner.z, len(inner.seq))
        cum = np.concatenate([[0.0], np.cumsum(d)])
        k = int(np.searchsorted(cum, tau, side="right") - 1)
        if tau < 0 or k >= len(inner.seq) or inner.seq[k] != "B":
            return None
        lam = p0 if k == 0 else nodes[k - 1][1]
        x = np.r_[inner.r0, inner.v0] if k == 0 else nodes[k - 1][0]
        m = inner.m0 - inner.eng_q * sum(d[a] for a in range(k) if inner.seq[a] == "B")
        r, v, pr, pv = x[:3], x[3:], lam[:3], lam[3:]
        h = d[k] / inner.n_seg[k]
        left = tau - cum[k]
        while left > 1e-15:
            step = min(h, left)
            r, v, m, pr, pv, _ = burn_segment(r, v, m, pr, pv, step, inner.eng)
            left -= step
        return pv / np.linalg.norm(pv)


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
    j2 = J2 * (R_EQ_J2_M / scales.length_m) ** 2 if config.gravity == "j2" else 0.0
    return Engine.from_vehicle(config.vehicle, scales, j2)


class Solver:
    """Solves a burn sequence from states in SI, cold or warm-started from a Plan."""

    def __init__(self, config: GuidanceConfig, sequence: str, target_unit, scan_coast: bool = False):
        self.config = config
        self.sequence = sequence
        self.scan_coast = scan_coast        # cold CBC: look over one orbit of leading coast
        self.target_unit = None if target_unit is None else np.asarray(target_unit, float)

    def solve(self, t_s, r_m, v_mps, mass_kg, warm: Plan | None = None, sequence: str | None = None,
              quick: bool = False, coast_steps: int | None = None, cheap: bool = False,
              between_burns: bool = False) -> Plan:
        """Plan `sequence` (default: the solver's) from the state at t_s. `quick`: only
        Newton from the warm start (no fallback solvers, no cold start). `coast_steps`:
        Newton steps on a leading coast (default 15 cold, 1 warm: amortised at 1 Hz).
        `cheap`: a cold solve with a short continuation and no fallbacks (for searches).
        `between_burns`: the leading coast follows a burn, so it is a shooting arc ended
        by the switching condition S = 0 (Appendix C) rather than the outer coast search;
        this keeps the next burn's timing free to absorb disturbances."""
        t_start = time.perf_counter()
        cfg = self.config
        seq = sequence or self.sequence
        sc = Scales(cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg, cfg.profile.r_ref_m)
        _guess._TIME_UNIT_S[0] = sc.time_s
        ctx = _Context(np.asarray(r_m, float) / sc.length_m, np.asarray(v_mps, float) / sc.velocity_mps,
                       mass_kg / sc.mass_kg, _engine(cfg, sc),
                       TerminalConditions(cfg.targets, sc.velocity_mps, self.target_unit, sc.length_m), sc)
        ctx.cheap = cheap
        ctx.may_end_as_b = seq == "BC"
        direct = between_burns and seq[0] == "C" and len(seq) > 1
        start = _translate(warm, t_s, seq, direct) if warm is not None else None
        if cfg.gravity == "j2" and warm is not None and getattr(warm._inner, "j2_offset", None) is not None:
            ctx.term.state_offset = warm._inner.j2_offset.copy()
            ctx.term.time_offset_s = warm._inner.j2_time_offset_s
        try:
            with np.errstate(all="ignore"):          # trial points may overflow; judged by |F|
                if quick and start is None:
                    z, reason, iters, lead = None, "no warm start", 0, 0.0
                elif seq[0] == "C" and len(seq) > 1 and not direct:
                    z, reason, iters, lead = self._solve_coast_first(ctx, seq[1:], start, quick, coast_steps)
                else:
                    # near its cutoff the last burn can no longer steer all the terminal
                    # conditions (pitch and duration act alike, the costate grows without
                    # bound and Newton fails): a short one keeps the last plan, made while its
                    # ignition time was still free, instead of the costly fallbacks
                    last_burn = start is not None and seq in ("B", "BC")
                    short_last = last_burn and start[1][-len(seq)] * sc.time_s < LAST_BURN_RETARGET_S
                    z, reason, iters = self._solve_direct(ctx, seq, None if start is None else start[1],
                                                          quick or short_last)
                    if z is None and short_last:
                        reason = f"last burn too short to re-target ({reason})"
                    lead = 0.0
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            z, reason, iters, lead = None, f"numerical failure: {exc}", 0, 0.0
        if z is not None and cfg.gravity == "j2" and (start is None or seq[0] == "B"):
            # (during a leading coast the offset of the last plan is held; it is updated
            # from the first burn on, when the final coast it describes is near)
            with np.errstate(all="ignore"):      # its re-solves' trial points, as above
                z, it2 = self._j2_offsets(ctx, seq, z, lead, max_iter=12 if start is None else 3)
            iters += it2
            if z is None:
                reason = "J2 offset iteration did not converge"
        note = ""
        if z is not None and ctx.solved_seq not in (None, seq):
            # BC ended as B: no BC with a positive final coast; later solves continue as B
            seq = self.sequence = ctx.solved_seq
            note = "BC has no solution with a positive final coast here: its zero-coast bound, B (burn to EI)"
        plan = Plan(False, reason, seq, cfg.targets.name, t_s, target_unit=self.target_unit, mass_kg=mass_kg,
                    note=note)
        plan.iterations = iters
        if z is not None:
            self._finish(plan, ctx, z, lead, seq, direct)
            plan._inner.j2_offset = None if ctx.term.state_offset is None else ctx.term.state_offset.copy()
            plan._inner.j2_time_offset_s = ctx.term.time_offset_s
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        return plan

    def march(self, prev: Plan, t_s: float, max_halvings: int = 3):
        """Warm start for burning at t_s instead of at the start of `prev`'s first burn:
        continuation of prev's solution in the burn-start time along the orbit, with the
        tangent dz/dc from the implicit-function theorem and step halving. Exact to
        first order for any orbit (the rotation of `_shifted` is exact only on circles)."""
        inner = getattr(prev, "_inner", None)
        if inner is None or not prev.converged:
            return None
        sc, seq = inner.scales, inner.seq
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if self.config.gravity == "j2" and inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
        r, v, z = inner.r0, inner.v0, inner.z
        left = (t_s - inner.t0_s) / sc.time_s
        step, halvings = abs(left), 0
        with np.errstate(all="ignore"):
            while abs(left) > 1e-12:
                step = math.copysign(min(abs(step), abs(left)), left)
                ctx = _Context(r, v, inner.m0, inner.eng, term, sc)
                try:
                    zp = z + step * _burn_start_tangent(ctx, seq, z)
                    rn, vn, _ = propagate(r, v, step, want_stm=False)
                    res = lm_solve(_Context(rn, vn, inner.m0, inner.eng, term, sc).problem(seq, zp), zp, quick=True)
                except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                    res = None
                if res is not None and res.converged:
                    r, v, z, left = rn, vn, res.z, left - step
                    step *= 1.5
                else:
                    halvings += 1
                    if halvings > max_halvings:
                        return None
                    step *= 0.5
        new = Plan(True, "", prev.sequence, prev.targets, t_s, arcs=prev.arcs)
        new._inner = _Inner(seq, z, 0.0, r, v, inner.m0, sc, inner.n_seg, t_s, inner.eng, inner.j2_offset,
                            inner.j2_time_offset_s)
        return new

    def end_switching(self, plan: Plan) -> float:
        """S/q at EI of a plan ending in a burn: T|p_V|/(m q) - 1 (p_m = 0 there). At or
        above 0 the engine should still be on at EI, so no final coast can be optimal."""
        inner = plan._inner
        sc = inner.scales
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        prob = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term, inner.n_seg)
        f = prob.arcs(inner.z)[1][-1]
        return float(inner.eng.thrust * np.linalg.norm(np.real(f.pv)) / (np.real(f.m) * inner.eng.q) - 1.0)

    def burn_time_slope(self, plan: Plan) -> float:
        """d(total burn time)/d(burn start) of a burn-first plan (s per s)."""
        inner = plan._inner
        sc = inner.scales
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
        ctx = _Context(inner.r0, inner.v0, inner.m0, inner.eng, term, sc)
        burns = np.array([c == "B" for c in inner.seq])
        with np.errstate(all="ignore"):
            dz = _burn_start_tangent(ctx, inner.seq, inner.z)
        return float(dz[-len(inner.seq):][burns].sum())

    # --- direct problem (first arc is a burn, or a lone coast) ----------------------------
    def _solve_direct(self, ctx, seq, z0, quick=False):
        iters = 0
        if z0 is not None:
            res = lm_solve(ctx.problem(seq, z0), z0, quick=quick)
            iters += res.iterations
            if res.converged or quick:
                return (res.z if res.converged else None), res.reason, iters
        z, it, reason = self._solve_cold(ctx, seq)
        return z, reason, iters + it

    def _solve_cold(self, ctx, seq):
        """Cold solve from the reduced guess. Above the transfer-orbit apogee limit the
        guess meets only the flight-path angle; the solve then starts at the EI speed it
        reaches and is continued (pseudo-arclength) to the target speed. Near the limit,
        where the full reduced solution sits at a fork, the continuation is the fallback."""
        z, iters, reason = self._solve_cold_once(ctx, seq, False)
        for pitch in ((0.0, 0.15, -0.15) if seq == "BC" and not ctx.cheap else ()):
            if z is not None:
                break
            z, it2, _ = self._solve_cold_once(ctx, seq, True, pitch)
            iters += it2
        return z, iters, ("" if z is not None else reason)

    def _solve_cold_once(self, ctx, seq, fpa_only, pitch=0.0):
        traj = _guess.reduced_plan(ctx.r, ctx.v, ctx.m0, ctx.eng, seq, ctx.term, fpa_only=fpa_only, pitch=pitch)
        if traj is None:
            return None, 0, "no initial trajectory meets the EI conditions"
        _, out = traj
        lams = _guess.fit_costate(out, seq, ctx.eng, ctx.term)
        nodes = [(np.r_[out["nodes"][a][0], out["nodes"][a][1]], lams[a]) for a in range(1, len(seq))]
        prob = ctx.problem(seq, np.asarray(out["durations"]))
        z0 = prob.pack(lams[0], nodes, out["durations"])
        term = ctx.term
        delta = term.offset_for(*out["end"][:2])
        if abs(delta) < 1e-9:
            delta = 0.0
        term.speed_offset = delta
        res = lm_solve(prob, z0)
        iters = res.iterations
        if not res.converged:
            term.speed_offset = 0.0
            return None, iters, f"shooting did not converge ({res.reason}, |F| = {res.residual_norm:.1e})"
        z = res.z
        if delta != 0.0:
            z, seq = self._continue_speed(ctx, seq, z, delta)
            if z is not None and seq == "B":
                ctx.solved_seq = seq
        term.speed_offset = 0.0
        if z is None:
            return None, iters, "the EI-speed continuation did not reach the target speed"
        res = lm_solve(ctx.problem(seq, z), z)                # segments for the final lengths
        iters += res.iterations
        if not res.converged:
            return None, iters, f"shooting did not converge ({res.reason})"
        return res.z, iters, ""

    def _continue_speed(self, ctx, seq, z, delta):
        """Continue a solution at EI speed target + delta to the target: (z, seq) or (None, seq).

        Two events can stop the path of BC (costly solves only): a kink of the targeting
        functions, where the transversality conditions jump (the path is then followed with
        the kinks blended, KINK_BLEND_RAD, and the blend removed at the end), and the final
        coast shrinking to zero, past which no BC exists: the path goes on as B (burn to EI;
        the plan is BC's zero-coast bound, as `degenerate_final_coast` for BCBC)."""
        term = ctx.term

        def set_param(_prob, d):
            term.speed_offset = d
        z1 = _continue(lambda zz: ctx.problem(seq, zz), set_param, z, delta, 0.0,
                       max_steps=25 if ctx.cheap else 150, restarts=0 if ctx.cheap else 2)
        if z1 is not None or ctx.cheap or seq != "BC" or term._w != 0.0:
            return z1, seq
        term._w = KINK_BLEND_RAD
        try:
            last = {}
            z1 = _continue(lambda zz: ctx.problem(seq, zz), set_param, z, delta, 0.0, last=last)
            if z1 is None and ctx.may_end_as_b and last and last["z"][-1] * ctx.sc.time_s < 1.0:
                seq = "B"
                zb = np.r_[last["z"][:6], last["z"][-2]]
                z1 = _continue(lambda zz: ctx.problem(seq, zz), set_param, zb, last["p"], 0.0)
        finally:
            term._w = 0.0
        if z1 is None:
            return None, seq
        term.speed_offset = 0.0
        res = lm_solve(ctx.problem(seq, z1), z1)
        if res.converged:                 # the final Θ lies outside the blend
            return res.z, seq

        def set_blend(_prob, w):          # else remove the blend by continuation
            term._w = w
        z1 = _continue(lambda zz: ctx.problem(seq, zz), set_blend, z1, KINK_BLEND_RAD, 0.0)
        term._w = 0.0
        return z1, seq

    # --- coast first: outer secant on the coast length, inner direct solves ----------------
    def _solve_coast_first(self, ctx, inner_seq, start, quick=False, coast_steps=None):
        """Leading coast c that minimises the total burn time: Newton on g(c) = dBT/dc,
        with g exact from the implicit-function theorem at each inner solution and each
        inner solve started from the prediction z + Δc·dz/dc.

        (g plays the role of the switching condition S(τ1) = 0 of the thesis, but unlike S
        it inherits the exact rotational symmetry of the model: on circular orbits with
        fixed EI conditions every coast is optimal and g vanishes to round-off.)
        """
        sc = ctx.sc
        iters = 0
        c, z = (start if start is not None else (0.0, None))
        z, reason, it = self._solve_direct(ctx.coasted(c), inner_seq, z, quick)
        iters += it
        if z is None:
            return None, f"{inner_seq} after the coast did not converge: {reason}", iters, 0.0
        burns = np.array([ch == "B" for ch in inner_seq])
        hc = 1.0 / sc.time_s
        if start is None and self.scan_coast:
            c, z = self._scan_coast(ctx, inner_seq, c, z, burns)

        def grad(cc, zz):
            prob = ctx.coasted(cc).problem(inner_seq, zz)
            _, J = prob.jacobian(zz)
            # ∂F/∂c by complex step through the coast of the initial state
            rc, vc, _ = propagate(ctx.r, ctx.v, cc + 1e-30j, want_stm=False)
            pc = ShootingProblem(rc, vc, ctx.m0, ctx.eng, inner_seq, ctx.term, prob.n_seg)
            Fc = pc.residual(zz.astype(complex)).imag / 1e-30
            dz = np.linalg.solve(J, -Fc)
            return float(dz[-len(inner_seq):][burns].sum()), dz

        def resolve(cc, zp):
            nonlocal iters
            res = lm_solve(ctx.coasted(cc).problem(inner_seq, zp), zp, quick=True)
            iters += res.iterations
            return res.z if res.converged else None

        if start is not None and it == 0 and abs(getattr(self, "_last_g", 1.0)) < G_TOL:
            return z, "", iters, c          # unchanged solution of an optimal coast: still optimal
        g, dz = grad(c, z)
        self._last_g = g
        # warm (1 Hz): one Newton step on the coast per cycle, the optimisation is amortised
        for _ in range(coast_steps if coast_steps is not None else (15 if start is None else 1)):
            if abs(g) < G_TOL:
                break
            zh = resolve(c + hc, z + hc * dz)
            if zh is None:
                break
            gh, _ = grad(c + hc, zh)
            gp = (gh - g) / hc
            step = -g / gp if gp > 0 else -math.copysign(60.0 / sc.time_s, g)
            step = float(np.clip(step, -600.0 / sc.time_s, 600.0 / sc.time_s))
            if c + step < 0:
                step = -c
                if step == 0:           # the optimum wants a negative coast: none
                    break
            for _h in range(6):
                zn = resolve(c + step, z + step * dz)
                if zn is not None:
                    break
                step *= 0.5
            else:
                break
            c, z = c + step, zn
            g, dz = grad(c, z)
            self._last_g = g
            if abs(step) < 1e-4 / sc.time_s:
                break
        return z, "", iters, c

    def _scan_coast(self, ctx, inner_seq, c0, z0, burns, n=24):
        """Coarse global look over one orbit of leading coast (the burn-time landscape in
        c is multimodal with the range-dependent sets), each point warm-started from the
        previous solution rotated along the orbit; returns the best (c, z)."""
        n_hat = np.cross(ctx.r, ctx.v)
        n_hat /= np.linalg.norm(n_hat)
        a = 1.0 / (2.0 / np.linalg.norm(ctx.r) - ctx.v @ ctx.v)
        period = 2 * math.pi * a ** 1.5
        best = (float(z0[-len(inner_seq):][burns].sum()), c0, z0)
        zp, cp = z0, c0
        for k in range(1, n):
            c = c0 + k * period / n
            zw = _rotate(zp, len(inner_seq), n_hat, (c - cp) * a ** -1.5)
            res = lm_solve(ctx.coasted(c).problem(inner_seq, zw), zw, quick=True)
            if not res.converged:
                continue
            zp, cp = res.z, c
            bt = float(res.z[-len(inner_seq):][burns].sum())
            if bt < best[0] - 1e-9:
                best = (bt, c, res.z)
        return best[1], best[2]

    def _j2_offsets(self, ctx, seq, z, lead, max_iter=12, tol=1e-8):
        """J2-aware terminal conditions by the Shuttle's offset-target idea: the final coast
        is flown with J2 from the end of the last burn, its EI state's difference from the
        Keplerian one (radial/along/normal frame) shifts the terminal conditions, and the
        plan is re-solved from the warm solution until the offset stops changing. The burns
        carry J2 in their perturbation term (Engine.j2)."""
        inner_seq = seq[1:] if (seq[0] == "C" and len(seq) > 1) else seq
        if inner_seq[-1] != "C":
            return z, 0
        sc, term = ctx.sc, ctx.term
        sub = ctx.coasted(lead)
        iters = 0
        prev = None                                     # Anderson(1) acceleration
        for _ in range(max_iter):
            prob = sub.problem(inner_seq, z)
            _, ends, _ = prob.arcs(z)
            rb, vb = np.real(ends[-2].r), np.real(ends[-2].v)
            rk, vk = np.real(ends[-1].r), np.real(ends[-1].v)
            hit = coast_to_radius_j2(rb * sc.length_m, vb * sc.velocity_mps, term.r_ei * sc.length_m,
                                     sc.mu_m3ps2, float(z[-1]) * sc.time_s)
            if hit is None:
                return None, iters
            t_hit, rj, vj = hit
            term.time_offset_s = t_hit - float(z[-1]) * sc.time_s
            fo = term.offset_between(rk, vk, rj / sc.length_m, vj / sc.velocity_mps)
            o = np.zeros(6) if term.state_offset is None else term.state_offset
            g = fo - o
            if np.max(np.abs(g)) < tol:
                return z, iters
            new = fo
            if prev is not None:
                dg = g - prev[1]
                if dg @ dg > 0:
                    new = fo - (dg @ g) / (dg @ dg) * (fo - prev[2])
            prev = (o, g, fo)
            term.state_offset = new
            res = lm_solve(sub.problem(inner_seq, z), z)
            iters += res.iterations
            if not res.converged:
                return None, iters
            z = res.z
        return z, iters

    # --- results -------------------------------------------------------------------------
    def _finish(self, plan, ctx, z, lead, seq, direct=False):
        cfg, sc = self.config, ctx.sc
        inner_seq = seq[1:] if (seq[0] == "C" and len(seq) > 1 and not direct) else seq
        sub = ctx.coasted(lead)
        prob = sub.problem(inner_seq, z)
        starts, ends, js = prob.arcs(z)
        d = z[-len(inner_seq):]
        arcs, t = [], 0.0
        if inner_seq is not seq:
            arcs.append(Arc("coast", 0.0, lead * sc.time_s))
            t = lead * sc.time_s
        for di, c in zip(d, inner_seq):
            arcs.append(Arc("burn" if c == "B" else "coast", t, di * sc.time_s))
            t += di * sc.time_s
        plan.arcs = arcs
        plan._inner = _Inner(inner_seq, z, lead, sub.r, sub.v, sub.m0, sc, prob.n_seg,
                             plan.t0_s + lead * sc.time_s, ctx.eng)
        burn_s = sum(a.duration_s for a in arcs if a.kind == "burn")
        plan.burn_time_s = burn_s
        plan.propellant_kg = burn_s * cfg.vehicle.mass_flow_kgps
        m_end = plan.mass_kg - plan.propellant_kg
        plan.delta_v_mps = cfg.vehicle.delta_v_mps(plan.mass_kg, m_end) if m_end > 0 else float("inf")
        r_ei, v_ei = ctx.term.shifted(ends[-1].r, ends[-1].v)    # J2-aware: the J2-predicted EI state
        if ctx.term.state_offset is not None:
            t += ctx.term.time_offset_s
        plan.ei = ei_conditions(r_ei * sc.length_m, v_ei * sc.velocity_mps, t, plan.t0_s + t, cfg, self.target_unit)
        reason = _validity(plan, prob, starts, ends, d, ctx.term, cfg, lead, ctx.r, ctx.v)
        plan.converged = reason == ""
        plan.reason = reason


@dataclass
class _Inner:
    """The solved direct problem behind a plan (nondimensional), for warm starts."""
    seq: str
    z: np.ndarray
    lead: float
    r0: np.ndarray
    v0: np.ndarray
    m0: float
    scales: Scales
    n_seg: list
    t0_s: float               # absolute time of the inner problem's start
    eng: Engine = None
    j2_offset: np.ndarray | None = None     # J2-aware guidance: EI state offset (RTN, nondim)
    j2_time_offset_s: float = 0.0           # and the J2 EI time less the Keplerian one

    @property
    def eng_q(self):
        return self.eng.q


class _Context:
    """Nondimensional problem data for one solve."""

    def __init__(self, r, v, m0, eng, term, sc, cheap=False):
        self.r, self.v, self.m0, self.eng, self.term, self.sc = r, v, m0, eng, term, sc
        self.cheap = cheap                 # cold solves: short continuation, no fallbacks
        self.may_end_as_b = False          # a burn-first BC solve (not CBC's inner BC)
        self.solved_seq = None             # set when such a solve ended as B

    def coasted(self, c):
        if c <= 0:
            return self
        rc, vc, _ = propagate(self.r, self.v, c, want_stm=False)
        return _Context(rc, vc, self.m0, self.eng, self.term, self.sc, self.cheap)

    def problem(self, seq, z_or_d):
        """The shooting problem with burn segments for z's durations and, when z is a
        full solution vector, the fastest turn of each burn's primer."""
        z = np.real(np.asarray(z_or_d))
        d = z[-len(seq):]
        full = z.size == 13 * (len(seq) - 1) + 7
        nseg = []
        for a, (di, c) in enumerate(zip(d, seq)):
            if c != "B":
                nseg.append(1)
                continue
            turn_dps = 0.0
            if full:
                o = 6 + 12 * (a - 1)
                r, lam = (self.r, z[:6]) if a == 0 else (z[o:o + 3], z[o + 6:o + 12])
                turn_dps = math.degrees(peak_turn_rate(r, lam[:3], lam[3:], di)) / self.sc.time_s
            nseg.append(segments_for(di * self.sc.time_s, turn_dps))
        return ShootingProblem(self.r, self.v, self.m0, self.eng, seq, self.term, nseg)


def _burn_start_tangent(ctx, seq, z):
    """dz/dc: how the solution from (ctx.r, ctx.v) moves when the start slides along the
    Keplerian orbit (dr/dc = v, dv/dc = -r/|r|³), by the implicit-function theorem."""
    prob = ctx.problem(seq, z)
    _, J = prob.jacobian(z)
    h = 1e-30
    a = -ctx.r / np.linalg.norm(ctx.r) ** 3
    pc = ShootingProblem(ctx.r + 1j * h * ctx.v, ctx.v + 1j * h * a, ctx.m0, ctx.eng, seq, ctx.term, prob.n_seg)
    return np.linalg.solve(J, -pc.residual(z.astype(complex)).imag / h)


def _eccentricity(r, v, mu):
    r, v = np.asarray(r, float), np.asarray(v, float)
    e = ((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu
    return float(np.linalg.norm(e))


def _switching(z, prob):
    """S/q at the start of the first (burn) arc: T|p_V|/(m q) - 1 + ∫ T|p_V|/m² (p_m)."""
    _, _, js = prob.arcs(z)
    jb = sum(j for j, c in zip(js, prob.seq) if c == "B")
    return float(prob.engine.thrust * np.linalg.norm(z[3:6]) / (prob.m0 * prob.engine.q) - 1.0 + jb)


def remaining_sequence(plan: Plan, t_s: float) -> str:
    """The part of the plan's sequence still ahead at t_s ('' once the last burn is over)."""
    seq = ""
    for a in plan.arcs:
        if plan.t0_s + a.start_s + a.duration_s > t_s + 1e-9:
            seq += "B" if a.kind == "burn" else "C"
    return seq if "B" in seq else ""


def _translate(warm: Plan, t_s, seq, direct=False):
    """Warm start for `seq` at t_s from a previous plan: (lead coast, z) or None.

    Node states and costates are at absolute times, so they carry over; only the arc in
    progress is shortened (and its costate advanced to t_s). `direct`: a leading coast is
    an arc of the shooting problem (Solver.solve between_burns), not a separate lead.
    """
    inner = getattr(warm, "_inner", None)
    if inner is None or not warm.converged:
        return None
    sc = inner.scales
    e = (t_s - inner.t0_s) / sc.time_s
    iseq, z = inner.seq, inner.z
    N = len(iseq)
    coast_first = seq[0] == "C" and len(seq) > 1
    if e <= 1e-12:
        if coast_first and not direct and seq[1:] == iseq:
            return max(-e, 0.0), z.copy()
        return (0.0, z.copy()) if e > -1e-12 and seq == iseq else None
    p0, nodes, d = _unpack(z, N)
    cum = np.concatenate([[0.0], np.cumsum(d)])
    k = int(np.searchsorted(cum, e, side="right") - 1)
    if k >= N:
        return None
    into = e - cum[k]
    lam_k = p0 if k == 0 else nodes[k - 1][1]
    x_k = np.r_[inner.r0, inner.v0] if k == 0 else nodes[k - 1][0]
    if direct:
        if seq != iseq[k:] or iseq[k] != "C":
            return None
        _, _, pr, pv = coast_arc(x_k[:3], x_k[3:], lam_k[:3], lam_k[3:], into)
        dd = d[k:].copy()
        dd[0] -= into
        return 0.0, _pack(np.r_[pr, pv], nodes[k:], dd)
    if iseq[k] == "C":
        # inside a coast: a coast-first problem whose inner part starts at arc k+1
        if not coast_first or k + 1 >= N or seq[1:] != iseq[k + 1:]:
            return None
        return d[k] - into, _pack(nodes[k][1], nodes[k + 1:], d[k + 1:])
    if coast_first or seq != iseq[k:]:
        return None
    # advance the burn costate by `into` with the closed-form solution (3.15)
    w = np.linalg.norm(x_k[:3]) ** -1.5
    c, s_ = math.cos(w * into), math.sin(w * into)
    pr, pv = lam_k[:3], lam_k[3:]
    dd = d[k:].copy()
    dd[0] -= into
    return 0.0, _pack(np.r_[w * s_ * pv + c * pr, c * pv - s_ * pr / w], nodes[k:], dd)


def _rotate(z, N, axis, angle):
    """Rotate every 3-vector of a shooting vector about `axis` (durations unchanged)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    out = z.copy()
    out[:-N] = (z[:-N].reshape(-1, 3) @ R.T).ravel()
    return out


def _unpack(z, N):
    p0 = z[:6]
    nodes = [(z[6 + 12 * i:12 + 12 * i], z[12 + 12 * i:18 + 12 * i]) for i in range(N - 1)]
    return p0, nodes, z[-N:]


def _pack(p0, nodes, d):
    return np.concatenate([p0] + [np.r_[x, lam] for x, lam in nodes] + [np.asarray(d)])


def _continue(make_problem, set_param, z, p0, p1, max_steps=150, last=None, restarts=0):
    """Pseudo-arclength continuation of F(z; p) = 0 from p = p0 to p = p1.

    Arclength (not p) is the step parameter, so turning points do not stop it; p is
    scaled so both parts of the tangent weigh alike. Returns z at p1 or None; `last`
    (a dict) receives the last point reached, z and p.

    Where no step succeeds (the path is not smooth there: a burn whose primer passes
    near zero, where the thrust direction turns over in seconds, or a change of the
    burn's segment count) up to `restarts` times the point is re-solved at fixed p and
    the path restarted from it with a fresh tangent and a long first step, which steps
    over the rough stretch (circular-25 BC, thesis profile).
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

    jac = None                          # (J, F_p) from the last corrector pass, for the tangent
    for _ in range(max_steps):
        prob = make_problem(z)
        J, Fp = jac if jac is not None else fz_fp(prob, z, p)[1:]
        if W is None:
            W = max(np.linalg.norm(np.linalg.solve(J, -Fp)), 1.0)
        t = np.linalg.svd(np.hstack([J, (Fp / W)[:, None]]))[2][-1]
        if tan_prev is None:
            t = t if t[-1] * direction > 0 else -t
            if abs(t[-1]) > 1e-12:      # first step: the linear prediction of the whole way, at most
                ds = max(ds, min(abs(p1 - p) * W / abs(t[-1]), 4.0))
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
                jac = (Jz, Fpz)
                break
            ds *= 0.5
        else:
            if restarts <= 0:
                return None
            restarts -= 1
            prob = make_problem(z)
            set_param(prob, p)
            res = solve(prob, z)
            if not np.all(np.isfinite(res.z)):
                return None
            z, W, tan_prev, jac, ds = res.z, None, None, None, 0.25
            continue
        znew, pnew = X[:-1], X[-1] / W
        if (pnew - p1) * direction >= 0:
            w = (p1 - p) / (pnew - p)
            zz = z + w * (znew - z)
            prob = make_problem(zz)
            set_param(prob, p1)
            res = solve(prob, zz)
            return res.z if res.converged else None
        z, p, tan_prev = znew, pnew, t
        if last is not None:
            last["z"], last["p"] = z, p
        ds = ds * (2.0 if it <= 3 else (1.0 if it <= 5 else 0.6))
    return None


def _validity(plan, prob, starts, ends, d, term, cfg, lead, r, v):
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


# --- outer loop (thesis Sec. 3.4) ------------------------------------------------------------

def choose_target(t_s, r_m, v_mps, config: GuidanceConfig, other: bool = False):
    """The targeted point 1_HAC (thesis selection rule) and its site-arrival time t_k."""
    mu = config.profile.mu_m3ps2
    p1, p2 = plane_intersections(r_m, v_mps, config.site, config.profile, t_s, mu)
    first = p1 if (p1.vehicle_time_s - t_s) < (p1.site_time_s - t_s) else p2
    if other:
        first = p2 if first is p1 else p1
    return first


def orbital_period_s(r_m, v_mps, mu):
    a = 1.0 / (2.0 / np.linalg.norm(r_m) - (np.asarray(v_mps) @ v_mps) / mu)
    return 2 * math.pi * math.sqrt(a ** 3 / mu)


def plan_deorbit(t_s, r_m, v_mps, mass_kg, config: GuidanceConfig, sequence: str | None = None) -> Plan:
    """Full plan from a state (thesis Sec. 3.4, improved): pick the target point by the
    thesis rule and start from its manual coast (whole orbits); then, instead of taking
    the first 5-s search step that meets the crossrange tolerance, solve on a grid of
    burn-start times across the whole window in which the EI crossrange is within
    tolerance (each warm-started from its neighbour rotated along the orbit) and keep the
    least burn time. If none is acceptable try the other point, then wider burn-time
    bounds. Returns the plan from the state at the end of the manual coast.
    """
    r, v = check_state(r_m, v_mps, mass_kg, config)
    t_start = time.perf_counter()
    seq = sequence or config.sequence
    if config.gravity == "j2":
        return _plan_j2(t_s, r, v, mass_kg, config, seq, t_start)
    mu = config.profile.mu_m3ps2
    lim = config.limits
    P = orbital_period_s(r, v, mu)
    last, total_iters = None, 0
    circular = _eccentricity(r, v, mu) < 1e-4
    searched = {}                   # per target point: (solver, plans); bmax only filters them
    for widen in (1.0, 1.5, 2.5):
        bmax = lim.burn_time_max_s * widen
        for other in (False, True):
            if other and circular and not searched[False][1]:
                searched[True] = searched[False]     # on a circle no start converged for either point
            if other not in searched:
                pt = choose_target(t_s, r, v, config, other)
                t_k = pt.site_time_s - t_s
                c0 = max((math.floor(t_k / P) - 1) * P, 0.0)
                solver = Solver(config, seq, pt.unit)
                first = _first_plan(solver, t_s, r, v, mass_kg, c0, P, circular)
                total_iters += first.iterations
                last = first
                plans = []
                if first.converged:
                    # off a circle the search only seeds each revolution's local optimum:
                    # the leading coast (CBC) or the burn start (refined after) is optimised
                    grid = _window_grid(first, c0, t_s, config, pt.unit, P, spacing_s=150.0 if circular else P / 8)
                    if circular:
                        plans = _search_circular(solver, first, grid, t_s, r, v, mass_kg, mu)
                    else:
                        plans = _search_marching(solver, first, grid, t_s, r, v, mass_kg, mu, seq)
                    total_iters += sum(p.iterations for p in plans)
                searched[other] = (solver, plans)
            solver, plans = searched[other]
            best = None
            for plan in plans:
                if _acceptable(plan, lim, bmax) and (best is None or plan.burn_time_s < best.burn_time_s - 1e-6):
                    best = plan
            if best is not None and not circular and seq[0] == "B":
                ref = _refine_burn_start(solver, best, t_s, r, v, mass_kg, mu)
                total_iters += ref.iterations
                if _acceptable(ref, lim, bmax) and ref.burn_time_s < best.burn_time_s:
                    best = ref
            if best is not None and seq[0] == "C" and len(seq) > 1:
                # the grid took one coast step per point: finish the coast optimisation
                rc, vc = _coast_si(r, v, best.manual_coast_s, mu)
                pol = solver.solve(best.t0_s, rc, vc, mass_kg, warm=best, coast_steps=15)
                total_iters += pol.iterations
                if _acceptable(pol, lim, bmax) and pol.burn_time_s <= best.burn_time_s + 1e-9:
                    pol.manual_coast_s = best.manual_coast_s
                    best = pol
            if best is not None:
                best.iterations = total_iters
                best.solve_time_ms = (time.perf_counter() - t_start) * 1e3
                if best.sequence != seq and not best.note:
                    best.note = (f"{seq} has no solution with a positive final coast: its zero-coast bound "
                                 f"{best.sequence} (S/q at EI = {solver.end_switching(best):+.4f})")
                return best
    if seq.endswith("BCBC"):
        deg = degenerate_final_coast(t_s, r, v, mass_kg, config, seq)
        if deg is not None:
            deg.solve_time_ms = (time.perf_counter() - t_start) * 1e3
            return deg
    if last is None:
        last = Plan(False, "no plan", seq, config.targets.name, t_s)
    last.converged = False
    last.reason = (last.reason + "; " if last.reason else "") + \
        "no plan meets the crossrange tolerance and burn-time bounds"
    last.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return last


J2_CROSSRANGE_MARGIN_M = 5e3


def _plan_j2(t_s, r, v, mass_kg, config, seq, t_start):
    """J2-aware outer loop: search with the Keplerian model, fly its manual coast with J2
    and make the chosen plan J2-aware from there. The Keplerian search does not see the
    nodal regression over the manual coast, so when the J2 plan's EI crossrange exceeds the
    tolerance the search is repeated with the tolerance tightened by J2's change of the
    crossrange (and a margin), at most three times."""
    mu = config.profile.mu_m3ps2
    tol = config.limits.crossrange_tol_m
    kcfg = replace(config, gravity="kepler")
    iters = 0
    for _ in range(4):
        kep = plan_deorbit(t_s, r, v, mass_kg, kcfg, seq)
        iters += kep.iterations
        if not kep.converged:
            kep.iterations = iters
            return kep
        rc, vc = coast_j2(r, v, kep.manual_coast_s, mu)
        plan = Solver(config, kep.sequence, kep.target_unit).solve(t_s + kep.manual_coast_s, rc, vc, mass_kg,
                                                                  warm=kep)
        plan.manual_coast_s, plan.note = kep.manual_coast_s, kep.note
        iters += plan.iterations
        plan.iterations = iters
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        if not plan.converged or plan.ei["crossrange_km"] * 1e3 <= tol:
            return plan
        shift = (plan.ei["crossrange_km"] - kep.ei["crossrange_km"]) * 1e3     # J2's change of the crossrange
        tighter = min(kcfg.limits.crossrange_tol_m, tol - shift) - J2_CROSSRANGE_MARGIN_M
        if tighter <= 0:
            break
        kcfg = replace(kcfg, limits=replace(kcfg.limits, crossrange_tol_m=tighter))
    plan.converged = False
    plan.reason = (f"J2 EI crossrange {plan.ei['crossrange_km']:.1f} km exceeds the tolerance "
                   f"{tol / 1e3:.0f} km after re-searching with a tightened tolerance")
    return plan


def degenerate_final_coast(t_s, r, v, mass_kg, config, seq="BCBC", shorter: Plan | None = None):
    """When `seq` (…BC) has no solution with a positive final coast: its optimum lies on
    the bound of a zero final coast, i.e. it is the plan without that coast (BCB), if the
    switching function there says the engine should still be on at EI. Returns that plan
    with a note, or None."""
    short = seq[:-1]
    if shorter is None:
        shorter = plan_deorbit(t_s, r, v, mass_kg, config, short)
    if not shorter.converged:
        return None
    s_f = Solver(config, short, shorter.target_unit).end_switching(shorter)
    if s_f < 0:
        return None
    shorter.note = (f"{seq}: no solution with a positive final coast; its optimum is the bound of a zero "
                    f"final coast, the {short} plan (S/q at EI = {s_f:+.3g} >= 0: the engine should still be on)")
    return shorter


def _first_plan(solver, t_s, r, v, mass_kg, c0, period, circular):
    """A first converged plan from a burn start at or after c0 (some starts do not
    converge cold). On an elliptic orbit the starts are tried nearest the periapsis first
    (with the EI speed constrained the optimal deorbit point is near perigee, thesis
    Sec. 5.3), all with cheap cold solves before four with the costly continuation."""
    mu = solver.config.profile.mu_m3ps2
    ks = list(range(8))
    if not circular:
        rc, vc = _coast_si(r, v, c0, mu)
        t_peri = _time_to_periapsis(rc, vc, mu, period)
        ks.sort(key=lambda k: abs(((k * period / 8 - t_peri + 0.5 * period) % period) - 0.5 * period + period / 16))
    first = None
    for cheap, tries in ((True, ks), (False, ks[:4])):
        for k in tries:
            c1 = c0 + k * period / 8
            rc, vc = _coast_si(r, v, c1, mu)
            plan = solver.solve(t_s + c1, rc, vc, mass_kg, cheap=cheap)
            plan.manual_coast_s = c1
            if first is not None:
                plan.iterations += first.iterations
            first = plan
            if plan.converged:
                return first
    return first


def _search_circular(solver, first, grid, t_s, r, v, mass_kg, mu):
    """Plans at each burn start of the grid, each warm-started from its neighbour rotated
    along the orbit (exact on a circular orbit), one coast step each; where that fails
    (a kink of the targeting functions in between), by continuation, then a cheap cold
    solve. The warm chain follows one branch of solutions, and where the targeting
    functions allow a steep and a shallow EI the two branches differ by up to 45 % in burn
    time (circular-1, Set 3, thesis profile: 378 s against 261 s), so every point also gets
    a cheap cold solve; both are candidates and the chain goes on from the shorter burn.
    (Only sets 1 and 3 have EI conditions that depend on the range angle.)"""
    two_branches = solver.config.targets.name in ("set1", "set3")
    plans, prev = [], first
    for c in grid:
        rc, vc = _coast_si(r, v, c, mu)
        plan = solver.solve(t_s + c, rc, vc, mass_kg, warm=_shifted(prev, t_s + c - prev.t0_s), quick=True)
        if not plan.converged:
            warm = solver.march(prev, t_s + c)
            if warm is not None:
                plan = solver.solve(t_s + c, rc, vc, mass_kg, warm=warm, quick=True)
        cold = solver.solve(t_s + c, rc, vc, mass_kg, cheap=True) if two_branches or not plan.converged else plan
        if cold is not plan and cold.converged and plan.converged:
            other = cold
            if cold.burn_time_s < plan.burn_time_s - 1e-6:
                plan, other = cold, plan
            other.manual_coast_s = c
            plans.append(other)
        elif not plan.converged:                # a regime change in between: start afresh
            plan = cold
        plan.manual_coast_s = c
        if plan.converged:
            plans.append(plan)
            prev = plan
    return plans


def _search_marching(solver, first, grid, t_s, r, v, mass_kg, mu, seq):
    """Plans across the grid on a non-circular orbit: continuation in the burn-start time
    outwards from the first plan in both directions (Solver.march), the leading coast of
    CBC optimised at each point, so that points a plan coasts past are the same plan and
    skipped. Where the continuation fails (a fold of the solution branch) one cheap cold
    solve is tried; points where neither works are left out."""
    coast_first = seq[0] == "C" and len(seq) > 1
    c_first = first.t0_s - t_s
    i0 = int(np.searchsorted(grid, c_first))
    plans = [first]
    for order in (range(i0, len(grid)), range(i0 - 1, -1, -1)):
        prev = first
        for i in order:
            c = grid[i]
            if coast_first and prev._inner.t0_s > t_s + c + 1e-6 and c > prev.t0_s - t_s:
                continue                # the last plan coasts past this burn start: same plan
            rc, vc = _coast_si(r, v, c, mu)
            warm = solver.march(prev, t_s + c)
            plan = None
            if warm is not None:
                plan = solver.solve(t_s + c, rc, vc, mass_kg, warm=warm, quick=True, coast_steps=15)
            if plan is None or not plan.converged:
                plan = solver.solve(t_s + c, rc, vc, mass_kg, cheap=True)
            plan.manual_coast_s = c
            if plan.converged:
                plans.append(plan)
                prev = plan
    return plans


def _refine_burn_start(solver, plan, t_s, r, v, mass_kg, mu, max_iter=12):
    """Least burn time over the burn start of a burn-first plan: Newton on
    g(c) = dBT/dc (exact from the implicit-function theorem, Solver.burn_time_slope) with
    a secant second derivative, each step by continuation (Solver.march)."""
    h = 5.0

    def at(p, dt):
        c = p.t0_s + dt - t_s
        if c < 0:
            return None
        warm = solver.march(p, p.t0_s + dt)
        if warm is None:
            return None
        rc, vc = _coast_si(r, v, c, mu)
        q = solver.solve(t_s + c, rc, vc, mass_kg, warm=warm, quick=True)
        q.manual_coast_s = c
        return q if q.converged else None

    g = solver.burn_time_slope(plan)
    iters = 0
    for _ in range(max_iter):
        ph = at(plan, h)
        if ph is None:
            break
        gh = solver.burn_time_slope(ph)
        gp = (gh - g) / h
        step = -g / gp if gp > 0 else -math.copysign(120.0, g)
        step = float(np.clip(step, -600.0, 600.0))
        for _h in range(5):
            pn = at(plan, step)
            if pn is not None and pn.burn_time_s <= plan.burn_time_s + 1e-9:
                break
            step *= 0.5
        else:
            break
        iters += pn.iterations
        plan, g = pn, solver.burn_time_slope(pn)
        if abs(step) < 1e-3 or abs(g) < 1e-9:
            break
    plan.iterations = iters
    return plan


def _time_to_periapsis(r, v, mu, period):
    r, v = np.asarray(r, float), np.asarray(v, float)
    e_vec = ((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu
    e = np.linalg.norm(e_vec)
    nu = math.atan2(np.cross(e_vec, r) @ np.cross(r, v) / np.linalg.norm(np.cross(r, v)), e_vec @ r)
    E = 2 * math.atan2(math.sqrt(1 - e) * math.sin(nu / 2), math.sqrt(1 + e) * math.cos(nu / 2))
    M = E - e * math.sin(E)
    return ((-M) % (2 * math.pi)) / (2 * math.pi) * period


def _acceptable(plan, lim, bmax):
    return plan.converged and plan.ei["crossrange_km"] * 1e3 <= lim.crossrange_tol_m and plan.burn_time_s <= bmax


def _crossrange_at(t_ei, config, target_unit, normal):
    """Crossrange (rad) of the site at EI time t_ei for a plan shape (vectorised in t)."""
    prof, site = config.profile, config.site
    lat = math.radians(site.lat_deg)
    lon = math.radians(site.lon_deg + prof.earth_angle_deg) + prof.omega_earth_radps * np.asarray(t_ei)
    s = np.stack([math.cos(lat) * np.cos(lon), math.cos(lat) * np.sin(lon), np.full_like(lon, math.sin(lat))], -1)
    if prof.crossrange == "target":
        return np.arccos(np.clip(s @ target_unit, -1, 1))
    return np.abs(np.arcsin(np.clip(s @ normal, -1, 1)))


def _window_grid(plan, c0, t_s, config, target_unit, period, n_max=40, spacing_s=150.0):
    """Burn-start coasts (from t_s) across the first window, at or after c0, in which the
    predicted EI crossrange is within tolerance (predicted with this plan's EI delay)."""
    inner = plan._inner
    normal = np.cross(inner.r0, inner.v0)
    normal = normal / np.linalg.norm(normal)
    step = config.limits.search_step_s
    cs = c0 + np.arange(0.0, 3 * period + 86400.0, step)
    cr = _crossrange_at(t_s + cs + plan.ei["time_s"], config, target_unit, normal)
    ok = cr * config.profile.r_ref_m <= config.limits.crossrange_tol_m
    if not ok.any():
        return []
    i0 = int(np.argmax(ok))
    i1 = i0 + int(np.argmin(ok[i0:])) if not ok[i0:].all() else len(cs)
    lo, hi = cs[i0], cs[i1 - 1]
    n = int(min(n_max, max(2, math.ceil((hi - lo) / spacing_s) + 1)))
    grid = np.linspace(lo, hi, n)
    return [float(step * round(c / step)) if c > lo else float(lo) for c in grid]


def _shifted(plan: Plan, dt_s: float):
    """The plan moved dt_s later along its orbit: every vector rotated about the orbit
    normal by the mean motion times dt_s. Exact for a circular orbit in a central field,
    a good warm start otherwise (used by the crossrange search)."""
    inner = plan._inner
    if inner is None:
        return None
    n = np.cross(inner.r0, inner.v0)
    n /= np.linalg.norm(n)
    a = 1.0 / (2.0 / np.linalg.norm(inner.r0) - inner.v0 @ inner.v0)
    th = dt_s / inner.scales.time_s * a ** -1.5
    z = _rotate(inner.z, len(inner.seq), n, th)
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
    new = Plan(True, "", plan.sequence, plan.targets, plan.t0_s + dt_s, arcs=plan.arcs)
    new._inner = _Inner(inner.seq, z, inner.lead, R @ inner.r0, R @ inner.v0, inner.m0, inner.scales,
                        inner.n_seg, inner.t0_s + dt_s, inner.eng)
    return new


def _coast_si(r, v, dt_s, mu):
    if dt_s <= 0:
        return np.asarray(r, float), np.asarray(v, float)
    L = np.linalg.norm(r)
    T = math.sqrt(L ** 3 / mu)
    rr, vv, _ = propagate(np.asarray(r) / L, np.asarray(v) * T / L, dt_s / T, want_stm=False)
    return rr * L, vv * L / T


AUTO_CANDIDATES = ("CBC", "BC", "BCB", "BCBC")


def plan_auto(t_s, r_m, v_mps, mass_kg, config: GuidanceConfig) -> Plan:
    """`--sequence auto`: plan every candidate sequence, drop the invalid ones (not
    converged, below-EI pass, propellant), keep the least propellant. The returned plan
    carries every candidate's numbers in `candidates`."""
    t_start = time.perf_counter()
    cands, best, plans = [], None, {}
    for seq in AUTO_CANDIDATES:
        p = None
        if seq == "BCBC" and plans.get("BCB") is not None and plans["BCB"].converged:
            # skip the costly BCBC search when the BCB optimum already rules out a final coast
            p = degenerate_final_coast(t_s, r_m, v_mps, mass_kg, config, seq, shorter=replace(plans["BCB"]))
        if p is None:
            p = plan_deorbit(t_s, r_m, v_mps, mass_kg, config, sequence=seq)
        plans[seq] = p
        cands.append({"sequence": seq, "converged": p.converged, "reason": p.reason,
                      "flown_as": p.sequence, "note": p.note,
                      "burn_time_s": p.burn_time_s, "propellant_kg": p.propellant_kg,
                      "delta_v_mps": p.delta_v_mps, "manual_coast_s": p.manual_coast_s,
                      "solve_time_ms": p.solve_time_ms})
        if p.converged and (best is None or p.propellant_kg < best.propellant_kg):
            best = p
    if best is None:
        best = Plan(False, "no candidate sequence gives a valid plan", "auto", config.targets.name, t_s)
    best.candidates = cands
    best.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return best

"""Cold-start initial guess for the shooting problem (better than thesis 3.98-3.99).

1. Trajectory: each burn is flown with a constant inertial direction (the closed-form
   burn with p_r = 0). Its duration and in-plane pitch are sized from the impulsive
   solution (thesis 2.1-2.5) and then solved so the EI conditions hold (a small reduced
   problem, several starts, the shortest total burn wins). Two-burn sequences scan the
   first burn (sized to a set of intermediate perigees).
2. Costate: on that trajectory λ_f = G ν meets transversality for every ν. Each column of
   G is propagated back with the exact adjoints; ν is then chosen on a grid so that the
   primer is as parallel as possible to the flown thrust and the switching conditions
   hold; H(τ_f) = 0 and S = 0 at the last burn end fix the rest exactly.
"""
from __future__ import annotations

import math

import numpy as np

from .arcs import burn_arc, segments_for
from .kepler import propagate, time_to_periapsis_s, time_to_radius
from .sequences import sequence as sequence_of
from .target_sets import Condition


def _unit(a):
    return a / np.linalg.norm(a)


def _frame(r, v):
    """In-plane unit vectors: along -V and its in-plane normal on the +radial side."""
    back = -_unit(v)
    h = np.cross(r, v)
    up = _unit(np.cross(h, back))
    if np.dot(up, r) < 0:
        up = -up
    return back, up


def impulsive_burn(r, v, m, engine, energy, ang_mom):
    """Finite burn (duration, pitch from -V towards up) equivalent to the impulse that puts
    (r, v) on the orbit with the given specific energy and angular momentum. Above the
    transfer-orbit apogee no impulse exists (thesis Sec. 4.1): the radial part is dropped.
    Returns (duration, pitch, exists)."""
    rn = np.linalg.norm(r)
    up = r / rn
    along = np.cross(_unit(np.cross(r, v)), up)
    speed2 = 2.0 * (energy + 1.0 / rn)
    vh = ang_mom / rn
    vr2 = speed2 - vh * vh
    best = None
    for sgn in (1.0, -1.0):
        dv = vh * along + sgn * math.sqrt(max(vr2, 0.0)) * up - v
        if best is None or np.linalg.norm(dv) < np.linalg.norm(best):
            best = dv
    duration = m / engine.q * (1.0 - math.exp(-np.linalg.norm(best) * engine.q / engine.thrust))
    back, upv = _frame(r, v)
    return duration, math.atan2(best @ upv, best @ back), vr2 > 0


class ReducedTrajectory:
    """A burn/coast sequence flown with constant-direction burns (pitch from -V)."""

    def __init__(self, r0, v0, m0, engine, sequence, r_ei, budget=None):
        self.r0, self.v0, self.m0 = np.asarray(r0, float), np.asarray(v0, float), m0
        self.engine, self.seq, self.r_ei = engine, sequence, r_ei
        self.budget = budget            # the solve's compute budget (checked per segment)

    def fly(self, durations, pitches):
        """Propagate; a final coast is flown to the descending EI crossing. None if none."""
        r, v, m = self.r0, self.v0, self.m0
        nodes, dirs, omegas = [], [], []
        d = list(durations)
        ib = 0
        for a, burn in enumerate(sequence_of(self.seq).burns):
            nodes.append((r, v, m))
            if not burn:
                if a == len(self.seq) - 1:
                    d[a] = time_to_radius(r, v, self.r_ei, descending=True)
                    if not np.isfinite(d[a]):
                        return None
                elif d[a] < 0:
                    return None
                r, v, _ = propagate(r, v, d[a], want_stm=False)
                dirs.append(None)
                omegas.append(None)
            else:
                if d[a] <= 0 or m - self.engine.q * d[a] <= 0.05:
                    return None
                back, up = _frame(r, v)
                u = math.cos(pitches[ib]) * back + math.sin(pitches[ib]) * up
                ib += 1
                n = segments_for_nd(d[a], self.engine)
                h = d[a] / n
                ws = []
                for _ in range(n):
                    if self.budget is not None:
                        self.budget.check()
                    ws.append(_segment_omega(r, v, m, u, h, self.engine))
                    r, v, m, _, _, _ = burn_arc(r, v, m, _ZERO3, u, h, 1, self.engine)
                dirs.append(u)
                omegas.append(ws)
        return {"durations": d, "nodes": nodes, "end": (r, v, m), "dirs": dirs, "omegas": omegas}


def _segment_omega(r, v, m, pv, h, engine):
    """The ω that arcs.burn_segment uses (predicted mid-segment radius)."""
    rn = np.linalg.norm(r)
    rdot = r @ v / rn
    rddot = (v @ v - rdot * rdot) / rn - 1 / rn ** 2 + engine.thrust / m * (pv @ r) / (np.linalg.norm(pv) * rn)
    return (rn + rdot * 0.5 * h + rddot * 0.125 * h * h) ** -1.5


_ZERO3 = np.zeros(3)
def segments_for_nd(duration, engine):
    return segments_for(duration * engine.time_unit_s)


def _conditions(traj, terminal, xv, nd):
    out = traj.fly(xv[:nd], xv[nd:])
    if out is None:
        return None, None
    r, v, _ = out["end"]
    psi = np.real(terminal.psi_grad(r[None], v[None])[0][0])
    rows = [i for i in range(terminal.k) if not (terminal.k == 4 and i == 1)]  # no crossrange in-plane
    if sequence_of(traj.seq).ends_with_coast:
        rows = rows[1:]                                   # radius met by construction
    return psi[rows], out


def solve_reduced(traj, terminal, durations, pitches, free, max_iter=30):
    """Newton (forward differences, trust region) on the free entries of
    [durations..., pitches...]. Returns (x, fly output) or None."""
    x = np.array(list(durations) + list(pitches), float)
    nd = len(durations)
    free = list(free)
    f, out = _conditions(traj, terminal, x, nd)
    for _ in range(max_iter):
        if traj.budget is not None:
            traj.budget.charge(1)
        if f is None:
            return None
        if np.max(np.abs(f)) < 1e-11:
            return x, out
        J = np.zeros((len(f), len(free)))
        for c, j in enumerate(free):
            hstep = 1e-7 * max(1.0, abs(x[j]))
            xp = x.copy()
            xp[j] += hstep
            fp, _ = _conditions(traj, terminal, xp, nd)
            if fp is None:
                return None
            J[:, c] = (fp - f) / hstep
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(f))):
            return None
        step = np.linalg.lstsq(J, -f, rcond=None)[0]
        lim = np.array([0.2 if j >= nd else max(0.3 * x[j], 0.02) for j in free])
        t = min(1.0, float(np.min(lim / np.maximum(np.abs(step), 1e-300))))
        fn = np.linalg.norm(f)
        while t > 1e-3:
            xt = x.copy()
            xt[free] += t * step
            ft, outt = _conditions(traj, terminal, xt, nd)
            if ft is not None and np.linalg.norm(ft) < fn:
                break
            t *= 0.5
        else:
            return None
        x, f, out = xt, ft, outt
    return None


def duration_for_fpa(traj, terminal, durations, pitches, ib):
    """Length of burn `ib` (others fixed) that meets the flight-path-angle condition.

    That residual decreases with burn length; 'EI not reached' counts as positive.
    Bracket by growing the burn, then regula falsi (Illinois). Returns (x, f, out) or None.
    """
    nd = len(durations)

    def f_of(d):
        x = np.array(list(durations) + list(pitches), float)
        x[ib] = d
        f, out = _conditions(traj, terminal, x, nd)
        return x, f, out

    lo, flo, hi, fhi = 0.0, None, None, None
    d = durations[ib]
    for _ in range(16):
        x, f, out = f_of(d)
        if f is None or f[0] > 0:
            lo, flo = d, (None if f is None else f[0])
            d = d * 1.3 if hi is None else 0.5 * (lo + hi)
        else:
            hi, fhi, best = d, f[0], (x, f, out)
            if lo > 0 or flo is not None:
                break
            d *= 0.8
    if hi is None:
        return None
    side = 0
    for _ in range(80):
        if flo is None:
            m = 0.5 * (lo + hi)
        else:
            m = hi - fhi * (hi - lo) / (fhi - flo)
        x, f, out = f_of(m)
        if f is not None and abs(f[0]) < 1e-13:
            return x, f, out
        if f is None or f[0] > 0:
            lo, flo = m, (None if f is None else f[0])
            if side == -1 and fhi is not None:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi, best = m, f[0], (x, f, out)
            if side == 1 and flo is not None:
                flo *= 0.5
            side = 1
        if hi - lo < 1e-14:
            break
    return best


def reduced_plan(r, v, m, engine, sequence, terminal, coast_s=0.0, fpa_only=False, pitch=0.0, budget=None):
    """Best constant-direction trajectory for the sequence, or None. With fpa_only (and
    always above the transfer-apogee limit) a single burn meets only the flight-path
    angle, for a continuation in EI speed."""
    tu = engine.time_unit_s
    e_t, h_t = _target_orbit(terminal, r, v)
    best = None
    entry = sequence_of(sequence)
    data = entry.guess
    if data is None:
        raise ValueError(f"no reduced guess for sequence {sequence!r}")
    if not data.perigees:
        lead = [coast_s / tu] if data.lead_coast else []
        rb, vb = (propagate(r, v, lead[0], want_stm=False)[:2]) if lead else (r, v)
        d0, p0, exists = impulsive_burn(rb, vb, m, engine, e_t, h_t)
        traj = ReducedTrajectory(r, v, m, engine, sequence, terminal.r_ei, budget)
        ib = len(lead)
        dur = lead + [d0, 0.0]
        if exists and not fpa_only:
            best = solve_reduced(traj, terminal, dur, [p0], free=[ib, len(dur)])
        if best is None:
            # above the transfer-apogee limit no constant-direction burn meets both
            # conditions: meet the angle with a pure braking burn; the caller continues
            # in the EI speed from the speed that burn reaches
            res = duration_for_fpa(traj, terminal, dur, [pitch if fpa_only else p0], ib)
            return None if res is None else (res[0], res[2])
        return best
    rn = np.linalg.norm(r)
    traj = ReducedTrajectory(r, v, m, engine, sequence, terminal.r_ei, budget)
    for rp in data.perigees:
        a_new = 0.5 * (rn + rp)
        dv = np.linalg.norm(v) - math.sqrt(max(2 / rn - 1 / a_new, 1e-9))
        if dv <= 0:
            continue
        d1 = m / engine.q * (1 - math.exp(-dv * engine.q / engine.thrust))
        r1, v1, m1 = _after_burn(r, v, m, engine, d1)
        tp = _time_to_perigee(r1, v1)
        if entry.ends_with_coast:
            dc = 0.8 * tp
            rc, vc = propagate(r1, v1, dc, want_stm=False)[:2]
            d2, p2, ok = impulsive_burn(rc, vc, m1, engine, *_target_orbit(terminal, rc, vc))
            res = solve_reduced(traj, terminal, [d1, dc, d2, 0.0], [0.0, p2], free=[2, 5]) if ok else None
            if res is None:
                res = duration_for_fpa(traj, terminal, [d1, dc, d2, 0.0], [0.0, p2], 2)
                res = None if res is None else (res[0], res[2])
            if res and (best is None or _burn_total(res, sequence) < _burn_total(best, sequence)):
                best = res
        else:
            t_ei = time_to_radius(r1, v1, terminal.r_ei, descending=True)
            if not np.isfinite(t_ei):
                continue
            for frac in (0.05, 0.1):
                d2 = max(frac * d1, 60.0 / tu)
                dc = max(t_ei - d2, 0.05)
                res = solve_reduced(traj, terminal, [d1, dc, d2], [0.0, 0.0], free=[1, 2, 4])
                if res and (best is None or _burn_total(res, sequence) < _burn_total(best, sequence)):
                    best = res
                    break
    return best


def _burn_total(res, seq):
    return sum(d for d, b in zip(res[1]["durations"], sequence_of(seq).burns, strict=True) if b)


def _after_burn(r, v, m, engine, d):
    back = -_unit(v)
    n = segments_for_nd(d, engine)
    for _ in range(n):
        r, v, m, _, _, _ = burn_arc(r, v, m, _ZERO3, back, d / n, 1, engine)
    return r, v, m


def _time_to_perigee(r, v):
    a = 1.0 / (2 / np.linalg.norm(r) - v @ v)
    return time_to_periapsis_s(r, v, 1.0, 2 * math.pi * a ** 1.5)


def _target_orbit(terminal, r, v):
    """(energy, angular momentum) of the EI targets, with Θ estimated one third of an
    orbit ahead for the range-dependent sets."""
    tset = terminal.spec.set
    if tset.condition is Condition.FIXED:
        V = terminal.spec.speed_mps / terminal.vu
        g = math.radians(terminal.spec.fpa_deg)
    else:
        if tset.targeting_functions:
            ahead = propagate(r, v, 0.33 * 2 * math.pi * np.linalg.norm(r) ** 1.5, want_stm=False)[0]
            th = float(np.real(terminal.theta(ahead[None]))[0])
            gs, _, vs, _ = terminal.functions(np.array(th))
            g, V = float(gs), float(vs)
        else:
            g = math.radians(-1.2)
            V = (terminal._rel[0] * g + terminal._rel[1])
    return 0.5 * V * V - 1.0 / terminal.r_ei, terminal.r_ei * V * math.cos(g)


def fit_costate(out, seq, engine, terminal, grid=720):
    """Costate (6,) at every arc start for the flown trajectory `out` (see module doc)."""
    d = out["durations"]
    r_f, v_f, m_f = out["end"]
    _, G = terminal.psi_grad(r_f[None], v_f[None])
    G0 = np.real(G[0])                                     # (6, k)
    lam = G0.copy()
    k = lam.shape[1]
    rn = np.linalg.norm(r_f)
    starts = [None] * len(seq)
    samples, bounds = [], {}
    last_w = None
    for a in range(len(seq) - 1, -1, -1):
        r, v, m = out["nodes"][a]
        if not sequence_of(seq).is_burn(a):
            _, _, stm = propagate(r, v, d[a])
            lam = stm.T @ lam                              # λ(t0) = Φᵀ λ(t)
        else:
            ws = out["omegas"][a]
            if last_w is None:
                last_w = ws[-1]
            h = d[a] / len(ws)
            pr, pv = lam[:3], lam[3:]
            mm = out["nodes"][a + 1][2] if a + 1 < len(seq) else m_f
            bounds[("end", a)] = (pv.copy(), mm)
            for w in reversed(ws):
                samples.append((pv.copy(), out["dirs"][a], mm, h, a))
                c, s = math.cos(w * h), math.sin(w * h)
                pv, pr = c * pv + s * pr / w, -w * s * pv + c * pr
                mm += engine.q * h
            samples.append((pv.copy(), out["dirs"][a], mm, 0.0, a))
            bounds[("start", a)] = (pv.copy(), mm)
            lam = np.vstack([pr, pv])
        starts[a] = lam.copy()
    # candidate ν directions
    if sequence_of(seq).ends_with_coast:
        hrow = v_f @ G0[:3] - (r_f / rn ** 3) @ G0[3:]
        basis = np.linalg.svd(hrow[None, :])[2][1:].T     # (k, k-1): H0 = 0 exactly
    else:
        basis = np.eye(k)
    cand = _sphere(basis.shape[1], grid)                  # (C, k-1 or k)
    nus = cand @ basis.T                                  # (C, k)
    # scale per candidate
    if sequence_of(seq).ends_with_coast:
        lb = max(i for i, b in enumerate(sequence_of(seq).burns) if b)
        pv_end, m_end = bounds[("end", lb)]
        mag = np.linalg.norm(nus @ pv_end.T, axis=1)
        scale = m_end * engine.q / (engine.thrust * np.maximum(mag, 1e-300))
    else:
        h0 = nus @ (G0[:3].T @ v_f) - last_w ** 2 * nus @ (G0[3:].T @ r_f)
        thr = engine.thrust * np.linalg.norm(nus @ G0[3:].T, axis=1) / m_f
        hh = h0 + thr
        scale = np.where(hh > 0, engine.q / np.maximum(hh, 1e-300), np.nan)
    cost = np.zeros(len(nus))
    for pvM, u, _, _, _ in samples:
        p = nus @ pvM.T                                   # (C, 3)
        pn = np.linalg.norm(p, axis=1)
        cosang = (p @ u) / np.maximum(pn, 1e-300)
        cost += 1.0 - cosang                              # ~ angle²/2, penalises reversal
    # switching conditions at every burn boundary (p_m from the trapezoid of T|p_V|/m²)
    jsum = np.zeros(len(nus))
    for a in range(len(seq) - 1, -1, -1):
        if not sequence_of(seq).is_burn(a):
            continue
        seg = [s for s in samples if s[4] == a]
        vals = [(scale * np.linalg.norm(nus @ s[0].T, axis=1), s[2], s[3]) for s in seg]
        for (p1, m1, h1), (p0, m0, _) in zip(vals[:-1], vals[1:], strict=True):
            jsum += 0.5 * h1 * engine.thrust * (p1 / m1 ** 2 + p0 / m0 ** 2)
        for key in (("end", a), ("start", a)):
            pvM, mm = bounds[key]
            sval = engine.thrust * scale * np.linalg.norm(nus @ pvM.T, axis=1) / (mm * engine.q) - 1.0
            if key[0] == "start":
                sval = sval + jsum
            cost += sval ** 2
    cost = np.where(np.isfinite(cost), cost, np.inf)
    i = int(np.argmin(cost))
    nu = nus[i] * scale[i]
    return [st @ nu for st in starts]


def _sphere(dim, n):
    """Roughly uniform unit vectors in R^dim (dim 1..4) for the ν search."""
    if dim == 1:
        return np.array([[1.0], [-1.0]])
    if dim == 2:
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return np.stack([np.cos(t), np.sin(t)], 1)
    rng = np.random.default_rng(12345)
    x = rng.normal(size=(n * (4 if dim == 3 else 12), dim))
    return x / np.linalg.norm(x, axis=1, keepdims=True)

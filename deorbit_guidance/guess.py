"""Cold-start initial guess for the shooting problem (better than thesis 3.98-3.99).

1. Trajectory: fly each burn with a constant inertial thrust direction (the closed-form
   burn with p_r = 0) and solve the small reduced problem for the burn durations and
   in-plane pitch angles that meet the EI conditions.
2. Costate: on that trajectory, λ_f = G ν satisfies transversality for every ν; propagate
   it back (exact adjoints), impose H(τ_f) = 0, and choose ν so that the primer vector
   is as parallel as possible to the flown thrust direction (a small eigenproblem).
   The scale follows from S = 0 at the end of the last burn.
The result meets continuity, the terminal set and H = 0 exactly; Newton then only has
to correct the steering and switching conditions.
"""
from __future__ import annotations

import math

import numpy as np

from .arcs import burn_segment
from .kepler import propagate, time_to_radius


def _unit(a):
    return a / np.linalg.norm(a)


def _frame(r, v):
    """In-plane unit vectors: along -V and its in-plane normal pointing up."""
    back = -_unit(v)
    h = np.cross(r, v)
    up = _unit(np.cross(h, back))      # ⊥ back, in plane, +radial side
    if np.dot(up, r) < 0:
        up = -up
    return back, up


class ReducedTrajectory:
    """A sequence flown with constant-direction burns; records what the costate fit needs."""

    def __init__(self, r0, v0, m0, engine, sequence, n_seg):
        self.r0, self.v0, self.m0 = np.asarray(r0, float), np.asarray(v0, float), m0
        self.engine, self.seq, self.n_seg = engine, sequence, n_seg

    def fly(self, durations, pitches, r_ei):
        """Propagate; the final arc (if a coast) is flown to EI. Returns dict or None."""
        r, v, m = self.r0, self.v0, self.m0
        nodes, dirs = [], []
        ib = 0
        d = list(durations)
        for a, kind in enumerate(self.seq):
            nodes.append((r, v, m))
            if kind == "C":
                if a == len(self.seq) - 1:
                    tof = time_to_radius(r, v, r_ei, descending=True)
                    if not np.isfinite(tof):
                        return None
                    d[a] = tof
                r, v, _ = propagate(r, v, d[a], want_stm=False)
                dirs.append(None)
            else:
                back, up = _frame(r, v)
                u = math.cos(pitches[ib]) * back + math.sin(pitches[ib]) * up
                ib += 1
                pv, pr = u.copy(), np.zeros(3)
                h = d[a] / self.n_seg[a]
                for _ in range(self.n_seg[a]):
                    r, v, m, pr, pv, _ = burn_segment(r, v, m, pr, pv, h, self.engine)
                dirs.append(u)
        return {"durations": d, "nodes": nodes, "end": (r, v, m), "dirs": dirs}


def impulsive_burn(r, v, m, engine, energy, ang_mom):
    """Finite burn (duration, in-plane pitch from -V) equivalent to the impulse that puts
    (r, v) on the orbit with the given specific energy and angular momentum.

    Above the transfer-orbit apogee no impulse exists (thesis Sec. 4.1); the radial part
    is then dropped, which still gives a usable start for the finite-burn solve.
    """
    rn = np.linalg.norm(r)
    up = r / rn
    h_dir = _unit(np.cross(r, v))
    along = np.cross(h_dir, up)
    speed2 = 2.0 * (energy + 1.0 / rn)
    vh = ang_mom / rn
    vr2 = max(speed2 - vh * vh, 0.0)
    best = None
    for sgn in (1.0, -1.0):
        vnew = vh * along + sgn * math.sqrt(vr2) * up
        dv = vnew - v
        if best is None or np.linalg.norm(dv) < np.linalg.norm(best):
            best = dv
    dvn = np.linalg.norm(best)
    duration = m / engine.q * (1.0 - math.exp(-dvn * engine.q / engine.thrust))
    back, upv = _frame(r, v)
    pitch = math.atan2(best @ upv, best @ back)
    return duration, pitch


def solve_reduced(traj: ReducedTrajectory, terminal, durations, pitches, free, max_iter=30):
    """Newton (finite differences) on the free entries of [durations..., pitches...] so
    the EI conditions other than the radius hold. Returns (durations, pitches) or None."""
    x = np.array(list(durations) + list(pitches), float)
    nd = len(durations)
    free = list(free)

    def conds(xv):
        out = traj.fly(xv[:nd], xv[nd:], terminal.r_ei)
        if out is None:
            return None, None
        r, v, _ = out["end"]
        psi = np.real(terminal.psi_grad(r[None], v[None])[0][0])
        rows = [1, 2] if terminal.k == 3 else [1, 2, 3]
        return psi[rows][: len(free)], out

    for _ in range(max_iter):
        f, out = conds(x)
        if f is None:
            return None
        if np.max(np.abs(f)) < 1e-11:
            return x[:nd], x[nd:], out
        J = np.zeros((len(f), len(free)))
        for c, j in enumerate(free):
            hstep = 1e-6 * max(1.0, abs(x[j]))
            xp = x.copy()
            xp[j] += hstep
            fp, _ = conds(xp)
            if fp is None:
                return None
            J[:, c] = (fp - f) / hstep
        step = np.linalg.lstsq(J, -f, rcond=None)[0]
        # trust region: pitch changes <= 0.2 rad, durations <= 30 % (or 0.05 if near zero)
        lim = np.array([0.2 if j >= nd else max(0.3 * x[j], 0.05) for j in free])
        t = min(1.0, float(np.min(lim / np.maximum(np.abs(step), 1e-300))))
        fn = np.linalg.norm(f)
        while t > 1e-3:
            xt = x.copy()
            xt[free] += t * step
            if np.all(xt[:nd] >= 0):
                ft, _ = conds(xt)
                if ft is not None and np.linalg.norm(ft) < fn:
                    break
            t *= 0.5
        else:
            return None
        x = xt
    return None


def fit_costate(traj_out, seq, n_seg, engine, terminal):
    """Costate at every arc start consistent with transversality and H = 0 (see module)."""
    durations = traj_out["durations"]
    r_f, v_f, m_f = traj_out["end"]
    _, G = terminal.psi_grad(r_f[None], v_f[None])
    G = np.real(G[0])                                # (6, k): λ_f = G ν
    k = G.shape[1]
    lam = G.copy()                                   # columns propagate linearly
    rn = np.linalg.norm(r_f)
    # H0 = p_r·V + p_V·g(r), linear in ν
    hrow = v_f @ lam[:3] - (r_f / rn ** 3) @ lam[3:]
    if seq[-1] == "B":
        raise NotImplementedError
    starts = [None] * len(seq)
    samples = []                                     # (M (3,k), direction) pairs
    for a in range(len(seq) - 1, -1, -1):
        r, v, m = traj_out["nodes"][a]
        if seq[a] == "C":
            _, _, stm = propagate(r, v, durations[a])
            lam = stm.T @ lam                        # λ(t0) = Φᵀ λ(t)
        else:
            lam = _back_burn(traj_out, a, lam, n_seg, engine, samples)
        starts[a] = lam.copy()
    # constraint hrow·ν = 0: null-space basis
    Nb = np.linalg.svd(hrow[None, :])[2][1:].T       # (k, k-1)
    A = np.zeros((k - 1, k - 1))
    for M, d in samples:
        P = np.eye(3) - np.outer(d, d)
        B = P @ M @ Nb
        A += B.T @ B
    w, V = np.linalg.eigh(A)
    nu = Nb @ V[:, 0]
    s = sum(d @ (M @ nu) for M, d in samples)
    if s < 0:
        nu = -nu
    # scale: |p_V| at the end of the last burn = m q / T
    last_b = max(i for i, c in enumerate(seq) if c == "B")
    lam_end = starts[last_b + 1] @ nu
    m_end = traj_out["nodes"][last_b + 1][2]
    scale = m_end * engine.q / engine.thrust / np.linalg.norm(lam_end[3:])
    return [st @ nu * scale for st in starts]


def _back_burn(traj_out, a, lam, n_seg, engine, samples):
    """Propagate costate columns backwards through burn a (linear-gravity segments)."""
    r, v, m = traj_out["nodes"][a]
    h = traj_out["durations"][a] / n_seg[a]
    d = traj_out["dirs"][a]
    # forward pass to recover each segment's ω (same rule as arcs.burn_segment)
    ws = []
    pv, pr = d.copy(), np.zeros(3)
    for _ in range(n_seg[a]):
        rn = np.linalg.norm(r)
        rdot = r @ v / rn
        rddot = (v @ v - rdot * rdot) / rn - 1 / rn ** 2 + engine.thrust / m * (pv @ r) / (np.linalg.norm(pv) * rn)
        ws.append((rn + rdot * 0.5 * h + rddot * 0.125 * h * h) ** -1.5)
        r, v, m, pr, pv, _ = burn_segment(r, v, m, pr, pv, h, engine)
    pr_c, pv_c = lam[:3], lam[3:]
    for w in reversed(ws):
        samples.append((pv_c.copy(), d))
        c, s = math.cos(w * h), math.sin(w * h)
        pv_c, pr_c = c * pv_c + s * pr_c / w, -w * s * pv_c + c * pr_c
    samples.append((pv_c.copy(), d))
    return np.vstack([pr_c, pv_c])

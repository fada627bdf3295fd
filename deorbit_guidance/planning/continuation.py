"""Pseudo-arclength continuation of the shooting equations in one parameter (cold starts:
the EI-speed offset, the kink blend of the targeting functions)."""
from __future__ import annotations

import numpy as np

from ..shooting import solve


def continue_path(make_problem, set_param, z, p0, p1, max_steps=150, last=None, restarts=0):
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

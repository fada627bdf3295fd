"""Independent direct-method reference for the fuel-optimal finite-thrust deorbit problem.

Purpose: check the indirect (Pontryagin / primer-vector / multiple-shooting) solver.  This
module shares NO code with it: it imports only `deorbit_guidance.constants` and
`deorbit_guidance.cases`.

Length: one independent reference method (problem, transcription, SLSQP driver, verification,
CLI), kept whole and apart from the package so that it shares no code with the solver it checks;
about 100 of its lines are this specification.

Problem (SI, point mass, inverse-square gravity everywhere, constant thrust T and mass flow
mdot when the engine is on, thrust direction free):

* sequences 'CBC' (coast t_c1 >= 0, burn, coast to EI), 'BC', 'BCB' (burn 2 ends exactly at
  EI radius), 'BCBC';
* EI = first descending crossing of r_EI after the last burn (for BCB: the end of burn 2);
* terminal conditions at EI: 'set5' (speed V_EI, FPA gamma_EI), 'set3' (speed V*(Theta),
  FPA gamma*(Theta), Theta = arccos(1_rf . u_hac), thesis Shuttle targeting functions) or
  'fpa' (FPA only, speed free: used for baselines and tests);
* path constraint: |r| >= r_EI on every arc before EI;
* objective: total burn time (= propellant / mdot).

Direct transcription (control parameterisation + shooting):

* Thrust direction of burn k, with tau = t / t_bk in [0, 1] and s = 2 tau - 1:
      1_T = cos(beta) (cos(alpha) 1_h + sin(alpha) 1_r) + sin(beta) 1_n0,
  1_r = r/|r|, 1_n0 = unit normal of the INITIAL orbit plane, 1_h = 1_n0 x 1_r (local
  horizontal, direction of motion).  alpha = 180 deg is horizontal braking; alpha < 180 deg
  tilts the thrust upward (+1_r), alpha > 180 deg downward.  The in-plane angle comes from
  either
    - steering='vector' (default): alpha = atan2(p_r(s), p_h(s)), p_h, p_r Legendre series
      with n_angle_coeffs terms each (the direction of a polynomial steering vector in the
      local frame; it can swing quickly where |p| dips, as the primer does above ~340 km), or
    - steering='angle': alpha = pi + sum_j a_j P_j(s) (n_angle_coeffs terms).
  The 'angle' form converges slowly in the number of terms near the transfer-apogee limit
  (circular-20: 593.9 / 593.7 / 585.2 s with 4 / 5 / 6 terms), the 'vector' form gives
  580.111 s with 3..6 terms.  beta (out-of-plane) = sum_j b_j P_j(s), off by default.
* Decision variables: arc durations (coasts scaled by 1000 s, burns by 100 s) and the
  steering coefficients.
* Burns and initial/intermediate coasts are integrated with scipy solve_ivp DOP853
  (rtol 1e-12, nondimensional units R_ref, sqrt(R_ref^3/mu)); the mass is analytic
  (m = m_start - mdot t).  Inside the optimiser the unpowered final coast to EI is
  evaluated from the conic invariants of the post-burn state (exact for inverse-square
  gravity, smooth even when the conic does not yet reach r_EI); every returned plan is then
  re-propagated numerically to the EI altitude event (DOP853, rtol 1e-12) and the reported
  EI conditions and constraint violation come from that propagation.
* Constraints are equalities on scaled (speed - target) and (FPA - target) (and radius for
  BCB), and an inequality min|r| - r_EI >= 0 over the arcs before the final coast (local
  radius minima found with a radial-velocity event).  Jacobians by forward differences.
* Search: stage A = SLSQP from every start with 2-term steering at rtol 1e-10; stage B =
  the best distinct stage-A optima (within 3 %) re-solved with n_angle_coeffs terms at
  rtol 1e-12; the best plan with verified violation < 1e-6 (violation scale: speed
  1000 m/s, FPA 10 deg, radius 100 km, i.e. 1 mm/s, 1e-5 deg, 0.1 m) is returned.
* Circular orbit + set5/fpa: CBC's initial coast is a symmetry direction and is pinned to 0
  (pin_symmetric_coast=True), so CBC and BC give the same plan.

The default multi-start uses no information from the indirect solver (only a pure-braking
baseline computed here); `guess` can add one start seeded from a given plan.

Being a restricted-control (finite-parameter) method, the direct optimum is an upper bound
on the true optimum for the same dynamics; `n_angle_coeffs` controls how tight it is.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from numpy.polynomial import legendre as _leg
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize

from deorbit_guidance.constants import (
    EI_ALTITUDE_M,
    MU_WGS84_M3PS2,
    R_REF_M,
    SHUTTLE_TARGETING,
    VEHICLES,
    TargetingFunctions,
    Vehicle,
)

__all__ = ["Targets", "DirectResult", "solve_direct", "propagate_plan", "retrograde_fpa_baseline",
           "make_targets", "u_hac_along_orbit", "SEQUENCES"]

# arc layout of each sequence (the unpowered coast to EI after the last burn is implicit)
SEQUENCES = {
    "CBC": ("C", "B"),
    "BC": ("B",),
    "BCB": ("B", "C", "B"),
    "BCBC": ("B", "C", "B"),
}
_FINAL_COAST = {"CBC": True, "BC": True, "BCB": False, "BCBC": True}

RTOL = 1e-12
ATOL = 1e-13            # nondimensional (1e-13 R_ref = 0.6 um)

# scales of the decision variables
_COAST_SCALE_S = 1000.0
_BURN_SCALE_S = 100.0
# scales of the residuals inside SLSQP (conditioning)
_SV_MPS, _SG_DEG, _SR_M, _SP_M = 10.0, 0.1, 1000.0, 1000.0
# scales of the reported violation ("scaled violation < 1e-6" = 1 mm/s, 1e-5 deg, 0.1 m)
VIOL_SPEED_MPS, VIOL_FPA_DEG, VIOL_RADIUS_M = 1000.0, 10.0, 1.0e5
FEAS_TOL = 1e-6


# ------------------------------------------------------------------------------------------
# targets
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Targets:
    """EI targets. kind: 'set5' (fixed V_EI, gamma_EI), 'set3' (V*(Theta), gamma*(Theta)),
    'fpa' (gamma_EI only, speed free)."""
    kind: str = "set5"
    v_ei_mps: float = 7879.5
    gamma_ei_deg: float = -1.0
    r_ei_m: float = R_REF_M + EI_ALTITUDE_M
    targeting: TargetingFunctions = SHUTTLE_TARGETING

    def at(self, theta_rad: Optional[float]):
        """(gamma* rad, V* m/s or None) for range angle theta (used only by set3)."""
        if self.kind == "set3":
            g, _, v, _ = self.targeting.evaluate(theta_rad)
            return g, v
        if self.kind == "set5":
            return math.radians(self.gamma_ei_deg), self.v_ei_mps
        if self.kind == "fpa":
            return math.radians(self.gamma_ei_deg), None
        raise ValueError(f"unknown targets kind {self.kind!r}")


def make_targets(targets) -> Targets:
    if isinstance(targets, Targets):
        return targets
    if isinstance(targets, str):
        return Targets(kind=targets)
    if isinstance(targets, dict):
        return Targets(**targets)
    raise TypeError("targets must be 'set5' | 'set3' | 'fpa', a dict or a Targets")


def u_hac_along_orbit(r0_m, v0_mps, angle_deg: float) -> np.ndarray:
    """Unit vector of the initial position rotated `angle_deg` ahead along the orbit (in plane)."""
    r0 = np.asarray(r0_m, float)
    n = np.cross(r0, np.asarray(v0_mps, float))
    n /= np.linalg.norm(n)
    ur = r0 / np.linalg.norm(r0)
    uh = np.cross(n, ur)
    a = math.radians(angle_deg)
    return math.cos(a) * ur + math.sin(a) * uh


# ------------------------------------------------------------------------------------------
# dynamics (plain float math in the right-hand sides)
# ------------------------------------------------------------------------------------------
def _coast_rhs(t, y):
    x, yy, z, vx, vy, vz = y
    r2 = x * x + yy * yy + z * z
    g = -1.0 / (r2 * math.sqrt(r2))
    return [vx, vy, vz, g * x, g * yy, g * z]


def _rdot_event(t, y):
    return y[0] * y[3] + y[1] * y[4] + y[2] * y[5]


_rdot_event.direction = 1.0     # - to +: local minimum of |r|


def _make_burn_rhs(k_acc, q_flow, tb, steer, b_mono, n0):
    """Burn RHS (nondimensional, mu = 1).

    steer = ('angle', a_mono) or ('vector', h_mono, r_mono): monomial coefficients in s of
    the angle offset alpha - pi, or of the two components of the in-plane steering vector.
    b_mono: monomial coefficients of the out-of-plane angle (may be empty).
    """
    nx, ny, nz = float(n0[0]), float(n0[1]), float(n0[2])
    vector = steer[0] == "vector"
    if vector:
        h_rev = [float(c) for c in reversed(steer[1])]
        r_rev = [float(c) for c in reversed(steer[2])]
    else:
        a_rev = [float(c) for c in reversed(steer[1])]
    b_rev = [float(c) for c in reversed(b_mono)] if len(b_mono) else None
    two_over_tb = 2.0 / tb
    cos, sin, sqrt = math.cos, math.sin, math.sqrt

    def rhs(t, y):
        x, yy, z, vx, vy, vz = y
        r2 = x * x + yy * yy + z * z
        r = sqrt(r2)
        g = -1.0 / (r2 * r)
        ux, uy, uz = x / r, yy / r, z / r
        hx, hy, hz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
        hn = sqrt(hx * hx + hy * hy + hz * hz)
        hx, hy, hz = hx / hn, hy / hn, hz / hn
        s = t * two_over_tb - 1.0
        if vector:
            ph = 0.0
            for c in h_rev:
                ph = ph * s + c
            pr = 0.0
            for c in r_rev:
                pr = pr * s + c
            pn = sqrt(ph * ph + pr * pr)
            if pn > 0.0:
                ca, sa = ph / pn, pr / pn
            else:
                ca, sa = -1.0, 0.0
        else:
            p = 0.0
            for c in a_rev:
                p = p * s + c
            ca, sa = -cos(p), -sin(p)           # alpha = pi + p
        acc = k_acc / (1.0 - q_flow * t)
        if b_rev is None:
            dx, dy, dz = ca * hx + sa * ux, ca * hy + sa * uy, ca * hz + sa * uz
        else:
            b = 0.0
            for c in b_rev:
                b = b * s + c
            cb, sb = cos(b), sin(b)
            dx = cb * (ca * hx + sa * ux) + sb * nx
            dy = cb * (ca * hy + sa * uy) + sb * ny
            dz = cb * (ca * hz + sa * uz) + sb * nz
        return [vx, vy, vz, g * x + acc * dx, g * yy + acc * dy, g * z + acc * dz]

    return rhs


def _leg2mono(c):
    c = np.asarray(c, float)
    if c.size == 0:
        return np.zeros(0)
    return _leg.leg2poly(c)


# steering parameterisations ----------------------------------------------------------------
# 'angle':  coefs a (n terms):  alpha(s) = pi + sum_j a_j P_j(s)
# 'vector': coefs [h0, r0, h1, r1, ...] (2n terms):  p_h(s) = sum_j h_j P_j(s),
#           p_r(s) = sum_j r_j P_j(s),  alpha(s) = atan2(p_r, p_h): the direction of a
#           polynomial steering vector in the local (horizontal, radial) frame.  Its magnitude
#           may dip, which lets the direction swing quickly, as the primer vector does near the
#           transfer-apogee limit.  The scale of p is irrelevant; a zero-at-optimum penalty
#           (|c|^2 - 1)^2 in the objective removes that flat direction.  [-1, 0, 0, ...] is
#           horizontal braking.
_VEC_PENALTY = 0.1


def n_ctrl_params(steering: str, n_terms: int) -> int:
    return int(n_terms) if steering == "angle" else 2 * int(n_terms)


def _vector_legendre(coefs):
    c = np.asarray(coefs, float)
    if c.size % 2:
        c = np.append(c, 0.0)
    return c[0::2], c[1::2]


def _steer_mono(steering, coefs):
    if steering == "angle":
        return ("angle", _leg2mono(coefs))
    hl, rl = _vector_legendre(coefs)
    return ("vector", _leg2mono(hl), _leg2mono(rl))


def steering_angle(steering, coefs, tau):
    """In-plane thrust angle alpha (rad in [0, 2pi); pi = horizontal braking) at tau in [0, 1]."""
    tau = np.asarray(tau, float)
    s = 2.0 * tau - 1.0
    if steering == "angle":
        c = np.asarray(coefs, float)
        return math.pi + (_leg.legval(s, c) if c.size else 0.0 * s)
    hl, rl = _vector_legendre(coefs)
    return np.mod(np.arctan2(_leg.legval(s, rl), _leg.legval(s, hl)), 2 * math.pi)


def convert_steering(steering_from, coefs, steering_to, n_terms):
    """Refit a steering law into another parameterisation / number of terms (exact padding
    when only terms are added)."""
    coefs = np.asarray(coefs, float)
    m = n_ctrl_params(steering_to, n_terms)
    if steering_from == steering_to and coefs.size <= m:
        out = np.zeros(m)
        out[: coefs.size] = coefs
        if steering_to == "vector" and not np.any(out):
            out[0] = -1.0
        return out
    tau = np.linspace(0.0, 1.0, 41)
    s = 2.0 * tau - 1.0
    deg = int(n_terms) - 1
    alpha = np.unwrap(steering_angle(steering_from, coefs, tau))
    if steering_to == "angle":
        return _leg.legfit(s, alpha - math.pi, deg)
    if steering_from == "vector":
        hl, rl = _vector_legendre(coefs)
        ph, pr = _leg.legval(s, hl), _leg.legval(s, rl)
    else:
        ph, pr = np.cos(alpha), np.sin(alpha)
    hl, rl = _leg.legfit(s, ph, deg), _leg.legfit(s, pr, deg)
    out = np.empty(2 * (deg + 1))
    out[0::2], out[1::2] = hl, rl
    return out / np.linalg.norm(out)


# ------------------------------------------------------------------------------------------
# problem
# ------------------------------------------------------------------------------------------
class _Problem:
    def __init__(self, r0_m, v0_mps, m0_kg, vehicle: Vehicle, mu, sequence, targets: Targets,
                 u_hac=None, n_terms=4, n_beta=0, rtol=RTOL, fd_h=1e-6, pin_symmetric_coast=True,
                 steering="vector"):
        if sequence not in SEQUENCES:
            raise ValueError(f"sequence must be one of {sorted(SEQUENCES)}")
        if targets.kind == "set3" and u_hac is None:
            raise ValueError("set3 targets need u_hac")
        self.mu = float(mu)
        self.DU = R_REF_M
        self.TU = math.sqrt(self.DU ** 3 / self.mu)
        self.VU = self.DU / self.TU
        self.r0 = np.asarray(r0_m, float) / self.DU
        self.v0 = np.asarray(v0_mps, float) / self.VU
        self.m0 = float(m0_kg)
        self.vehicle = vehicle
        self.thrust = vehicle.thrust_n
        self.mdot = vehicle.mass_flow_kgps
        n0 = np.cross(self.r0, self.v0)
        self.n0 = n0 / np.linalg.norm(n0)
        self.sequence = sequence
        self.arcs = SEQUENCES[sequence]
        self.final_coast = _FINAL_COAST[sequence]
        self.targets = targets
        self.rei = targets.r_ei_m / self.DU
        self.u_hac = None if u_hac is None else np.asarray(u_hac, float) / np.linalg.norm(u_hac)
        if steering not in ("angle", "vector"):
            raise ValueError("steering must be 'angle' or 'vector'")
        self.steering = steering
        self.n_terms = int(n_terms)
        self.n_alpha = n_ctrl_params(steering, n_terms)
        self.n_beta = int(n_beta)
        self.n_burns = sum(1 for a in self.arcs if a == "B")
        self.n_dur = len(self.arcs)
        self.n_per_burn = self.n_alpha + self.n_beta
        self.nx = self.n_dur + self.n_burns * self.n_per_burn
        self.dur_scale = np.array([_COAST_SCALE_S if a == "C" else _BURN_SCALE_S for a in self.arcs])
        self.burn_mask = np.array([a == "B" for a in self.arcs])
        # initial orbit
        rr = np.linalg.norm(self.r0)
        en = 0.5 * self.v0 @ self.v0 - 1.0 / rr
        self.sma_m = -0.5 / en * self.DU
        self.period_s = 2 * math.pi * math.sqrt(self.sma_m ** 3 / self.mu)
        ev = ((self.v0 @ self.v0 - 1.0 / rr) * self.r0 - (self.r0 @ self.v0) * self.v0)
        self.ecc = float(np.linalg.norm(ev))
        self.rtol = float(rtol)
        self.atol = ATOL * self.rtol / RTOL
        self.fd_h = float(fd_h)
        # circular orbit + fixed EI targets: the initial coast of CBC is a symmetry direction
        self.symmetric = self.ecc < 1e-6 and targets.kind in ("set5", "fpa")
        self.fixed = {}
        if pin_symmetric_coast and self.symmetric and self.arcs[0] == "C":
            self.fixed[0] = 0.0
        self.free = np.array([j for j in range(self.nx) if j not in self.fixed], int)
        self._cache = {}
        self._arc_cache = {}
        self.n_sims = 0

    # ---- decision vector <-> plan --------------------------------------------------------
    def unpack(self, x):
        x = np.asarray(x, float)
        dur_s = x[: self.n_dur] * self.dur_scale
        coefs = x[self.n_dur:].reshape(self.n_burns, self.n_per_burn) if self.n_burns else np.zeros((0, 0))
        alpha = [c[: self.n_alpha] for c in coefs]
        beta = [c[self.n_alpha:] for c in coefs]
        return dur_s, alpha, beta

    def pack(self, dur_s, alpha, beta=None):
        x = np.zeros(self.nx)
        x[: self.n_dur] = np.asarray(dur_s, float) / self.dur_scale
        for k in range(self.n_burns):
            a = np.zeros(self.n_alpha)
            src = np.asarray(alpha[k], float)[: self.n_alpha]
            a[: src.size] = src
            b = np.zeros(self.n_beta)
            if beta is not None and self.n_beta:
                srcb = np.asarray(beta[k], float)[: self.n_beta]
                b[: srcb.size] = srcb
            off = self.n_dur + k * self.n_per_burn
            x[off: off + self.n_alpha] = a
            x[off + self.n_alpha: off + self.n_per_burn] = b
        return x

    def bounds(self):
        lo, hi = [], []
        for a in self.arcs:
            if a == "C":
                lo.append(0.0)
                hi.append(1.5 * self.period_s / _COAST_SCALE_S)
            else:
                lo.append(0.5 / _BURN_SCALE_S)
                hi.append(3000.0 / _BURN_SCALE_S)
        for _ in range(self.n_burns):
            for j in range(self.n_alpha):
                lim = (math.pi if j == 0 else 4.0) if self.steering == "angle" else 3.0
                lo.append(-lim)
                hi.append(lim)
            for _ in range(self.n_beta):
                lo.append(-0.5)
                hi.append(0.5)
        return list(zip(lo, hi, strict=True))

    # ---- propagation ---------------------------------------------------------------------
    def _coast(self, y0, dt_nd, dense=False):
        if dt_nd <= 0.0:
            return np.array(y0), [], None
        sol = solve_ivp(_coast_rhs, (0.0, dt_nd), y0, method="DOP853", rtol=self.rtol,
                        atol=self.atol, events=_rdot_event, dense_output=dense)
        mins = [float(np.linalg.norm(ye[:3])) for ye in sol.y_events[0]] if sol.y_events else []
        return sol.y[:, -1].copy(), mins, sol

    def _burn(self, y0, m_start, dt_nd, alpha, beta, dense=False):
        if dt_nd <= 0.0:
            return np.array(y0), [], None
        k_acc = self.thrust / m_start * self.TU ** 2 / self.DU
        q_flow = self.mdot * self.TU / m_start
        rhs = _make_burn_rhs(k_acc, q_flow, dt_nd, _steer_mono(self.steering, alpha), _leg2mono(beta),
                             self.n0)
        sol = solve_ivp(rhs, (0.0, dt_nd), y0, method="DOP853", rtol=self.rtol,
                        atol=self.atol, events=_rdot_event, dense_output=dense)
        mins = [float(np.linalg.norm(ye[:3])) for ye in sol.y_events[0]] if sol.y_events else []
        return sol.y[:, -1].copy(), mins, sol

    def simulate(self, dur_s, alpha, beta, dense=False):
        """Propagate the arcs before the final coast. Returns dict (nondimensional states)."""
        self.n_sims += 1
        y = np.concatenate([self.r0, self.v0])
        m = self.m0
        rmin_path = float(np.linalg.norm(self.r0))
        sols, states, masses = [], [y.copy()], [m]
        kb = 0
        nlast = len(self.arcs) - 1
        for i, a in enumerate(self.arcs):
            dt_nd = dur_s[i] / self.TU
            # arc cache: a finite-difference perturbation of a later arc re-uses this one
            key = None
            if not dense:
                parts = [y.tobytes(), np.float64(dt_nd).tobytes()]
                if a == "B":
                    parts += [np.asarray(alpha[kb], float).tobytes(), np.asarray(beta[kb], float).tobytes(),
                              np.float64(m).tobytes()]
                key = (i,) + tuple(parts)
            hit = self._arc_cache.get(key) if key is not None else None
            if hit is not None:
                y, mins = hit[0].copy(), hit[1]
                sol = None
            elif a == "C":
                y, mins, sol = self._coast(y, dt_nd, dense)
            else:
                y, mins, sol = self._burn(y, m, dt_nd, alpha[kb], beta[kb], dense)
            if key is not None and hit is None:
                if len(self._arc_cache) > 5000:
                    self._arc_cache.clear()
                self._arc_cache[key] = (y.copy(), mins)
            if a == "B":
                m = m - self.mdot * dur_s[i]
                kb += 1
            sols.append(sol)
            states.append(y.copy())
            masses.append(m)
            cand = list(mins)
            # the end of BCB's last burn lies on r_EI by construction: not a path point
            if not (i == nlast and not self.final_coast):
                cand.append(float(np.linalg.norm(y[:3])))
            if cand:
                rmin_path = min(rmin_path, min(cand))
        return {"y": y, "m": m, "rmin_path": rmin_path, "sols": sols, "states": states,
                "masses": masses}

    # ---- terminal residuals --------------------------------------------------------------
    def _conic_ei(self, y):
        """EI speed (nd), cos(FPA) at r_EI, EI position unit vector from the conic of y."""
        r, v = y[:3], y[3:]
        rr = math.sqrt(r @ r)
        v2 = v @ v
        en = 0.5 * v2 - 1.0 / rr
        vei = math.sqrt(max(2.0 * (en + 1.0 / self.rei), 1e-12))
        hv = np.cross(r, v)
        h = math.sqrt(hv @ hv)
        xc = h / (self.rei * vei)
        rf_hat = None
        if self.targets.kind == "set3":
            ev = (v2 - 1.0 / rr) * r - (r @ v) * v
            e = math.sqrt(ev @ ev)
            if e < 1e-12:
                rf_hat = r / rr
            else:
                cnu = min(1.0, max(-1.0, (h * h / self.rei - 1.0) / e))
                nu = -math.acos(cnu)
                P = ev / e
                Q = np.cross(hv / h, P)
                rf_hat = math.cos(nu) * P + math.sin(nu) * Q
        return vei, xc, rf_hat

    def _targets_at(self, rf_hat):
        theta = None
        if self.targets.kind == "set3":
            theta = math.acos(min(1.0, max(-1.0, float(rf_hat @ self.u_hac))))
        g, v = self.targets.at(theta)
        return g, v, theta

    def residuals(self, x):
        """(eq residuals, ineq residuals >= 0), scaled for SLSQP.  Cached on x."""
        key = np.asarray(x, float).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        dur_s, alpha, beta = self.unpack(x)
        sim = self.simulate(dur_s, alpha, beta)
        y = sim["y"]
        eq = []
        if self.final_coast:
            vei, xc, rf_hat = self._conic_ei(y)
            g, vt, _ = self._targets_at(rf_hat)
            if vt is not None:
                eq.append((vei * self.VU - vt) / _SV_MPS)
            eq.append(math.degrees((xc - math.cos(g)) / math.sin(-g)) / _SG_DEG)
        else:
            r, v = y[:3], y[3:]
            rr, vv = math.sqrt(r @ r), math.sqrt(v @ v)
            g, vt, _ = self._targets_at(r / rr)
            eq.append((rr - self.rei) * self.DU / _SR_M)
            if vt is not None:
                eq.append((vv * self.VU - vt) / _SV_MPS)
            fpa = math.asin(max(-1.0, min(1.0, (r @ v) / (rr * vv))))
            eq.append(math.degrees(fpa - g) / _SG_DEG)
        ineq = [(sim["rmin_path"] - self.rei) * self.DU / _SP_M]
        out = (np.array(eq), np.array(ineq))
        if len(self._cache) > 20000:
            self._cache.clear()
        self._cache[key] = out
        return out

    def jacobians(self, x):
        """Forward-difference Jacobians (full width; fixed columns are zero)."""
        x = np.asarray(x, float)
        e0, i0 = self.residuals(x)
        je = np.zeros((e0.size, x.size))
        ji = np.zeros((i0.size, x.size))
        bnds = self.bounds()
        for j in self.free:
            step = self.fd_h * max(1.0, abs(x[j]))
            xp = x.copy()
            if xp[j] + step > bnds[j][1]:
                step = -step
            xp[j] += step
            e1, i1 = self.residuals(xp)
            je[:, j] = (e1 - e0) / step
            ji[:, j] = (i1 - i0) / step
        return je, ji

    def conic_violation(self, x):
        """Scaled violation (reporting scales) from the optimiser's own residuals."""
        e, i = self.residuals(x)
        sc = []
        if not self.final_coast:
            sc.append(_SR_M / VIOL_RADIUS_M)
        if self.targets.kind != "fpa":
            sc.append(_SV_MPS / VIOL_SPEED_MPS)
        sc.append(_SG_DEG / VIOL_FPA_DEG)
        v = max(abs(ek) * s for ek, s in zip(e, sc, strict=False))
        return max(v, max(0.0, -float(i[0])) * _SP_M / VIOL_RADIUS_M)

    def _vec_blocks(self):
        for k in range(self.n_burns):
            off = self.n_dur + k * self.n_per_burn
            yield slice(off, off + self.n_alpha)

    def total_burn(self, x):
        """Sum of burn durations in units of 100 s."""
        return float(np.sum(np.asarray(x)[: self.n_dur][self.burn_mask]))

    def objective(self, x):
        x = np.asarray(x, float)
        f = self.total_burn(x)
        if self.steering == "vector":
            for sl in self._vec_blocks():
                f += _VEC_PENALTY * (float(x[sl] @ x[sl]) - 1.0) ** 2
        return f

    def objective_grad(self, x):
        x = np.asarray(x, float)
        g = np.zeros(self.nx)
        g[: self.n_dur][self.burn_mask] = 1.0
        if self.steering == "vector":
            for sl in self._vec_blocks():
                g[sl] += _VEC_PENALTY * 4.0 * (float(x[sl] @ x[sl]) - 1.0) * x[sl]
        return g


# ------------------------------------------------------------------------------------------
# numerical verification of a plan (EI by altitude event)
# ------------------------------------------------------------------------------------------
def _verify(prob: _Problem, x, with_traj=False):
    dur_s, alpha, beta = prob.unpack(x)
    sim = prob.simulate(dur_s, alpha, beta, dense=with_traj)
    y = sim["y"]
    t_last = float(np.sum(dur_s))
    coast_final_s = 0.0
    final_sol = None
    if prob.final_coast:
        rr0 = float(np.linalg.norm(y[:3]))
        if rr0 <= prob.rei:
            return {"ok": False, "reason": "last burn ends below r_EI", "sim": sim}

        def ev(t, yy):
            return math.sqrt(yy[0] ** 2 + yy[1] ** 2 + yy[2] ** 2) - prob.rei
        ev.terminal = True
        ev.direction = -1.0
        tmax = 2.0 * prob.period_s / prob.TU
        final_sol = solve_ivp(_coast_rhs, (0.0, tmax), y, method="DOP853", rtol=RTOL, atol=ATOL,
                              events=ev, dense_output=with_traj)
        if not final_sol.t_events[0].size:
            return {"ok": False, "reason": "no EI crossing within two periods", "sim": sim}
        coast_final_s = float(final_sol.t_events[0][0]) * prob.TU
        yei = final_sol.y_events[0][0]
    else:
        yei = y
    r, v = yei[:3], yei[3:]
    rr, vv = math.sqrt(r @ r), math.sqrt(v @ v)
    fpa = math.asin((r @ v) / (rr * vv))
    g, vt, theta = prob._targets_at(r / rr)
    d_speed = (vv * prob.VU - vt) if vt is not None else 0.0
    d_fpa_deg = math.degrees(fpa - g)
    d_rad_m = (rr - prob.rei) * prob.DU
    path_margin_m = (sim["rmin_path"] - prob.rei) * prob.DU
    viol = max(abs(d_speed) / VIOL_SPEED_MPS, abs(d_fpa_deg) / VIOL_FPA_DEG,
               abs(d_rad_m) / VIOL_RADIUS_M, max(0.0, -path_margin_m) / VIOL_RADIUS_M)
    ei = {
        "time_s": t_last + coast_final_s,
        "altitude_m": rr * prob.DU - R_REF_M,
        "speed_mps": vv * prob.VU,
        "fpa_deg": math.degrees(fpa),
        "target_speed_mps": vt,
        "target_fpa_deg": math.degrees(g),
        "theta_rad": theta,
        "mass_kg": float(sim["m"]),
        "r_m": (r * prob.DU).tolist(),
        "v_mps": (v * prob.VU).tolist(),
    }
    return {"ok": True, "ei": ei, "viol": viol, "coast_final_s": coast_final_s,
            "path_margin_m": path_margin_m, "d_speed_mps": d_speed, "d_fpa_deg": d_fpa_deg,
            "d_radius_m": d_rad_m, "sim": sim, "final_sol": final_sol}


# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------
@dataclass
class DirectResult:
    sequence: str
    targets: str
    success: bool
    burn_times_s: list
    coast_times_s: list          # every coast in order, including the final coast to EI
    total_burn_s: float
    propellant_kg: float
    delta_v_mps: float           # rocket equation with the vehicle's Isp*g0 (reporting only)
    ei: dict
    constraint_violation: float  # scaled (speed/1000 m/s, FPA/10 deg, radius/100 km)
    path_margin_m: float         # min |r| - r_EI over the arcs before EI
    alpha_coeffs: list           # per burn, steering coefficients (see `steering`)
    beta_coeffs: list
    thrust_angle_deg: list       # per burn, alpha at tau = 0, 0.5, 1 (deg; 180 = braking)
    steering: str                # 'vector' or 'angle' (module docstring)
    n_angle_coeffs: int          # Legendre terms per steering component
    n_starts: int                # stage-A starts
    n_feasible: int              # verified-feasible stage-B plans
    starts: list                 # per stage-A start / stage-B refinement: dict(total_burn_s, violation, ...)
    wall_time_s: float
    n_propagations: int
    message: str = ""
    x: list = field(default_factory=list)

    def to_dict(self):
        d = dict(self.__dict__)
        return d


def _build_result(prob: _Problem, x, ver, success, starts_info, n_feasible, wall, msg):
    dur_s, alpha, beta = prob.unpack(x)
    burns = [float(d) for d, a in zip(dur_s, prob.arcs, strict=False) if a == "B"]
    coasts = [float(d) for d, a in zip(dur_s, prob.arcs, strict=False) if a == "C"]
    if prob.final_coast:
        coasts.append(float(ver.get("coast_final_s", float("nan"))))
    total = float(sum(burns))
    prop = prob.mdot * total
    dv = prob.vehicle.delta_v_mps(prob.m0, prob.m0 - prop) if prop < prob.m0 else float("inf")
    return DirectResult(
        sequence=prob.sequence, targets=prob.targets.kind, success=bool(success),
        burn_times_s=burns, coast_times_s=coasts, total_burn_s=total, propellant_kg=prop,
        delta_v_mps=dv, ei=ver.get("ei", {}), constraint_violation=float(ver.get("viol", float("inf"))),
        path_margin_m=float(ver.get("path_margin_m", float("nan"))),
        alpha_coeffs=[np.asarray(a).tolist() for a in alpha],
        beta_coeffs=[np.asarray(b).tolist() for b in beta],
        thrust_angle_deg=[[math.degrees(float(steering_angle(prob.steering, a, t))) for t in (0.0, 0.5, 1.0)]
                          for a in alpha],
        steering=prob.steering, n_angle_coeffs=prob.n_terms, n_starts=len(starts_info), n_feasible=n_feasible,
        starts=starts_info, wall_time_s=wall, n_propagations=prob.n_sims, message=msg,
        x=np.asarray(x).tolist())


# ------------------------------------------------------------------------------------------
# baseline and starts
# ------------------------------------------------------------------------------------------
def _fpa_residual_deg(prob: _Problem, dur_s, alpha):
    """Conic EI FPA error (deg, linearised in cos) for a single-burn plan; + = too shallow."""
    sim = prob.simulate(dur_s, alpha, [np.zeros(prob.n_beta)] * prob.n_burns)
    vei, xc, rf_hat = prob._conic_ei(sim["y"])
    g, _, _ = prob._targets_at(rf_hat)
    return math.degrees((xc - math.cos(g)) / math.sin(-g))


def _baseline_burn(prob: _Problem, coast_s=0.0, tb_max=3000.0):
    """Burn time of a horizontal-braking (alpha = 180 deg) burn that meets only the FPA."""
    arcs = prob.arcs
    if prob.n_burns != 1 or not prob.final_coast:
        raise ValueError("baseline needs a single-burn sequence with a final coast (CBC/BC)")
    zero = [np.zeros(prob.n_alpha)]

    def dur(tb):
        return np.array([coast_s if a == "C" else tb for a in arcs])

    def f(tb):
        return _fpa_residual_deg(prob, dur(tb), zero)

    lo, flo = 1.0, f(1.0)
    if flo <= 0.0:
        return lo
    tb = lo
    while tb < tb_max:
        hi = min(tb * 1.5 + 10.0, tb_max)
        fhi = f(hi)
        if fhi <= 0.0:
            return brentq(f, tb, hi, xtol=1e-7, rtol=1e-12)
        tb = hi
    return float("nan")


def retrograde_fpa_baseline(r0_m, v0_mps, m0_kg, vehicle, mu, targets="set5", u_hac=None,
                            coast_s=0.0):
    """Burn time (s) of a pure horizontal-braking single burn after `coast_s` that meets only
    the EI flight-path angle (speed free).  A feasible point of the direct problem with
    targets 'fpa', hence an upper bound on its optimum."""
    t = make_targets(targets)
    seq = "CBC" if coast_s > 0 else "BC"
    prob = _Problem(r0_m, v0_mps, m0_kg, vehicle, mu, seq, t, u_hac, n_terms=1, steering="angle")
    return _baseline_burn(prob, coast_s)


def _default_starts(prob: _Problem):
    """Stage-A start plans (dur_s, ANGLE-mode Legendre coefs per burn); nothing from the
    indirect solver."""
    starts = []
    P = prob.period_s
    if prob.n_burns == 1:
        # burn-time scale: the horizontal-braking FPA-only (gamma = -1 deg) burn without coast
        try:
            bprob = _Problem(prob.r0 * prob.DU, prob.v0 * prob.VU, prob.m0, prob.vehicle, prob.mu, "BC",
                             Targets("fpa", gamma_ei_deg=-1.0, r_ei_m=prob.targets.r_ei_m), None,
                             n_terms=1, rtol=1e-10, steering="angle")
            base = _baseline_burn(bprob)
        except Exception:
            base = float("nan")
        if not np.isfinite(base):
            base = 200.0
        has_c1 = prob.arcs[0] == "C"
        tbs = [max(base, 60.0), max(2.5 * base, 200.0)]
        # (offset, linear sweep) of the angle alpha - pi: braking, tilted, rotating both ways
        shapes = [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 1.5), (0.0, -1.5)]
        for tb in tbs:
            for a0, a1 in shapes:
                dur = [0.0, tb] if has_c1 else [tb]
                starts.append((np.array(dur, float), [np.array([a0, a1])]))
        if has_c1 and not prob.symmetric:
            # the initial coast matters (elliptic orbit, set3): a grid of coasts over one period
            for k in range(1, 6):
                for a0 in (0.0, 0.5):
                    starts.append((np.array([k * P / 6.0, tbs[0]]), [np.array([a0, 0.0])]))
    else:
        # two burns: brake, coast a fraction of an orbit, brake again
        for tb1 in (250.0, 400.0):
            for cf in (0.3, 0.4, 0.5):
                for tb2 in (100.0, 250.0):
                    dur = [tb1, cf * P, tb2]
                    starts.append((np.array(dur), [np.array([0.0, 0.0]), np.array([0.0, 0.0])]))
    return starts


def _start_from_guess(prob: _Problem, guess):
    burns = list(guess.get("burn_times_s", []))
    coasts = list(guess.get("coast_times_s", []))
    dur = []
    ib = ic = 0
    for a in prob.arcs:
        if a == "B":
            dur.append(float(burns[ib]))
            ib += 1
        else:
            dur.append(float(coasts[ic]) if ic < len(coasts) else 0.0)
            ic += 1
    alpha = guess.get("alpha_coeffs")
    src = guess.get("steering", "angle")
    if alpha is None:
        alpha, src = [np.zeros(1)] * prob.n_burns, "angle"
    for j, v in prob.fixed.items():
        if j < len(dur):
            dur[j] = v * prob.dur_scale[j]
    return np.array(dur), _convert_all(prob, alpha, src)


def _convert_all(prob: _Problem, alpha, steering_from):
    return [convert_steering(steering_from, np.asarray(a, float), prob.steering, prob.n_terms)
            for a in alpha]


# ------------------------------------------------------------------------------------------
# solver
# ------------------------------------------------------------------------------------------
def _run_slsqp(prob: _Problem, x0, maxiter=200, ftol=1e-12):
    """SLSQP over the free variables; returns (scipy result, full x)."""
    bnds = prob.bounds()
    lo = np.array([b[0] for b in bnds])
    hi = np.array([b[1] for b in bnds])
    base = np.clip(np.asarray(x0, float), lo, hi)
    for j, v in prob.fixed.items():
        base[j] = v
    free = prob.free

    def full(z):
        x = base.copy()
        x[free] = z
        return x

    cons = [
        {"type": "eq", "fun": lambda z: prob.residuals(full(z))[0],
         "jac": lambda z: prob.jacobians(full(z))[0][:, free]},
        {"type": "ineq", "fun": lambda z: prob.residuals(full(z))[1],
         "jac": lambda z: prob.jacobians(full(z))[1][:, free]},
    ]
    res = minimize(lambda z: prob.objective(full(z)), base[free],
                   jac=lambda z: prob.objective_grad(full(z))[free], method="SLSQP",
                   bounds=[bnds[j] for j in free], constraints=cons,
                   options={"maxiter": maxiter, "ftol": ftol})
    return res, full(res.x)


def solve_direct(r0_m, v0_mps, m0_kg, vehicle: Vehicle, mu=MU_WGS84_M3PS2, sequence="CBC",
                 targets="set5", u_hac=None, starts=None, n_angle_coeffs=3, guess=None,
                 n_oop_coeffs=0, maxiter=400, n_refine=3, stage_a_coeffs=2, stage_a_maxiter=100,
                 refine_within=0.03, pin_symmetric_coast=True, steering="vector", ftol=1e-11, ftol_a=1e-9,
                 verbose=False) -> DirectResult:
    """Direct-method fuel-optimal deorbit plan.

    r0_m, v0_mps: initial ECI state (m, m/s); m0_kg: initial mass; vehicle: a Vehicle
      (thrust_n, mass_flow_kgps; isp_s only for the reported dV); mu: m^3/s^2;
    sequence: 'CBC' | 'BC' | 'BCB' | 'BCBC';
    targets: 'set5' | 'set3' | 'fpa' | dict | Targets; u_hac: unit vector (set3 only);
    starts: None (default multi-start), an int (first n default starts) or a list of plan
      dicts (same keys as `guess`) replacing the default starts;
    n_angle_coeffs: Legendre coefficients of the in-plane thrust angle per burn;
    guess: optional plan dict(burn_times_s=[...], coast_times_s=[coasts before the final
      coast], alpha_coeffs=[[...] per burn] (optional)) -- added as a stage-A start AND
      refined directly as a stage-B candidate;
    n_oop_coeffs: out-of-plane angle coefficients per burn (0 = planar thrust);
    pin_symmetric_coast: fix CBC's initial coast at 0 for a circular orbit with set5/fpa.

    Algorithm: stage A = SLSQP from every start with `stage_a_coeffs` angle coefficients and
    rtol 1e-10; stage B = the `n_refine` best distinct stage-A optima (and the guess) are
    re-solved with `n_angle_coeffs` coefficients at rtol 1e-12 and verified by numerical
    propagation to the EI altitude event.  The best verified-feasible plan is returned.
    """
    t0 = time.perf_counter()
    tg = make_targets(targets)
    common = dict(u_hac=u_hac, pin_symmetric_coast=pin_symmetric_coast, steering=steering)
    prob = _Problem(r0_m, v0_mps, m0_kg, vehicle, mu, sequence, tg, n_terms=n_angle_coeffs,
                    n_beta=n_oop_coeffs, **common)
    na = max(1, min(stage_a_coeffs, n_angle_coeffs))
    probA = _Problem(r0_m, v0_mps, m0_kg, vehicle, mu, sequence, tg, n_terms=na, n_beta=0,
                     rtol=1e-10, fd_h=1e-5, **common)
    if starts is None or isinstance(starts, int):
        st = [(d, _convert_all(probA, al, "angle")) for d, al in _default_starts(probA)]
        if isinstance(starts, int):
            st = st[:starts]
    else:
        st = [_start_from_guess(probA, s) for s in starts]
    guess_plan = _start_from_guess(prob, guess) if guess is not None else None
    if guess_plan is not None:
        st = [_start_from_guess(probA, guess)] + st

    # ---- stage A ----
    starts_info, cands = [], []
    for k, (dur, alpha) in enumerate(st):
        ts = time.perf_counter()
        try:
            res, x = _run_slsqp(probA, probA.pack(dur, alpha), stage_a_maxiter, ftol_a)
            viol = probA.conic_violation(x)
            total = probA.total_burn(x) * _BURN_SCALE_S
            msg, nit = str(res.message), int(res.nit)
            d_s, al, _ = probA.unpack(x)
            cands.append((viol, total, d_s, al, k))
        except Exception as exc:     # a failed start is recorded, not fatal
            viol, total, msg, nit = float("inf"), float("inf"), f"error: {exc!r}", 0
        info = {"stage": "A", "start": k, "start_durations_s": np.asarray(dur).tolist(),
                "start_alpha": [np.asarray(a).tolist() for a in alpha], "total_burn_s": total,
                "violation": viol, "nit": nit, "message": msg, "wall_s": time.perf_counter() - ts}
        starts_info.append(info)
        if verbose:
            print(f"  A{k}: total {total:.4f} s viol {viol:.1e} nit {nit} {info['wall_s']:.1f}s {msg}",
                  file=sys.stderr)

    # ---- choose stage-B candidates: best distinct feasible optima (else least violating) ----
    feas = sorted([c for c in cands if c[0] < 1e-4], key=lambda c: c[1])
    if feas:
        feas = [c for c in feas if c[1] <= (1.0 + refine_within) * feas[0][1]]
    chosen = []
    for c in feas:
        if all(abs(c[1] - o[1]) > 1e-3 * max(1.0, abs(o[1])) for o in chosen):
            chosen.append(c)
        if len(chosen) >= n_refine:
            break
    if not chosen:
        chosen = sorted(cands, key=lambda c: c[0])[:n_refine]
    plans = [(c[2], _convert_all(prob, c[3], probA.steering), f"A{c[4]}") for c in chosen]
    if guess_plan is not None:
        plans.insert(0, (guess_plan[0], guess_plan[1], "guess"))

    # ---- stage B ----
    best, fallback, n_feas = None, None, 0
    for dur, alpha, tag in plans:
        ts = time.perf_counter()
        try:
            res, x = _run_slsqp(prob, prob.pack(dur, alpha), maxiter, ftol)
            ver = _verify(prob, x)
            viol = ver["viol"] if ver["ok"] else float("inf")
            total = prob.total_burn(x) * _BURN_SCALE_S
            msg, nit = str(res.message), int(res.nit)
        except Exception as exc:
            ver, x, viol, total, msg, nit = {"ok": False}, None, float("inf"), float("inf"), f"error: {exc!r}", 0
        info = {"stage": "B", "from": tag, "total_burn_s": total, "violation": viol, "nit": nit,
                "message": msg, "wall_s": time.perf_counter() - ts}
        starts_info.append(info)
        if verbose:
            print(f"  B({tag}): total {total:.4f} s viol {viol:.1e} nit {nit} {info['wall_s']:.1f}s {msg}",
                  file=sys.stderr)
        if x is None:
            continue
        if viol < FEAS_TOL:
            n_feas += 1
            if best is None or total < best[0]:
                best = (total, x, ver)
        elif ver.get("ok") and (fallback is None or viol < fallback[0]):
            fallback = (viol, x, ver)
    wall = time.perf_counter() - t0
    if best is not None:
        out = _build_result(prob, best[1], best[2], True, starts_info, n_feas, wall, "ok")
    elif fallback is not None:
        out = _build_result(prob, fallback[1], fallback[2], False, starts_info, 0, wall,
                            "no feasible plan found (least-violating plan returned)")
    else:
        x = prob.pack(*plans[0][:2]) if plans else np.zeros(prob.nx)
        out = _build_result(prob, x, {"viol": float("inf")}, False, starts_info, 0, wall,
                            "no start converged")
    out.n_starts = len(st)
    out.n_propagations = prob.n_sims + probA.n_sims
    return out


def propagate_plan(r0_m, v0_mps, m0_kg, vehicle, mu, sequence, targets, burn_times_s, coast_times_s,
                   alpha_coeffs, beta_coeffs=None, u_hac=None, steering="vector", dense=False):
    """Re-propagate a direct plan numerically (DOP853 rtol 1e-12, EI altitude event).

    coast_times_s: the coasts BEFORE the final coast (CBC: [t_c1]; BC: []; BCB/BCBC: [t_c]);
    alpha_coeffs / beta_coeffs / steering as in DirectResult.
    Returns dict(ok, ei, violation, path_margin_m, coast_final_s, d_speed_mps, d_fpa_deg,
    d_radius_m[, sols, time_units_s, length_units_m]).
    """
    tg = make_targets(targets)
    na = max(len(a) for a in alpha_coeffs) if alpha_coeffs else 1
    n_terms = na if steering == "angle" else (na + 2) // 2
    nb = max((len(b) for b in beta_coeffs), default=0) if beta_coeffs else 0
    prob = _Problem(r0_m, v0_mps, m0_kg, vehicle, mu, sequence, tg, u_hac, n_terms=n_terms, n_beta=nb,
                    pin_symmetric_coast=False, steering=steering)
    x = prob.pack(*_start_from_guess(prob, {"burn_times_s": burn_times_s, "coast_times_s": coast_times_s,
                                            "alpha_coeffs": alpha_coeffs, "steering": steering}),
                  beta=beta_coeffs)
    ver = _verify(prob, x, with_traj=dense)
    out = {k: ver.get(k) for k in ("ok", "ei", "coast_final_s", "path_margin_m", "d_speed_mps",
                                   "d_fpa_deg", "d_radius_m")}
    out["violation"] = ver.get("viol", float("inf"))
    out["reason"] = ver.get("reason")
    if dense:
        out["sols"] = ver["sim"]["sols"] + [ver.get("final_sol")]
        out["time_units_s"] = prob.TU
        out["length_units_m"] = prob.DU
    return out


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------
def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def main(argv=None):
    from deorbit_guidance.cases import get_case
    ap = argparse.ArgumentParser(prog="python -m validation.direct_method",
                                 description="Independent direct-method deorbit optimum")
    ap.add_argument("--case", default="circular-15")
    ap.add_argument("--targets", default="set5", choices=["set5", "set3", "fpa"])
    ap.add_argument("--sequence", default="CBC", choices=sorted(SEQUENCES))
    ap.add_argument("--vehicle", default="shuttle-oms")
    ap.add_argument("--mu", type=float, default=MU_WGS84_M3PS2)
    ap.add_argument("--v-ei", type=float, default=7879.5)
    ap.add_argument("--gamma-ei", type=float, default=-1.0)
    ap.add_argument("--hac-angle-deg", type=float, default=None,
                    help="set3: u_hac = initial position rotated this far ahead along the orbit")
    ap.add_argument("--u-hac", type=float, nargs=3, default=None, help="set3: u_hac ECI vector")
    ap.add_argument("--n-angle", type=int, default=3, help="Legendre terms per steering component")
    ap.add_argument("--steering", default="vector", choices=["vector", "angle"])
    ap.add_argument("--n-oop", type=int, default=0)
    ap.add_argument("--starts", type=int, default=None, help="use only the first N default starts")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    r0, v0 = get_case(a.case).state(a.mu)
    veh = VEHICLES[a.vehicle]
    u_hac = None
    if a.targets == "set3":
        if a.u_hac is not None:
            u_hac = np.array(a.u_hac, float)
        else:
            u_hac = u_hac_along_orbit(r0, v0, 80.0 if a.hac_angle_deg is None else a.hac_angle_deg)
    tg = Targets(kind=a.targets, v_ei_mps=a.v_ei, gamma_ei_deg=a.gamma_ei)
    res = solve_direct(r0, v0, veh.mass_kg, veh, a.mu, a.sequence, tg, u_hac=u_hac, starts=a.starts,
                       n_angle_coeffs=a.n_angle, n_oop_coeffs=a.n_oop, steering=a.steering,
                       verbose=a.verbose)
    d = res.to_dict()
    d["case"] = a.case
    if u_hac is not None:
        d["u_hac"] = np.asarray(u_hac).tolist()
    if a.json:
        print(json.dumps(d, indent=1, default=_json_default))
    else:
        ei = res.ei
        print(f"{a.case} {a.sequence} {a.targets}: success={res.success} total burn {res.total_burn_s:.3f} s "
              f"(burns {', '.join(f'{b:.3f}' for b in res.burn_times_s)}; coasts "
              f"{', '.join(f'{c:.2f}' for c in res.coast_times_s)}) propellant {res.propellant_kg:.1f} kg "
              f"dV {res.delta_v_mps:.2f} m/s")
        if ei:
            print(f"  EI: t {ei['time_s']:.2f} s h {ei['altitude_m']:.3f} m V {ei['speed_mps']:.4f} m/s "
                  f"FPA {ei['fpa_deg']:.6f} deg (targets {ei['target_speed_mps']}, {ei['target_fpa_deg']:.6f})")
        print(f"  violation {res.constraint_violation:.2e}, path margin {res.path_margin_m:.0f} m, "
              f"feasible starts {res.n_feasible}/{res.n_starts}, wall {res.wall_time_s:.1f} s, "
              f"propagations {res.n_propagations}")
    return 0 if res.success else 1


if __name__ == "__main__":
    sys.exit(main())

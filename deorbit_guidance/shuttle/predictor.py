"""Powered-flight predictor-corrector of the Shuttle-style mode: UPFG / PEG-4 in its deorbit
(target-line) form (Tempelman 1973 Sec. 2 and ref. 1; shuttle-targeting-baseline.md Sec. 6.2).

One constant-thrust phase with the constant-turning-rate law u(t) = λ cos ω_F(t - t_λ) +
(i_h × λ) sin ω_F(t - t_λ) (steering.py). Each pass:

1. t_go from |v_go| (thrust acceleration T/(m - ṁt), exact, with the turning loss),
2. thrust integrals by 16-point Gauss-Legendre quadrature: t_λ (the centroid of the turning,
   ∫ a_T sin ω_F(t - t_λ) dt = 0), the velocity along λ and the thrust displacement r_go,
3. gravity over the burn from the UPFG biased coast: r_c1 = r - r_go/10 - v_go t_go/30,
   v_c1 = v + 1.2 r_go/t_go - v_go/10 coasted (conic) for t_go,
4. the burnout state r_p, v_p, the required velocity there from LTVCON (the conic that reaches
   the EI target vector on the target line v_r = c1 + c2 v_h), and v_go ← v_go - (v_p - v_d),

until |v_p - v_d| is below the tolerance. SI/ECI throughout.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kepler import coast_si
from .conic import angle_about, line_velocity, time_through_angle, unit
from .steering import direction

_X, _W = np.polynomial.legendre.leggauss(16)
_X = 0.5 * (_X + 1.0)
_W = 0.5 * _W


@dataclass
class ThrustIntegrals:
    t_go_s: float
    t_lambda_s: float        # centroid of the turning (from the burn start)
    l_par_mps: float         # ∫ a_T cos ω_F(t - t_λ) dt: velocity gained along λ
    s_par_m: float           # ∫∫ along λ: thrust displacement along λ
    s_perp_m: float          # ... along i_h × λ
    l_total_mps: float       # ∫ a_T dt (rocket equation)


def thrust_integrals(t_go_s, mass_kg, thrust_n, mdot_kgps, omega_f) -> ThrustIntegrals:
    """Thrust integrals of a constant-thrust burn of t_go_s with the constant-rate law."""
    s = t_go_s * _X
    w = t_go_s * _W
    a = thrust_n / (mass_kg - mdot_kgps * s)
    if omega_f == 0.0:
        t_lam = float(np.sum(w * a * s) / np.sum(w * a)) if t_go_s > 0 else 0.0
    else:
        t_lam = math.atan2(float(np.sum(w * a * np.sin(omega_f * s))),
                           float(np.sum(w * a * np.cos(omega_f * s)))) / omega_f
    phi = omega_f * (s - t_lam)
    c, sn = np.cos(phi), np.sin(phi)
    lever = t_go_s - s
    return ThrustIntegrals(float(t_go_s), t_lam, float(np.sum(w * a * c)), float(np.sum(w * lever * a * c)),
                           float(np.sum(w * lever * a * sn)), float(np.sum(w * a)))


def time_to_go(vgo_mps, mass_kg, thrust_n, mdot_kgps, omega_f) -> ThrustIntegrals:
    """Burn time whose velocity gain along λ equals |v_go| (rocket equation, then Newton
    on the turning loss). Raises ValueError when the mass would be exhausted."""
    vex = thrust_n / mdot_kgps
    tau = mass_kg / mdot_kgps
    t = tau * (1.0 - math.exp(-vgo_mps / vex))
    for _ in range(8):
        ints = thrust_integrals(t, mass_kg, thrust_n, mdot_kgps, omega_f)
        f = ints.l_par_mps - vgo_mps
        a_end = thrust_n / (mass_kg - mdot_kgps * t)
        d = a_end * math.cos(omega_f * (t - ints.t_lambda_s))
        step = f / d
        t -= step
        if not (0.0 <= t < tau):
            raise ValueError("burn would exhaust the vehicle mass")
        if abs(step) < 1e-9 * (1.0 + t):
            break
    return thrust_integrals(t, mass_kg, thrust_n, mdot_kgps, omega_f)


@dataclass
class BurnPrediction:
    """Converged (or last) PEG pass from a state at t = 0 of the prediction (SI/ECI)."""
    converged: bool
    iterations: int
    miss_mps: float
    vgo_mps: np.ndarray         # velocity to be gained (thrust part)
    t_go_s: float
    t_lambda_s: float
    lam: np.ndarray             # thrust direction at t_λ
    lam_perp: np.ndarray        # i_h × λ (direction of the turning)
    omega_f: float
    i_h: np.ndarray
    r_bo_m: np.ndarray          # burnout state
    v_bo_mps: np.ndarray
    r_ei_m: np.ndarray | None   # EI state on the required conic from burnout
    v_ei_mps: np.ndarray | None
    coast_s: float              # burnout -> EI

    def direction(self, t_s: float):
        """Commanded thrust unit vector t_s after the prediction's state."""
        return direction(self.lam, self.lam_perp, self.omega_f, t_s - self.t_lambda_s)

    @property
    def delta_v_mps(self) -> float:
        return float(np.linalg.norm(self.vgo_mps))


def _pass(r, v, m, thrust, mdot, mu, vgo, i_h, omega_f):
    L = float(np.linalg.norm(vgo))
    lam = vgo / L
    lam_perp = unit(np.cross(i_h, lam))
    ints = time_to_go(L, m, thrust, mdot, omega_f)
    tgo = ints.t_go_s
    rgo = lam * ints.s_par_m + lam_perp * ints.s_perp_m
    rc1 = r - rgo / 10.0 - vgo * (tgo / 30.0)
    vc1 = v + 1.2 * rgo / tgo - vgo / 10.0
    rc2, vc2 = coast_si(rc1, vc1, tgo, mu)
    vgrav = vc2 - vc1
    rgrav = rc2 - rc1 - vc1 * tgo
    rp = r + v * tgo + rgrav + rgo
    vp = v + vgrav + vgo
    return ints, lam, lam_perp, rp, vp


def predict_burn(r_m, v_mps, mass_kg, thrust_n, mdot_kgps, mu, r_target_m, c1_mps, c2, omega_f,
                 vgo0=None, i_h=None, tol_mps=1e-4, max_iter=60, min_vgo_mps=1e-3) -> BurnPrediction:
    """PEG-4 predictor-corrector from (r, v, m) to the EI target vector r_target on the line.

    vgo0: warm start (default: the impulsive LTVCON Δv). i_h: transfer-plane normal (default
    the orbit normal). Raises ValueError when no conic reaches the target on the line.
    """
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    rt = np.asarray(r_target_m, float)
    i_h = unit(np.cross(r, v)) if i_h is None else unit(i_h)
    if vgo0 is None:
        vd = line_velocity(r, rt, c1_mps, c2, mu, i_h)
        if vd is None:
            raise ValueError("no conic reaches the EI target on the target line")
        vgo = vd - v
    else:
        vgo = np.asarray(vgo0, float).copy()
    if np.linalg.norm(vgo) < min_vgo_mps:
        vgo = unit(vgo if np.linalg.norm(vgo) > 0 else -v) * min_vgo_mps
    converged, miss_n, it = False, float("inf"), 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is reported after the loop
        ints, lam, lam_perp, rp, vp = _pass(r, v, mass_kg, thrust_n, mdot_kgps, mu, vgo, i_h, omega_f)
        vd = line_velocity(rp, rt, c1_mps, c2, mu, i_h)
        if vd is None:
            raise ValueError("no conic from the predicted burnout reaches the EI target on the line")
        miss = vp - vd
        miss_n = float(np.linalg.norm(miss))
        if miss_n < tol_mps:
            converged = True
            break
        vgo = vgo - miss
        if np.linalg.norm(vgo) < min_vgo_mps:
            vgo = unit(vgo) * min_vgo_mps
    theta = angle_about(rp, rt, i_h) % (2.0 * math.pi)
    coast_s = time_through_angle(rp, vd, theta, mu)
    r_ei, v_ei = coast_si(rp, vd, coast_s, mu)
    return BurnPrediction(converged, it, miss_n, vgo, ints.t_go_s, ints.t_lambda_s, lam, lam_perp,
                          omega_f, i_h, rp, vp, r_ei, v_ei, coast_s)


def thrust_displacement(t_s, mass_kg, thrust_n, mdot_kgps, pred: BurnPrediction):
    """(Δr, Δv) due to thrust alone from the burn start to t_s (≤ t_go) of a prediction's
    steering: ∫0^t (t - s) a_T(s) u(s) ds and ∫0^t a_T(s) u(s) ds (Gauss-Legendre)."""
    if t_s <= 0.0:
        return np.zeros(3), np.zeros(3)
    s = t_s * _X
    w = t_s * _W
    a = thrust_n / (mass_kg - mdot_kgps * s)
    phi = pred.omega_f * (s - pred.t_lambda_s)
    u = np.cos(phi)[:, None] * pred.lam + np.sin(phi)[:, None] * pred.lam_perp
    dv = (w * a) @ u
    dr = (w * (t_s - s) * a) @ u
    return dr, dv


def _rotate_in_plane(x, i_h, angle):
    return math.cos(angle) * x + math.sin(angle) * np.cross(i_h, x)


def predict_burn_j2(r_m, v_mps, mass_kg, thrust_n, mdot_kgps, mu, r_target_m, c1_mps, c2, omega_f,
                    vgo0=None, i_h=None, offset=(0.0, 0.0), iters=4, tol_rad=1e-8, tol_mps=1e-4):
    """Offset targeting for a J2 coast from burnout to EI (baseline Sec. 5.5; Tempelman Sec. 2
    phase 2, "a precision update of the trajectory from the end of the burn to the EI point").

    The conic predictor aims at r_OF (r_target rotated by δθ about i_h) on the line shifted by
    δc1; the burnout state is coasted to the EI radius with J2 (perturbed.coast_to_radius_j2)
    and δθ, δc1 are corrected by the misses until that coast ends at r_target on the true line.
    Returns (prediction with the J2 EI state, updated offset (δθ, δc1))."""
    from ..perturbed import coast_to_radius_j2
    r = np.asarray(r_m, float)
    rt = np.asarray(r_target_m, float)
    i_h = unit(np.cross(r, v_mps)) if i_h is None else unit(i_h)
    d_th, d_c1 = offset
    r_ei = float(np.linalg.norm(rt))
    pred = None
    for _ in range(iters):
        pred = predict_burn(r, v_mps, mass_kg, thrust_n, mdot_kgps, mu, _rotate_in_plane(rt, i_h, d_th),
                            c1_mps + d_c1, c2, omega_f, vgo0=vgo0, i_h=i_h)
        hit = coast_to_radius_j2(pred.r_bo_m, pred.v_bo_mps, r_ei, mu, max(pred.coast_s, 60.0))
        if hit is None:
            raise ValueError("the J2 coast from the predicted burnout does not reach EI")
        t_c, re, ve = hit
        pred.r_ei_m, pred.v_ei_mps, pred.coast_s = re, ve, t_c
        vr = float(re @ ve) / float(np.linalg.norm(re))
        e_f = vr - c1_mps - c2 * math.sqrt(max(float(ve @ ve) - vr * vr, 0.0))
        e_th = angle_about(rt, re, i_h)
        if abs(e_th) < tol_rad and abs(e_f) < tol_mps:
            break
        d_th, d_c1 = d_th - e_th, d_c1 - e_f
        vgo0 = pred.vgo_mps
    return pred, (d_th, d_c1)

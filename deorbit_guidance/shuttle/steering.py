"""Constant-turning-rate steering of the Shuttle-style mode (Tempelman 1973 Sec. 4.2).

Conventions (shuttle-targeting-baseline.md Sec. 5.2; not stated by Tempelman): the thrust
angle α is measured from the local *retrograde* horizontal, positive up, so the thrust unit
vector is u = -cos α·i_θ + sin α·i_r; central angles θ are positive along the motion; the
thrust rotates inertially about +i_h (orbit angular momentum) at ω_F, u(t) = λ cos ω_F(t - t_λ)
+ (i_h × λ) sin ω_F(t - t_λ), so relative to the local horizontal α̇ = ω_F - ω.

Eqs. (4.1)-(4.5): the near-circular primer-vector solution tan α = -sin θ / (c3 + 2 cos θ)
(θ from the burn centroid), the primer ⟂ to the target line at EI (slope dv_r/dv_h = c2), hence
c3 = -2 cos θ_MEI - c2 sin θ_MEI, the angle α_M at the burn start θ_M < 0, and the inertial
turning rate ω_F = -2(α_M + θ_M)/t_B. ω_F = 0 (inertially fixed attitude, the operational
PEG-4 choice) is the "fixed" option.
"""
from __future__ import annotations

import math

import numpy as np

TURNING_CHOICES = ("primer", "fixed")
OMEGA_F_MAX_RATIO = 1.5        # guard: ω_F clamped to [0, 1.5 ω] (eq. 4.1 singular near c3 + 2cos θ = 0)


def primer_angle(c2: float) -> float:
    """Eq. (4.3): desired primer (= thrust) angle at EI, α_P = -(atan c2 + π/2) (rad)."""
    return -(math.atan(c2) + 0.5 * math.pi)


def c3_constant(c2: float, theta_mei: float) -> float:
    """Eq. (4.4): c3 = -2 cos θ_MEI - c2 sin θ_MEI."""
    return -2.0 * math.cos(theta_mei) - c2 * math.sin(theta_mei)


def optimal_thrust_angle(theta: float, c3: float) -> float:
    """Eq. (4.1): α(θ) = atan(-sin θ / (c3 + 2 cos θ)) (rad), θ from the burn centroid."""
    return math.atan(-math.sin(theta) / (c3 + 2.0 * math.cos(theta)))


def turning_rate(c2: float, theta_mei: float, burn_time_s: float, orbit_rate: float,
                 mode: str = "primer") -> float:
    """ω_F (rad/s) from eqs. (4.1)-(4.5) with θ_M = -ω t_B / 2; 0 for mode 'fixed'.

    theta_mei: central angle from the burn centroid to EI; orbit_rate: ω (rad/s). The result
    is clamped to [0, 1.5 ω]; near the singularity c3 + 2 cos θ_M = 0 (steep positive c2) the
    clamp decides.
    """
    if mode == "fixed" or burn_time_s <= 0.0:
        return 0.0
    if mode != "primer":
        raise ValueError(f"turning mode must be one of {', '.join(TURNING_CHOICES)}, got {mode!r}")
    theta_m = -0.5 * orbit_rate * burn_time_s
    c3 = c3_constant(c2, theta_mei)
    den = c3 + 2.0 * math.cos(theta_m)
    if abs(den) < 1e-9:
        return OMEGA_F_MAX_RATIO * orbit_rate
    alpha_m = optimal_thrust_angle(theta_m, c3)
    w = -2.0 * (alpha_m + theta_m) / burn_time_s
    if not math.isfinite(w):
        return 0.0
    return min(max(w, 0.0), OMEGA_F_MAX_RATIO * orbit_rate)


def direction(lam, lam_perp, omega_f: float, dt_from_centroid_s: float):
    """Thrust unit vector dt after the thrust centroid time t_λ (constant inertial rate)."""
    a = omega_f * dt_from_centroid_s
    u = math.cos(a) * np.asarray(lam) + math.sin(a) * np.asarray(lam_perp)
    return u / np.linalg.norm(u)


def thrust_angle(u, r_m, i_h) -> float:
    """α (rad) of the thrust unit vector u at position r: atan2(u·i_r, -u·i_θ)."""
    i_r = np.asarray(r_m, float) / np.linalg.norm(r_m)
    i_t = np.cross(i_h, i_r)
    return math.atan2(float(u @ i_r), float(-(u @ i_t)))

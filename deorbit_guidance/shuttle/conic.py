"""Conic (two-body) helpers of the Shuttle-style mode, in SI/ECI.

(The conic state extrapolation, the role of GN&C Doc. 25 in Tempelman 1973, is
kepler.coast_si.)
* `time_through_angle`: conic time of flight through a central angle (Δt_IP, Tempelman 4.1);
* `line_velocity`: the PEG-4 "LTVCON" closed form (shuttle-targeting-baseline.md Sec. 6.2):
  the velocity at r0 on the conic that reaches the EI radius in the direction of r1 with
  v_r = c1 + c2·v_h there (the target line, Tempelman Sec. 1).
"""
from __future__ import annotations

import math

import numpy as np

from ..kepler import mean_anomaly


def unit(a):
    a = np.asarray(a, float)
    return a / np.linalg.norm(a)


def angle_about(a, b, axis) -> float:
    """Signed angle (rad, (-π, π]) from a to b about `axis` (in the plane ⟂ axis)."""
    return math.atan2(float(np.cross(a, b) @ axis), float(np.asarray(a) @ b))


def in_plane(u, i_h):
    """Unit projection of u into the plane ⟂ i_h (Tempelman i_LSP = unit(i × i_H))."""
    u = np.asarray(u, float)
    return unit(u - (u @ i_h) * i_h)


def time_through_angle(r_m, v_mps, theta_rad: float, mu: float) -> float:
    """Conic time of flight from (r, v) through the central angle θ (any sign, several
    revolutions allowed): negative for θ < 0. Elliptic orbits only."""
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    h = np.cross(r, v)
    hn = float(np.linalg.norm(h))
    rn = float(np.linalg.norm(r))
    e_vec = np.cross(v, h) / mu - r / rn
    e = float(np.linalg.norm(e_vec))
    p = hn * hn / mu
    a = p / (1.0 - e * e)
    if e < 1e-12:
        return theta_rad * math.sqrt(a ** 3 / mu)
    e_hat = e_vec / e
    q_hat = np.cross(h / hn, e_hat)
    nu0 = math.atan2(float(r @ q_hat), float(r @ e_hat))

    def mean(nu):            # continuous across revolutions
        k = math.floor((nu + math.pi) / (2.0 * math.pi))
        return float(mean_anomaly(nu - 2.0 * math.pi * k, e)) + 2.0 * math.pi * k

    return (mean(nu0 + theta_rad) - mean(nu0)) * math.sqrt(a ** 3 / mu)


def line_velocity(r0_m, r1_m, c1_mps: float, c2: float, mu: float, i_h=None):
    """LTVCON: velocity at r0 on the conic through the radius |r1| in the direction of r1
    (transfer angle θ measured about i_h, in (0, 2π)) that arrives with v_r = c1 + c2·v_h.

    With x = v_h at r1, the conic equation at both ends gives the quadratic
    (cos θ + c2 sin θ - r1/r0) x² + c1 sin θ x + μ (1 - cos θ)/r1 = 0, solved in the stable form
    x = C/(√D - B) of the PEG-4 code (K = r1/r0 - 1, W = cot(θ/2), A = K(1+W²) + 2(1 - c2 W),
    B = c1 W, C = 2μ/r1, D = B² + AC). Then v_h0 = r1 x/r0 and
    v_r0 = v_r1 cos θ - (x - μ/(r1 x)) sin θ. Returns None when no such conic exists.
    """
    r0 = np.asarray(r0_m, float)
    r1 = np.asarray(r1_m, float)
    r0n, r1n = float(np.linalg.norm(r0)), float(np.linalg.norm(r1))
    n = np.cross(r0, r1)
    if i_h is None:
        i_h = unit(n)
    i_h = np.asarray(i_h, float)
    # transfer plane through r0 and r1, oriented like i_h
    nn = float(np.linalg.norm(n))
    if nn > 1e-9 * r0n * r1n:
        ih = n / nn if n @ i_h >= 0 else -n / nn
    else:
        ih = i_h
    theta = angle_about(r0, r1, ih) % (2.0 * math.pi)
    if theta < 1e-6:
        return None
    W = 1.0 / math.tan(0.5 * theta)
    K = r1n / r0n - 1.0
    A = K * (1.0 + W * W) + 2.0 * (1.0 - c2 * W)
    B = c1_mps * W
    C = 2.0 * mu / r1n
    D = B * B + A * C
    if D < 0.0 or math.sqrt(D) - B <= 0.0:
        return None
    x = C / (math.sqrt(D) - B)
    vr1 = c1_mps + c2 * x
    vh0 = r1n * x / r0n
    vr0 = vr1 * math.cos(theta) - (x - mu / (r1n * x)) * math.sin(theta)
    i_r0 = r0 / r0n
    return vr0 * i_r0 + vh0 * np.cross(ih, i_r0)

"""Point-mass gravity with optional zonal harmonics (J2; J2+J3+J4), selectable by name.

Models: 'kepler' (inverse square), 'j2', 'j2j3j4'. The zonal terms use the standard
potential (unit mass, zero at infinity)

    V(r) = -mu/r * [1 - sum_n Jn (Re/r)^n Pn(z/r)],   n = 2..4,

with Re = R_EQ_J2_M and J2, J3, J4 from deorbit_guidance.constants; mu is a parameter
so a profile can pick its GM. The acceleration is a = -grad V, written per term as

    a_n = mu Jn (Re/r)^n / r^2 * [((n+1) Pn + s Pn') r_hat - Pn' z_hat],   s = z/r.

The per-model kernels take and return plain floats because they run inside the ODE
right-hand side (numpy call overhead on 3-vectors would dominate there).
"""
from __future__ import annotations

import math

import numpy as np

from deorbit_guidance.constants import J2, J3, J4, R_EQ_J2_M

GRAVITY_MODELS = ("kepler", "j2", "j2j3j4")


def _accel_kepler(x, y, z, mu):
    r2 = x * x + y * y + z * z
    f = -mu / (r2 * math.sqrt(r2))
    return f * x, f * y, f * z


def _accel_j2(x, y, z, mu):
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    s = z / r
    s2 = s * s
    c2 = J2 * (R_EQ_J2_M * R_EQ_J2_M / r2)
    q = c2 * (7.5 * s2 - 1.5)          # sum Jn rho^n ((n+1) Pn + s Pn')
    w = c2 * 3.0 * s                    # sum Jn rho^n Pn'
    f = mu / (r2 * r) * (q - 1.0)
    return f * x, f * y, f * z - mu / r2 * w


def _accel_j2j3j4(x, y, z, mu):
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    s = z / r
    s2 = s * s
    rho = R_EQ_J2_M / r
    c2 = J2 * rho * rho
    c3 = J3 * rho * rho * rho
    c4 = J4 * rho * rho * rho * rho
    q = (c2 * (7.5 * s2 - 1.5)
         + c3 * s * (17.5 * s2 - 7.5)
         + c4 * ((39.375 * s2 - 26.25) * s2 + 1.875))
    w = (c2 * 3.0 * s
         + c3 * (7.5 * s2 - 1.5)
         + c4 * s * (17.5 * s2 - 7.5))
    f = mu / (r2 * r) * (q - 1.0)
    return f * x, f * y, f * z - mu / r2 * w


def _potential_xyz(model, x, y, z, mu):
    r = math.sqrt(x * x + y * y + z * z)
    s = z / r
    rho = R_EQ_J2_M / r
    if model == "kepler":
        zonal = 0.0
    elif model == "j2":
        zonal = J2 * rho ** 2 * (1.5 * s * s - 0.5)
    else:  # j2j3j4
        zonal = (J2 * rho ** 2 * (1.5 * s * s - 0.5)
                 + J3 * rho ** 3 * (2.5 * s ** 3 - 1.5 * s)
                 + J4 * rho ** 4 * (35.0 * s ** 4 - 30.0 * s * s + 3.0) / 8.0)
    return -mu / r * (1.0 - zonal)


_KERNELS = {"kepler": _accel_kepler, "j2": _accel_j2, "j2j3j4": _accel_j2j3j4}


def acceleration_function(model: str):
    """The float kernel f(x, y, z, mu) -> (ax, ay, az) in m/s^2 for `model` (for ODE RHS)."""
    try:
        return _KERNELS[model]
    except (KeyError, TypeError):
        raise ValueError(f"unknown gravity model {model!r}; choose one of "
                         f"{', '.join(GRAVITY_MODELS)}") from None


def acceleration(model: str, r, mu: float) -> np.ndarray:
    """Gravitational acceleration (m/s^2, ECI) at position r (m, 3-vector) for `model`."""
    x, y, z = (float(c) for c in r)
    return np.array(acceleration_function(model)(x, y, z, float(mu)))


def potential(model: str, r, mu: float) -> float:
    """Gravitational potential energy per unit mass V (J/kg, V -> 0 at infinity); a = -grad V."""
    acceleration_function(model)           # validates the name
    x, y, z = (float(c) for c in r)
    return _potential_xyz(model, x, y, z, float(mu))

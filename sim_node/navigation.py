"""Navigation error model: the state the guidance sees, given the plant's true state.

    nav = Navigation.from_draws(spec.nav_process, draws, seed)
    r_nav, v_nav, m_nav = nav.measure(t_s, r_true, v_true, m_true)

The error is carried per axis in the orbit frame of the true state (R radial, T along-track,
N cross-track = r x v / |r x v|, T = N x R) and rotated to ECI at each call:
  - initial error e_0 (position m, velocity m/s, from the run's draws),
  - then one error per 1 Hz state, by `NavProcess.model`:
      bias_noise    e_k = e_0 + sigma w_k                           (constant bias + white noise)
      gauss_markov  e_k = phi e_{k-1} + sqrt(1 - phi^2) sigma w_k,  phi = exp(-(t_k - t_{k-1})/tau)
      none          e_k = e_0
    with w_k standard normal from the run's "navigation.process" stream.
  - mass: the guidance's estimate is the true mass minus the initial-mass dispersion (the
    vehicle knows its loaded mass only to that accuracy; it does not know the engine errors).
The same object runs in-process (closed_loop.fly) and in the ROS 2 navigation node
(sim_node.nav_node); both call measure() once per state in time order, so both give the same
navigated states. A repeated call at the same time returns the same answer.
"""
from __future__ import annotations

import math

import numpy as np

from .dispersions import NavProcess, stream

INITIAL_KEYS = ("position_radial_m", "position_along_m", "position_cross_m",
                "velocity_radial_mps", "velocity_along_mps", "velocity_cross_mps")


def rtn_basis(r_m, v_mps) -> np.ndarray:
    """Rows R, T, N (unit vectors, ECI) of the orbit frame of (r, v)."""
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    rh = r / np.linalg.norm(r)
    h = np.cross(r, v)
    nh = h / np.linalg.norm(h)
    th = np.cross(nh, rh)
    return np.vstack([rh, th, nh])


class Navigation:
    """Per-run navigation error state (see the module doc)."""

    def __init__(self, process: NavProcess, initial_error_rtn, seed: int, mass_bias_kg: float = 0.0):
        self.process = process
        self.e0 = np.asarray(initial_error_rtn, float).reshape(6)
        self.err = self.e0.copy()
        self.sigma = np.array([*process.position_sigma_m, *process.velocity_sigma_mps], float)
        self.mass_bias_kg = float(mass_bias_kg)
        self._rng = stream(seed, "navigation.process")
        self._last_t: float | None = None
        self._last_out = None

    @classmethod
    def from_draws(cls, process: NavProcess, draws: dict, seed: int) -> Navigation:
        e0 = [draws[f"navigation.initial.{k}"] for k in INITIAL_KEYS]
        return cls(process, e0, seed, draws.get("vehicle.initial_mass_delta_kg", 0.0))

    def _step(self, t_s: float):
        model = self.process.model
        if self._last_t is None:
            w = self._rng.standard_normal(6)
            if model == "bias_noise":
                self.err = self.e0 + self.sigma * w
            return                                     # gauss_markov / none: start at e_0
        w = self._rng.standard_normal(6)
        if model == "bias_noise":
            self.err = self.e0 + self.sigma * w
        elif model == "gauss_markov":
            phi = math.exp(-max(0.0, t_s - self._last_t) / self.process.tau_s)
            self.err = phi * self.err + (math.sqrt(max(0.0, 1.0 - phi * phi)) * self.sigma) * w

    def measure(self, t_s, r_m, v_mps, mass_kg):
        """(r_nav m, v_nav m/s, mass_nav kg) for the true state at t_s (ECI).

        Plain-float arithmetic (this runs once per simulated second: numpy's per-call overhead
        on 3-vectors would cost more than the rest of the loop)."""
        t = float(t_s)
        if self._last_t is not None and t == self._last_t:
            return self._last_out
        if self._last_t is not None and t < self._last_t:
            raise ValueError(f"navigation states must come in time order: {t} after {self._last_t}")
        self._step(t)
        self._last_t = t
        x, y, z = (float(c) for c in r_m)
        vx, vy, vz = (float(c) for c in v_mps)
        rn = math.sqrt(x * x + y * y + z * z)
        rx, ry, rz = x / rn, y / rn, z / rn
        hx, hy, hz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
        hn = math.sqrt(hx * hx + hy * hy + hz * hz)
        nx, ny, nz = hx / hn, hy / hn, hz / hn
        tx, ty, tz = ny * rz - nz * ry, nz * rx - nx * rz, nx * ry - ny * rx
        e = self.err.tolist()
        r_nav = np.array([x + rx * e[0] + tx * e[1] + nx * e[2],
                          y + ry * e[0] + ty * e[1] + ny * e[2],
                          z + rz * e[0] + tz * e[1] + nz * e[2]])
        v_nav = np.array([vx + rx * e[3] + tx * e[4] + nx * e[5],
                          vy + ry * e[3] + ty * e[4] + ny * e[5],
                          vz + rz * e[3] + tz * e[4] + nz * e[5]])
        self._last_out = (r_nav, v_nav, float(mass_kg) - self.mass_bias_kg)
        return self._last_out

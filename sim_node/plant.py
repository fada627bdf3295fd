"""ROS-free plant: a point-mass vehicle in a gravity field, engine on/off, stopped at EI.

`Plant.advance(dt_s, engine_on, direction, switch_after_s)` holds the command for the step
(inertial thrust direction fixed), splits the step exactly at a commanded engine switch and
at propellant depletion, and stops exactly where |r| falls through the entry-interface
radius. Mass is not an ODE state: while burning it is m0 - mdot*tau in closed form, so the
mass drop per step is exact and the thrust acceleration T/m(tau) is evaluated analytically.

Two integrators give the same trajectory:
  'fixed'     (default) fixed-step DOP853 (Dormand-Prince 8th order tableau, taken from
              scipy) on plain floats, substeps <= max_step_s. At LEO step sizes its
              truncation error is below round-off (one Kepler orbit closes to ~1e-7 m, see
              tests) and a 1-s step costs ~20 us, ~15x less than a solve_ivp call
              (benchmarks/bench_plant.py). EI is located by a safeguarded Newton iteration
              on the length of one RK step from the start of the substep that crossed.
  'solve_ivp' scipy solve_ivp DOP853, rtol 1e-11, atol 1e-4 m / 1e-7 m/s, terminal event
              (reference / cross-check).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as _dop

from deorbit_guidance.constants import EI_ALTITUDE_M, MU_WGS84_M3PS2, R_REF_M, VEHICLES, Vehicle

from .gravity import acceleration_function

INTEGRATORS = ("fixed", "solve_ivp")
DIRECTION_UNIT_TOL = 1e-6
RTOL = 1e-11
ATOL = np.array([1e-4, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7])   # m, m/s

# DOP853 tableau (12 stages, 8th-order solution), as sparse (index, coefficient) lists.
# (scipy's private module, pinned scipy==1.17.1; the tests catch a change in it.)
_N_STAGES = _dop.N_STAGES
_C = [float(c) for c in _dop.C[:_N_STAGES]]
_A = [[(i, float(_dop.A[s, i])) for i in range(s) if _dop.A[s, i] != 0.0]
      for s in range(_N_STAGES)]
_B = [(i, float(_dop.B[i])) for i in range(_N_STAGES) if _dop.B[i] != 0.0]


@dataclass(frozen=True, eq=False)
class PlantState:
    """Snapshot of the vehicle: time (s), ECI position (m), velocity (m/s), mass (kg).

    eq=False: field-wise == on numpy arrays would be ambiguous; compare fields explicitly.
    """
    t_s: float
    r_m: np.ndarray
    v_mps: np.ndarray
    mass_kg: float


@dataclass(frozen=True, eq=False)
class StepResult:
    """Outcome of one advance(): EI reached (now or before), state at the end of the step.

    propellant_depleted is sticky (the tank is empty); burn_time_s is this step's
    engine-on time; ei_reached means the plant stopped at EI and `state` is the EI state.
    """
    ei_reached: bool
    propellant_depleted: bool
    burn_time_s: float
    state: PlantState


def _rk8_step(acc, tau0, y, h):
    """One DOP853 step of length h from y = [x, y, z, vx, vy, vz] at segment time tau0."""
    ks = []
    for s in range(_N_STAGES):
        y0, y1, y2, y3, y4, y5 = y
        for i, a in _A[s]:
            k = ks[i]
            ha = h * a
            y0 += ha * k[0]
            y1 += ha * k[1]
            y2 += ha * k[2]
            y3 += ha * k[3]
            y4 += ha * k[4]
            y5 += ha * k[5]
        ax, ay, az = acc(tau0 + _C[s] * h, y0, y1, y2)
        ks.append((y3, y4, y5, ax, ay, az))
    y0, y1, y2, y3, y4, y5 = y
    for i, b in _B:
        k = ks[i]
        hb = h * b
        y0 += hb * k[0]
        y1 += hb * k[1]
        y2 += hb * k[2]
        y3 += hb * k[3]
        y4 += hb * k[4]
        y5 += hb * k[5]
    return (y0, y1, y2, y3, y4, y5)


def _finite_vector(name, value):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3-vector of floats, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _finite_scalar(name, value):
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a float, got {value!r}") from None
    if not math.isfinite(val):
        raise ValueError(f"{name} must be finite, got {val}")
    return val


class Plant:
    """Point-mass vehicle propagated in ECI until the entry interface.

    State: t_s, r_m, v_mps, mass_kg. Engine: vehicle.thrust_n, vehicle.mass_flow_kgps,
    cut off at vehicle.dry_mass_kg. Gravity: `gravity_model` in sim_node.gravity with
    `mu_m3ps2`. EI radius defaults to R_REF_M + EI_ALTITUDE_M. Once EI is reached the
    plant is `done`, `ei_state` holds the EI state and further advance() calls are no-ops.
    The event is a sign change of |r| - R_EI from + to - over a substep (<= max_step_s):
    a state that starts at or below EI, or a graze that dips under and back out within
    one substep, is not an event.
    """

    def __init__(self, r_m, v_mps, *, t_s: float = 0.0, mass_kg: float | None = None,
                 vehicle: Vehicle = VEHICLES["shuttle-oms"], gravity_model: str = "kepler",
                 mu_m3ps2: float = MU_WGS84_M3PS2,
                 ei_radius_m: float = R_REF_M + EI_ALTITUDE_M,
                 integrator: str = "fixed", max_step_s: float = 20.0):
        r = _finite_vector("r_m", r_m)
        v = _finite_vector("v_mps", v_mps)
        self._t = _finite_scalar("t_s", t_s)
        self._y = (*(float(c) for c in r), *(float(c) for c in v))
        self.thrust_n = _finite_scalar("vehicle.thrust_n", vehicle.thrust_n)
        self.mass_flow_kgps = _finite_scalar("vehicle.mass_flow_kgps", vehicle.mass_flow_kgps)
        self.dry_mass_kg = _finite_scalar("vehicle.dry_mass_kg", vehicle.dry_mass_kg)
        m = _finite_scalar("mass_kg", vehicle.mass_kg if mass_kg is None else mass_kg)
        if self.thrust_n < 0.0 or self.mass_flow_kgps < 0.0:
            raise ValueError(f"thrust_n and mass_flow_kgps must be >= 0, got "
                             f"{self.thrust_n}, {self.mass_flow_kgps}")
        if not self.dry_mass_kg > 0.0:
            raise ValueError(f"vehicle.dry_mass_kg must be > 0 (the engine cuts off there), "
                             f"got {self.dry_mass_kg}")
        if m < self.dry_mass_kg:
            raise ValueError(f"mass_kg {m} is below the dry mass {self.dry_mass_kg}")
        self._m = m
        self.initial_mass_kg = m
        self.gravity_model = gravity_model
        self._grav = acceleration_function(gravity_model)
        self.mu_m3ps2 = _finite_scalar("mu_m3ps2", mu_m3ps2)
        if not self.mu_m3ps2 > 0.0:
            raise ValueError(f"mu_m3ps2 must be > 0, got {self.mu_m3ps2}")
        self.ei_radius_m = _finite_scalar("ei_radius_m", ei_radius_m)
        if integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; choose one of "
                             f"{', '.join(INTEGRATORS)}")
        self.integrator = integrator
        self.max_step_s = _finite_scalar("max_step_s", max_step_s)
        if not self.max_step_s > 0.0:
            raise ValueError(f"max_step_s must be > 0, got {self.max_step_s}")
        self.done = False
        self.ei_state: PlantState | None = None
        self.total_burn_time_s = 0.0
        self.last_cutoff_s = None              # end of the last burning segment (usable-EI check)
        self.min_radius_m = math.sqrt(sum(c * c for c in self._y[:3]))   # lowest |r| at segment ends
        self.propellant_depleted = self._m <= self.dry_mass_kg and self.mass_flow_kgps > 0.0
        self.depletion_time_s: float | None = self._t if self.propellant_depleted else None

    # --- state access -----------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t

    @property
    def r_m(self) -> np.ndarray:
        return np.array(self._y[:3])

    @property
    def v_mps(self) -> np.ndarray:
        return np.array(self._y[3:])

    @property
    def mass_kg(self) -> float:
        return self._m

    @property
    def propellant_used_kg(self) -> float:
        return self.initial_mass_kg - self._m

    @property
    def state(self) -> PlantState:
        return PlantState(self._t, self.r_m, self.v_mps, self._m)

    def _result(self, burn_s):
        return StepResult(self.done, self.propellant_depleted, burn_s, self.state)

    # --- stepping ---------------------------------------------------------------------
    def advance(self, dt_s: float, engine_on: bool, direction=None,
                switch_after_s: float = -1.0) -> StepResult:
        """Integrate dt_s with the engine command and unit ECI thrust direction held.

        If 0 <= switch_after_s < dt_s the engine toggles at that time into the step (the
        step is integrated in two segments). Burning stops exactly at the dry mass. If |r|
        falls through the EI radius inside the step, the plant stops there and is done.
        `direction` may be None only when the engine is off for the whole step.
        """
        dt = _finite_scalar("dt_s", dt_s)
        if dt < 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt}")
        sw = _finite_scalar("switch_after_s", switch_after_s)
        on = bool(engine_on)
        segments = [(sw, on), (dt - sw, not on)] if 0.0 <= sw < dt else [(dt, on)]
        burns = any(o and d > 0.0 for d, o in segments)
        d_unit = None
        if direction is not None or burns:
            if direction is None:
                raise ValueError("direction is required when the engine is on in this step")
            d = _finite_vector("direction", direction)
            norm = math.sqrt(float(d @ d))
            if abs(norm - 1.0) > DIRECTION_UNIT_TOL:
                raise ValueError(f"direction must be a unit vector (| |d| - 1 | <= "
                                 f"{DIRECTION_UNIT_TOL:g}), got |d| = {norm!r}")
            d_unit = (float(d[0]) / norm, float(d[1]) / norm, float(d[2]) / norm)
        if self.done:
            return self._result(0.0)

        burn_s = 0.0
        for dur, seg_on in segments:
            if dur <= 0.0:
                continue
            if seg_on and self.mass_flow_kgps > 0.0:
                t_avail = (self._m - self.dry_mass_kg) / self.mass_flow_kgps
                if t_avail <= 0.0:
                    self._mark_depleted()
                    seg_on = False
                elif dur >= t_avail:
                    # burn to exactly dry mass, coast the rest of the segment
                    elapsed, hit = self._segment(t_avail, True, d_unit)
                    burn_s += elapsed
                    if hit:
                        break
                    self._m = self.dry_mass_kg
                    self._mark_depleted()
                    dur -= t_avail
                    seg_on = False
                    if dur <= 0.0:
                        continue
            elapsed, hit = self._segment(dur, seg_on, d_unit)
            if seg_on:
                burn_s += elapsed
            if hit:
                break
        self.total_burn_time_s += burn_s
        return self._result(burn_s)

    def _mark_depleted(self):
        if not self.propellant_depleted:
            self.propellant_depleted = True
            self.depletion_time_s = self._t

    def _segment(self, dur, on, d_unit):
        """Integrate one constant-command segment; returns (time integrated, EI hit)."""
        grav, mu = self._grav, self.mu_m3ps2
        m0 = self._m
        mdot = self.mass_flow_kgps if on else 0.0
        if on and self.thrust_n > 0.0:
            thrust = self.thrust_n
            dx, dy, dz = d_unit

            def acc(tau, x, y, z):
                gx, gy, gz = grav(x, y, z, mu)
                f = thrust / (m0 - mdot * tau)
                return gx + f * dx, gy + f * dy, gz + f * dz
        else:
            def acc(tau, x, y, z):
                return grav(x, y, z, mu)

        if self.integrator == "fixed":
            tau_end, y_end, hit = self._integrate_fixed(acc, dur)
        else:
            tau_end, y_end, hit = self._integrate_scipy(acc, dur)
        self._y = y_end
        self._t += tau_end
        self._m = m0 - mdot * tau_end
        if on and self.thrust_n > 0.0 and tau_end > 0.0:
            self.last_cutoff_s = self._t
        if not hit:     # (the EI crossing itself is not "before EI")
            self.min_radius_m = min(self.min_radius_m, math.sqrt(y_end[0] ** 2 + y_end[1] ** 2 + y_end[2] ** 2))
        if hit:
            self.done = True
            self.ei_state = self.state
        return tau_end, hit

    def _g(self, y):
        return math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - self.ei_radius_m

    def _integrate_fixed(self, acc, dur):
        n = max(1, math.ceil(dur / self.max_step_s))
        h = dur / n
        y = self._y
        g_a = self._g(y)
        for k in range(n):
            tau_a = k * h
            h_k = dur - tau_a if k == n - 1 else h
            y_b = _rk8_step(acc, tau_a, y, h_k)
            g_b = self._g(y_b)
            if g_a > 0.0 and g_b <= 0.0:
                tau, y_ev = self._locate_ei(acc, tau_a, y, h_k, g_a, y_b, g_b)
                return tau_a + tau, y_ev, True
            y, g_a = y_b, g_b
        return dur, y, False

    def _locate_ei(self, acc, tau_a, y_a, h, g_a, y_b, g_b):
        """Step length tau in (0, h] of one RK step from y_a that lands on |r| = EI radius."""
        if g_b == 0.0:
            return h, y_b
        lo, hi = 0.0, h
        tau = h * g_a / (g_a - g_b)
        y = y_b
        for _ in range(60):
            y = _rk8_step(acc, tau_a, y_a, tau)
            g = self._g(y)
            if abs(g) < 1e-7:
                break
            if g > 0.0:
                lo = tau
            else:
                hi = tau
            r = g + self.ei_radius_m
            rdot = (y[0] * y[3] + y[1] * y[4] + y[2] * y[5]) / r
            tau_n = tau - g / rdot if rdot != 0.0 else 0.5 * (lo + hi)
            if not lo < tau_n < hi:
                tau_n = 0.5 * (lo + hi)
            if hi - lo < 1e-12:
                break
            tau = tau_n
        return tau, y

    def _integrate_scipy(self, acc, dur):
        def rhs(tau, y):
            ax, ay, az = acc(tau, y[0], y[1], y[2])
            return np.array([y[3], y[4], y[5], ax, ay, az])

        def ei_event(tau, y):
            return math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - self.ei_radius_m
        ei_event.terminal = True
        ei_event.direction = -1

        events = ei_event if self._g(self._y) > 0.0 else None
        sol = solve_ivp(rhs, (0.0, dur), np.array(self._y), method="DOP853",
                        rtol=RTOL, atol=ATOL, events=events)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        if sol.status == 1:
            return float(sol.t_events[0][0]), tuple(float(c) for c in sol.y_events[0][0]), True
        return dur, tuple(float(c) for c in sol.y[:, -1]), False

"""Engine and timing errors of the plant: a Plant whose engine is not the one the guidance assumes.

    plant = DispersedPlant(r, v, errors=EngineErrors.from_draws(draws), vehicle=..., ...)

What differs from `Plant` (same `advance(dt_s, engine_on, direction, switch_after_s)` contract):
  - thrust   T = thrust_scale * vehicle.thrust_n;  mass flow  mdot = mass_flow_scale * vehicle's
    (so Isp = Isp_0 * thrust_scale / mass_flow_scale);
  - pointing the thrust is off the commanded direction by a fixed pitch (in the plane of r and d)
    and yaw (about r x d) angle: d' = unit(d + tan(pitch) p + tan(yaw) y), p = y x d,
    y = unit(r x d) - a misalignment fixed to the vehicle's thrust frame;
  - ignition the engine lights `ignition_delay_s` after each commanded ignition (the delay can
    run into the next step); a cutoff commanded before it lights cancels it;
  - cutoff   each commanded cutoff of a lit engine adds a tail-off impulse `tailoff_impulse_ns`
    (N s) along d', applied at the cutoff instant, with its propellant I / (Isp g0);
  - mass     the initial mass is the vehicle's plus `initial_mass_delta_kg` (given by the caller).
A step is flown as the pieces of constant actual engine state, each with Plant.advance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from deorbit_guidance.constants import G0_STD_MPS2

from .plant import Plant, StepResult


@dataclass(frozen=True)
class EngineErrors:
    thrust_scale: float = 1.0
    mass_flow_scale: float = 1.0
    pointing_pitch_deg: float = 0.0
    pointing_yaw_deg: float = 0.0
    ignition_delay_s: float = 0.0
    tailoff_impulse_ns: float = 0.0

    @classmethod
    def from_draws(cls, draws: dict) -> EngineErrors:
        return cls(**{k: float(draws[f"engine.{k}"]) for k in (
            "thrust_scale", "mass_flow_scale", "pointing_pitch_deg", "pointing_yaw_deg",
            "ignition_delay_s", "tailoff_impulse_ns")})

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"engine error {name} must be finite")
        if self.thrust_scale <= 0 or self.mass_flow_scale <= 0:
            raise ValueError("thrust_scale and mass_flow_scale must be > 0")
        if self.ignition_delay_s < 0 or self.tailoff_impulse_ns < 0:
            raise ValueError("ignition_delay_s and tailoff_impulse_ns must be >= 0")


def _unit(x):
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return (x[0] / n, x[1] / n, x[2] / n)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class DispersedPlant(Plant):
    """Plant with EngineErrors (see the module doc)."""

    def __init__(self, r_m, v_mps, *, errors: EngineErrors, **kwargs):
        super().__init__(r_m, v_mps, **kwargs)
        self.errors = errors
        self.thrust_n *= errors.thrust_scale
        self.mass_flow_kgps *= errors.mass_flow_scale
        self._tan_p = math.tan(math.radians(errors.pointing_pitch_deg))
        self._tan_y = math.tan(math.radians(errors.pointing_yaw_deg))
        self._cmd_on = False                 # commanded engine state at the end of the last step
        self._light_at: float | None = None  # absolute time the commanded ignition lights
        self._lit = False                    # actual engine state
        self.tailoff_impulses = 0
        self._d_last = None                  # the last actual thrust direction (for the tail-off)

    def actual_direction(self, d):
        """The thrust direction the engine gives for commanded unit direction d (ECI)."""
        if self._tan_p == 0.0 and self._tan_y == 0.0:
            return tuple(float(c) for c in d)
        d = _unit(tuple(float(c) for c in d))
        r = tuple(self._y[:3])
        y = _cross(r, d)
        if math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2) < 1e-9 * math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2):
            y = _cross((0.0, 0.0, 1.0), d)           # thrust along r: any perpendicular will do
        y = _unit(y)
        p = _cross(y, d)
        return _unit(tuple(d[i] + self._tan_p * p[i] + self._tan_y * y[i] for i in range(3)))

    def _pieces(self, dt, on, sw):
        """[(duration, lit, cutoff_at_end)] of actual engine state over the step."""
        t0 = self._t
        cmd = [(0.0, sw, on), (sw, dt, not on)] if 0.0 <= sw < dt else [(0.0, dt, on)]
        events = []                          # (time from t0, new lit state)
        for a, b, c in cmd:
            if c and not self._cmd_on:
                self._light_at = t0 + a + self.errors.ignition_delay_s
            elif not c and self._cmd_on:
                self._light_at = None
                events.append((a, False))
            self._cmd_on = c
            if c and self._light_at is not None and self._light_at - t0 < b:
                events.append((max(a, self._light_at - t0), True))
                self._light_at = None
        events.sort(key=lambda e: e[0])
        pieces, t, lit = [], 0.0, self._lit
        for te, state in events:
            if te > t:
                pieces.append([te - t, lit, False])
                t = te
            if lit and not state and pieces:
                pieces[-1][2] = True
            elif lit and not state:
                pieces.append([0.0, True, True])
            lit = state
        pieces.append([dt - t, lit, False])
        self._lit = lit
        return pieces

    def advance(self, dt_s: float, engine_on: bool, direction=None,
                switch_after_s: float = -1.0) -> StepResult:
        dt, sw = float(dt_s), float(switch_after_s)
        if not (math.isfinite(dt) and dt >= 0.0 and math.isfinite(sw)):
            return super().advance(dt_s, engine_on, direction, switch_after_s)   # its errors
        if direction is None and (engine_on or 0.0 <= sw < dt or self._lit or self._light_at is not None):
            return super().advance(dt_s, engine_on, direction, switch_after_s)
        if self.done:
            return self._result(0.0)
        d_act = None if direction is None else self.actual_direction(direction)
        if d_act is not None:
            self._d_last = d_act
        burn = 0.0
        res = self._result(0.0)
        for dur, lit, cutoff in self._pieces(dt, bool(engine_on), sw):
            if dur > 0.0:
                res = super().advance(dur, lit, d_act, -1.0)
                burn += res.burn_time_s
                if self.done:
                    break
            if cutoff and not self.done:
                self._tailoff(self._d_last)
        return StepResult(self.done, self.propellant_depleted, burn, self.state)

    def _tailoff(self, d):
        """The cutoff impulse: Δv = I/m along d, its propellant I/(Isp g0), not below dry mass."""
        imp = self.errors.tailoff_impulse_ns
        if imp <= 0.0 or d is None or self._m <= self.dry_mass_kg or self.thrust_n <= 0.0:
            return
        isp_g0 = self.thrust_n / self.mass_flow_kgps if self.mass_flow_kgps > 0 else G0_STD_MPS2 * 1e9
        dm = min(imp / isp_g0, self._m - self.dry_mass_kg)
        imp = dm * isp_g0
        m_mid = self._m - 0.5 * dm
        dv = imp / m_mid
        y = list(self._y)
        for i in range(3):
            y[3 + i] += dv * d[i]
        self._y = tuple(y)
        self._m -= dm
        self.tailoff_impulses += 1

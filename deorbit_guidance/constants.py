"""Physical constants, vehicles, landing sites, EI targets and conventions profiles.

This is the one place that defines them (SI units throughout). Everything that is a
choice rather than physics (Earth orientation at t = 0, how crossrange is measured,
the targeting functions) is configuration held in small frozen dataclasses, so that
the `thesis` profile can reproduce Baldwin (2010) and the default stays standard.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

# --- Earth -----------------------------------------------------------------------------
MU_WGS84_M3PS2 = 3.986004418e14       # WGS-84 / EGM-96 GM
MU_THESIS_M3PS2 = 3.986012e14          # recovered from the thesis manual coasts
R_REF_M = 6378.0e3                     # thesis reference radius R0 = R_E (cases, CR in km)
R_EQ_J2_M = 6378.137e3                 # equatorial radius that goes with the zonal terms
J2 = 1.08262668e-3                     # EGM-96 normalised -> unnormalised zonal coefficients
J3 = -2.53265649e-6
J4 = -1.61962159e-6
OMEGA_EARTH_RADPS = 7.2921159e-5       # thesis Sec. 3.4
G0_STD_MPS2 = 9.80665                  # standard gravity (rocket equation, thesis convention)
FT_M = 0.3048

EI_ALTITUDE_M = 120.0e3


@dataclass(frozen=True)
class Vehicle:
    """Propulsion and mass of one vehicle; ṁ is used for mass depletion, Isp·g0 for ΔV."""
    name: str
    thrust_n: float
    mass_flow_kgps: float
    mass_kg: float
    isp_s: float
    dry_mass_kg: float = 0.0

    @property
    def exhaust_velocity_mps(self) -> float:
        """v* = Isp·g0, used only for reported ΔV (thesis eq. 2.22)."""
        return self.isp_s * G0_STD_MPS2

    def delta_v_mps(self, m_start_kg: float, m_end_kg: float) -> float:
        return self.exhaust_velocity_mps * math.log(m_start_kg / m_end_kg)


VEHICLES = {
    # Thesis Sec. 3.5: two OMS engines. T, ṁ and Isp are mutually inconsistent (17.02 vs
    # 17.39 kg/s); the thesis tables follow ṁ = 17.02 kg/s and v* = 313 s·g0.
    "shuttle-oms": Vehicle("shuttle-oms", 53378.6, 17.02, 95254.38, 313.0, dry_mass_kg=50000.0),
}


@dataclass(frozen=True)
class Site:
    name: str
    lat_deg: float
    lon_deg: float           # east-positive geodetic longitude (spherical Earth)


SITES = {"ksc": Site("ksc", 28.615, -80.694)}


@dataclass(frozen=True)
class TargetingFunctions:
    """Shuttle EI targeting functions γ*(Θ), V*(Θ) (thesis 3.100-3.103), saturated.

    Linear between theta_lo_rad and theta_hi_rad, constant outside. `smooth_rad` > 0
    replaces each kink by a quadratic blend of that half-width (documented in
    docs/targets.md), which keeps the Newton iteration smooth.
    """
    gamma_slope_deg_per_rad: float = 2.65
    gamma_offset_deg: float = -4.5152
    speed_slope_ftps_per_rad: float = 226.8
    speed_offset_ftps: float = 25551.0
    theta_lo_rad: float = 1.1
    theta_hi_rad: float = 1.4
    smooth_rad: float = 0.0

    def _sat(self, theta: float):
        """Saturated (or smoothly blended) Θ and dΘ_eff/dΘ."""
        lo, hi, w = self.theta_lo_rad, self.theta_hi_rad, self.smooth_rad
        if w <= 0.0:
            if theta < lo:
                return lo, 0.0
            if theta > hi:
                return hi, 0.0
            return theta, 1.0
        if theta <= lo - w:
            return lo, 0.0
        if theta < lo + w:
            s = (theta - (lo - w)) / (2 * w)
            return lo + w * s * s, s
        if theta <= hi - w:
            return theta, 1.0
        if theta < hi + w:
            s = ((hi + w) - theta) / (2 * w)
            return hi - w * s * s, s
        return hi, 0.0

    def evaluate(self, theta_rad: float):
        """(γ* rad, dγ*/dΘ, V* m/s, dV*/dΘ) at range angle Θ."""
        th, d = self._sat(theta_rad)
        g_deg = self.gamma_slope_deg_per_rad * th + self.gamma_offset_deg
        v_ftps = self.speed_slope_ftps_per_rad * th + self.speed_offset_ftps
        return (math.radians(g_deg), math.radians(self.gamma_slope_deg_per_rad) * d,
                v_ftps * FT_M, self.speed_slope_ftps_per_rad * FT_M * d)

    def speed_for_fpa_mps(self, fpa_deg: float) -> float:
        """Θ eliminated between γ* and V* (thesis 3.104 with the corrected constant)."""
        theta = (fpa_deg - self.gamma_offset_deg) / self.gamma_slope_deg_per_rad
        return (self.speed_slope_ftps_per_rad * theta + self.speed_offset_ftps) * FT_M


SHUTTLE_TARGETING = TargetingFunctions()


@dataclass(frozen=True)
class Profile:
    """Conventions that the thesis leaves unstated (see docs/conventions.md).

    earth_angle_deg: Greenwich sidereal angle at t = 0 (east-positive).
    crossrange: 'plane' = site's angular distance from the orbit plane at EI (standard);
                'target' = angle between the site at t_EI and the targeted intersection
                point (how the thesis tabulates "CR at EI").
    """
    name: str
    mu_m3ps2: float
    earth_angle_deg: float
    crossrange: str = "plane"
    r_ref_m: float = R_REF_M
    omega_earth_radps: float = OMEGA_EARTH_RADPS


PROFILES = {
    "standard": Profile("standard", MU_WGS84_M3PS2, 0.0, "plane"),
    "thesis": Profile("thesis", MU_THESIS_M3PS2, 351.06, "target"),
}


@dataclass(frozen=True)
class GuidanceLimits:
    """Outer-loop and validity limits (thesis Sec. 3.4; numeric bounds are ours)."""
    crossrange_tol_m: float = 1000.0e3
    burn_time_min_s: float = 1.0
    burn_time_max_s: float = 3000.0
    search_step_s: float = 5.0
    min_altitude_margin_m: float = 0.0       # no pass below EI radius before EI
    # states the vehicle can be in (interfaces.check_state): apoapsis altitude at most this
    max_apoapsis_altitude_m: float = 5000.0e3
    # compute budgets (deorbit_guidance.budget): wall-clock seconds and iterations (Jacobian
    # evaluations) of the first plan (outer loop) and of each 1 Hz re-solve
    first_plan_wall_s: float = 300.0
    first_plan_max_iterations: float = 100_000.0
    resolve_wall_s: float = 30.0
    resolve_max_iterations: float = 5_000.0


@dataclass(frozen=True)
class EIConstraints:
    """Operational constraints on the EI a plan delivers (docs/usable_ei.md): what an entry
    vehicle can fly, beyond the thesis's terminal conditions.

    ei_range_min_rad / ei_range_max_rad: window for the range angle Θ_EI from EI to the
        targeted point (default the targeting functions' domain, thesis 3.100-3.103:
        Θ ∈ [1.1, 1.4] rad, 7,016-8,929 km); [0, π] switches it off.
    min_final_coast_s: least coast from the last cutoff to EI (engine off and entry
        attitude well before EI; Shuttle: about 25-34 min). 0 switches it off and lets a
        plan end its last burn at EI.
    floor_altitude_m: no arc before EI passes below this altitude (default the EI altitude).
    """
    ei_range_min_rad: float = 1.1
    ei_range_max_rad: float = 1.4
    min_final_coast_s: float = 600.0
    floor_altitude_m: float = EI_ALTITUDE_M

    @property
    def window_active(self) -> bool:
        return self.ei_range_min_rad > 0.0 or self.ei_range_max_rad < math.pi

    def in_window(self, theta_rad: float, tol_rad: float = 0.0) -> bool:
        return self.ei_range_min_rad - tol_rad <= theta_rad <= self.ei_range_max_rad + tol_rad


# the thesis's own problem: no range window, no minimum coast (its tables stay reproducible);
# the floor is the EI altitude in both (the thesis's "no pass below EI before EI")
EI_CONSTRAINTS_OFF = EIConstraints(0.0, math.pi, 0.0, EI_ALTITUDE_M)
PROFILE_EI_CONSTRAINTS = {"standard": EIConstraints(), "thesis": EI_CONSTRAINTS_OFF}


def with_overrides(obj, **kw):
    """dataclasses.replace that ignores None values (CLI/ROS parameter plumbing)."""
    return replace(obj, **{k: v for k, v in kw.items() if v is not None})


@dataclass(frozen=True)
class ParamSpec:
    """One parameter, declared once (ROS-free): the config round trip, the node's declaration
    (nodes.params.descriptor), config/*.yaml and the tables of docs/interfaces.md come from it.

    `low`/`high` bound a number inclusively (as rclpy checks a range); `choices` list the
    allowed texts; `choices_text` describes allowed texts that a list cannot (patterns).
    """
    name: str
    default: bool | int | float | str | tuple
    unit: str
    description: str
    choices: tuple[str, ...] = ()
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices_text: str = ""

    @property
    def kind(self) -> type:
        """The parameter's type as rclpy declares it (a tuple default: a list parameter)."""
        return list if isinstance(self.default, tuple) else type(self.default)

    def problem(self, value) -> str | None:
        """Why `value` is outside the declared range or choices, or None (types are the
        caller's: rclpy types node parameters, from_params converts)."""
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
        if self.low is not None and self.high is not None and isinstance(value, (int, float)) \
                and not isinstance(value, bool) and not self.low <= value <= self.high:
            return f"{self.name} must be in [{self.low:g}, {self.high:g}] {self.unit}, got {value!r}".replace("  ", " ")
        return None

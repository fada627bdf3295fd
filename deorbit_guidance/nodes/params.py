"""The guidance node's parameter descriptors: ranges, choices and descriptions (rclpy).

The flat GuidanceConfig keys get a ParameterDescriptor each (ranges inclusive, as rclpy
checks them; the finer consistency checks are GuidanceConfig.from_params'); the node's own
switches (`adapters.*`, deorbit_guidance.nodes.adapters) are listed here too.
"""
from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

from deorbit_guidance.config import GRAVITY_CHOICES, MODE_CHOICES, OPPORTUNITY_CHOICES, SEQUENCE_CHOICES
from deorbit_guidance.targets import SET_NAMES

CROSSRANGE_CHOICES = ("plane", "target")   # profile.crossrange (checked by GuidanceConfig)

_BIG = 1e9
# standard-message views (deorbit_guidance.nodes.adapters), off by default
ADAPTER_SWITCHES = {
    "adapters.odometry_in": "accept nav_msgs/Odometry (ECI) on deorbit/odometry as the state",
    "adapters.thrust_vector_out": "publish the thrust [N, ECI] as geometry_msgs/Vector3Stamped",
    "adapters.plan_path": "publish the predicted trajectory to EI as nav_msgs/Path (latched)",
    "adapters.diagnostics": "publish diagnostic_msgs/DiagnosticArray on /diagnostics",
}
# name -> (low, high, description); ranges are inclusive (rclpy), finer checks in from_params
_RANGES = {
    "vehicle.thrust_n": (1e-6, _BIG, "engine thrust [N]"),
    "vehicle.mass_flow_kgps": (1e-9, 1e6, "engine mass flow [kg/s]"),
    "vehicle.mass_kg": (1e-6, _BIG, "nominal initial mass [kg]"),
    "vehicle.isp_s": (1e-6, 1e5, "specific impulse [s] (reported delta-V only)"),
    "vehicle.dry_mass_kg": (0.0, _BIG, "dry mass [kg]: burning stops there"),
    "site.lat_deg": (-90.0, 90.0, "landing site geodetic latitude [deg]"),
    "site.lon_deg": (-180.0, 360.0, "landing site east longitude [deg]"),
    "profile.mu_m3ps2": (1e13, 1e15, "gravitational parameter [m^3/s^2]"),
    "profile.earth_angle_deg": (-360.0, 360.0, "Greenwich sidereal angle at t=0 [deg]"),
    "targets.ei_altitude_m": (1.0, 1e6, "EI altitude above R_ref [m]"),
    "targets.speed_mps": (1000.0, 12000.0, "set5: EI inertial speed [m/s]"),
    "targets.fpa_deg": (-90.0, 90.0, "set5: EI flight-path angle [deg]"),
    "targets.range_angle_rad": (0.0, 2 * math.pi, "set2/set4: EI range angle [rad]"),
    "limits.crossrange_tol_m": (1e-3, 1e8, "acceptable crossrange at EI [m]"),
    "limits.burn_time_min_s": (1e-6, 1e5, "shortest admissible burn [s]"),
    "limits.burn_time_max_s": (1e-6, 1e5, "longest admissible burn [s]"),
    "limits.search_step_s": (1e-3, 1e5, "manual-coast search step [s]"),
    "ei_constraints.ei_range_min_rad": (0.0, math.pi, "EI range window, lower bound [rad]"),
    "ei_constraints.ei_range_max_rad": (0.0, math.pi, "EI range window, upper bound [rad]"),
    "ei_constraints.min_final_coast_s": (0.0, 1e5, "engine off at least this long before EI [s]"),
    "ei_constraints.floor_altitude_m": (0.0, 1e6, "no arc below this altitude before EI [m]"),
}
_CHOICES = {
    "guidance.sequence": SEQUENCE_CHOICES,
    "guidance.gravity": GRAVITY_CHOICES,
    "guidance.mode": MODE_CHOICES,
    "targets.set": SET_NAMES,
    "profile.crossrange": CROSSRANGE_CHOICES,
}


_TEXT = {"guidance.opportunity": f"which pass over the site (planning/opportunities.py): {OPPORTUNITY_CHOICES}"}


def descriptor(name: str, value) -> ParameterDescriptor:
    d = ParameterDescriptor(description=_TEXT.get(name, name))
    if name in _RANGES:
        lo, hi, text = _RANGES[name]
        d.description = text
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif name in _CHOICES:
        d.description = f"one of {', '.join(_CHOICES[name])}"
    return d

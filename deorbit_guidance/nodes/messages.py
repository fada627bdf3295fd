"""Guidance-node messages built from the core's values (kept out of the node class)."""
from __future__ import annotations

from deorbit_msgs.msg import GuidanceStatus, GuidanceTarget

from deorbit_guidance.interfaces import FRAME_ID


def target_message(cfg, target_unit, sequence: str, stamp, plan_id: int) -> GuidanceTarget:
    """The latched GuidanceTarget: the fixed target point, the flown sequence and the geometry
    (site, Earth angle, radii, mu, crossrange mode) a plant needs for an exact EI report."""
    m = GuidanceTarget()
    m.header.stamp = stamp
    m.header.frame_id = FRAME_ID
    m.target_unit_eci.x, m.target_unit_eci.y, m.target_unit_eci.z = (float(c) for c in target_unit)
    m.sequence = sequence
    m.targets = cfg.targets.name
    m.site_name = cfg.site.name
    m.site_lat_deg, m.site_lon_deg = float(cfg.site.lat_deg), float(cfg.site.lon_deg)
    m.earth_angle_deg = float(cfg.profile.earth_angle_deg)
    m.omega_earth_radps = float(cfg.profile.omega_earth_radps)
    m.r_ref_m = float(cfg.profile.r_ref_m)
    m.ei_altitude_m = float(cfg.targets.ei_altitude_m)
    m.mu_m3ps2 = float(cfg.profile.mu_m3ps2)
    m.crossrange = cfg.profile.crossrange
    m.profile = cfg.profile.name
    m.plan_id = int(plan_id) & 0xFFFFFFFF
    return m


def blank_status(header_stamp, state_stamp, sequence: str, targets: str) -> GuidanceStatus:
    """A GuidanceStatus with every EI and to-go field NaN (an answer without a plan)."""
    s = GuidanceStatus()
    s.header.stamp = header_stamp
    s.header.frame_id = FRAME_ID
    s.state_stamp = state_stamp
    s.sequence = sequence
    s.targets = targets
    nan = float("nan")
    s.ei_time_s = s.ei_altitude_m = s.ei_speed_mps = s.ei_fpa_deg = nan
    s.ei_range_angle_rad = s.ei_crossrange_km = nan
    s.propellant_to_go_kg = s.burn_time_to_go_s = nan
    return s

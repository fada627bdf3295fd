#!/usr/bin/env python3
"""A third-party plant for the deorbit guidance, written only from docs/interfaces.md.

It imports numpy, scipy, rclpy and the interface messages (deorbit_msgs, std ROS messages);
nothing of the project's code (no sim_node, no deorbit_guidance). It flies one vehicle in
lockstep with the guidance node over DDS:

  1. publish VehicleState at t_k (stamp = seconds from the epoch where the Greenwich angle is
     the guidance's profile.earth_angle_deg: here t = 0 at the start), frame "eci";
  2. wait for the ThrustCommand whose state_stamp equals t_k (or a timeout: hold the last
     valid command, extrapolated);
  3. integrate [t_k, t_k + 1 s] with the thrust fixed in ECI, toggling at switch_after_s,
     point mass + optional J2, mass flow while firing, stopping exactly at EI
     (|r| = 6,378,000 m + 120,000 m);
  4. at EI publish EntryInterfaceReport (latched), range angle and crossrange measured
     against the latched GuidanceTarget.

    python examples/third_party_plant.py --state x,y,z,vx,vy,vz [--j2] [--json]

Prints the EI report as JSON (--json; with the final state `position_m`, `velocity_mps` and the
last engine cutoff `last_cutoff_s`) and exits 0 when EI was reached.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
import rclpy
from deorbit_msgs.msg import EntryInterfaceReport, GuidanceTarget, ThrustCommand, VehicleState
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.integrate import solve_ivp

# --- from docs/interfaces.md -----------------------------------------------------------------
R_REF_M = 6378000.0                 # reference radius of EI and altitudes
EI_ALTITUDE_M = 120000.0
MU_M3PS2 = 3.986004418e14           # the standard profile
R_EQ_J2_M = 6378137.0               # the J2 term's own equatorial radius
J2 = 1.08262668e-3
OMEGA_EARTH_RADPS = 7.2921159e-5
THRUST_N, MASS_FLOW_KGPS, MASS_KG, DRY_MASS_KG = 53378.6, 17.02, 95254.38, 50000.0
STEP_S = 1.0                        # at most the commands' hold_s

STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def gravity(r, j2: bool):
    x, y, z = r
    rn2 = x * x + y * y + z * z
    rn = math.sqrt(rn2)
    a = -MU_M3PS2 / (rn2 * rn) * np.asarray(r)
    if j2:
        k = 1.5 * J2 * MU_M3PS2 * R_EQ_J2_M ** 2 / rn ** 5
        f = 5.0 * z * z / rn2
        a = a + k * np.array([x * (f - 1.0), y * (f - 1.0), z * (f - 3.0)])
    return a


class Vehicle:
    def __init__(self, r, v, mass_kg, j2):
        self.t, self.r, self.v, self.m = 0.0, np.array(r, float), np.array(v, float), mass_kg
        self.j2, self.done, self.burn_s, self.firing = j2, False, 0.0, False
        self.cutoff_t = None         # when the engine last stopped firing (None: it never fired)

    def _segment(self, dur, on, d):
        """Integrate dur seconds with the engine on/off; stop at EI. Returns False at EI."""
        if dur <= 0.0:
            return True
        on = on and self.m > DRY_MASS_KG
        if on:
            dur_fire = min(dur, (self.m - DRY_MASS_KG) / MASS_FLOW_KGPS)
            if dur_fire < dur:
                return self._segment(dur_fire, True, d) and self._segment(dur - dur_fire, False, d)
        m0 = self.m

        def rhs(tau, x):
            a = gravity(x[:3], self.j2)
            if on:
                a = a + THRUST_N / (m0 - MASS_FLOW_KGPS * tau) * d
            return np.r_[x[3:], a]

        def ei(tau, x):
            return np.linalg.norm(x[:3]) - (R_REF_M + EI_ALTITUDE_M)
        ei.terminal, ei.direction = True, -1
        sol = solve_ivp(rhs, (0.0, dur), np.r_[self.r, self.v], method="DOP853", rtol=1e-12,
                        atol=1e-6, events=ei)
        tau = float(sol.t[-1])
        self.r, self.v = sol.y[:3, -1].copy(), sol.y[3:, -1].copy()
        self.t += tau
        if on:
            self.m -= MASS_FLOW_KGPS * tau
            self.burn_s += tau
            self.cutoff_t = self.t   # (a burn that reaches EI: at EI)
        self.firing = on
        if sol.status == 1:
            self.done = True
            return False
        return True

    def step(self, on, d, switch_s):
        d = np.asarray(d, float)
        if 0.0 <= switch_s < STEP_S:
            self._segment(switch_s, on, d) and self._segment(STEP_S - switch_s, not on, d)
        else:
            self._segment(STEP_S, on, d)


def stamp(t):
    sec = math.floor(t)
    ns = int(round((t - sec) * 1e9))
    if ns >= 10**9:
        sec, ns = sec + 1, ns - 10**9
    return int(sec), ns


def site_eci(tgt: GuidanceTarget, t):
    lat = math.radians(tgt.site_lat_deg)
    lon = math.radians(tgt.site_lon_deg + tgt.earth_angle_deg) + tgt.omega_earth_radps * t
    return np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])


def angle(a, b):
    return math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))


def ei_geometry(veh: Vehicle, tgt: GuidanceTarget | None):
    """Range angle [rad] and crossrange [km] as docs/interfaces.md defines them."""
    if tgt is None:
        return float("nan"), float("nan")
    p = np.array([tgt.target_unit_eci.x, tgt.target_unit_eci.y, tgt.target_unit_eci.z])
    theta = angle(veh.r, p)
    s = site_eci(tgt, veh.t)
    if tgt.crossrange == "target":
        cr = angle(s, p)
    else:
        h = np.cross(veh.r, veh.v)
        cr = abs(math.asin(float(np.dot(s, h / np.linalg.norm(h)))))
    return theta, cr * tgt.r_ref_m / 1000.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--state", required=True, help="x,y,z,vx,vy,vz in ECI [m, m/s] at t = 0")
    ap.add_argument("--mass", type=float, default=MASS_KG)
    ap.add_argument("--j2", action="store_true", help="J2 gravity (default point mass)")
    ap.add_argument("--namespace", default="", help="vehicle namespace, e.g. /v1")
    ap.add_argument("--command-timeout-s", type=float, default=60.0)
    ap.add_argument("--startup-timeout-s", type=float, default=120.0)
    ap.add_argument("--max-time-s", type=float, default=86400.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    x = [float(c) for c in args.state.split(",")]
    if len(x) != 6 or not all(math.isfinite(c) for c in x):
        print("--state needs 6 finite numbers", file=sys.stderr)
        return 2
    ns = args.namespace.rstrip("/")
    rclpy.init()
    node = rclpy.create_node("third_party_plant", namespace=ns or None)
    veh = Vehicle(x[:3], x[3:], args.mass, args.j2)
    got = {}
    target = {}
    state_pub = node.create_publisher(VehicleState, "deorbit/vehicle_state", STATE_QOS)
    ei_pub = node.create_publisher(EntryInterfaceReport, "deorbit/entry_interface_report",
                                   LATCHED_QOS)
    node.create_subscription(ThrustCommand, "deorbit/thrust_command",
                             lambda m: got.setdefault((m.state_stamp.sec, m.state_stamp.nanosec), m),
                             STATE_QOS)
    node.create_subscription(GuidanceTarget, "deorbit/guidance_target",
                             lambda m: target.__setitem__("t", m), LATCHED_QOS)
    deadline = time.monotonic() + args.startup_timeout_s
    while (state_pub.get_subscription_count() < 1
           or node.count_publishers("deorbit/thrust_command") < 1):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline:
            print("no guidance node matched", file=sys.stderr)
            return 1
    held = None              # (engine_on, direction, switch_after_s, stamp_s) of the last valid
    timeouts = seq = 0
    while not veh.done and veh.t < args.max_time_s:
        key = stamp(veh.t)
        m = VehicleState()
        m.header.stamp.sec, m.header.stamp.nanosec = key
        m.header.frame_id = "eci"
        m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in veh.r)
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in veh.v)
        m.mass_kg = float(veh.m)
        m.engine_on = bool(veh.firing)
        m.thrust_n = THRUST_N if veh.firing else 0.0
        m.sequence, seq = seq, seq + 1
        state_pub.publish(m)
        wait = time.monotonic() + args.command_timeout_s
        while key not in got and time.monotonic() < wait:
            rclpy.spin_once(node, timeout_sec=0.05)
        c = got.pop(key, None)
        if c is not None:
            d = np.array([c.direction_eci.x, c.direction_eci.y, c.direction_eci.z])
            ok = (c.valid and c.header.frame_id == "eci"
                  and all(math.isfinite(v) for v in (*d, c.switch_after_s))
                  and abs(np.linalg.norm(d) - 1.0) <= 1e-6)
            if ok:
                held = (bool(c.engine_on), d, float(c.switch_after_s), veh.t)
        else:
            timeouts += 1
        if held is None:
            veh.step(False, (1.0, 0.0, 0.0), -1.0)
            continue
        on, d, sw, t_cmd = held
        elapsed = veh.t - t_cmd                 # a held command, extrapolated
        if elapsed > 0.0 and sw >= 0.0:
            on, sw = (not on, -1.0) if sw <= elapsed else (on, sw - elapsed)
        veh.step(on, d, sw)
    theta, cr = ei_geometry(veh, target.get("t"))
    rn, vn = np.linalg.norm(veh.r), np.linalg.norm(veh.v)
    rep = {"time_s": veh.t, "altitude_m": rn - R_REF_M, "speed_mps": vn,
           "fpa_deg": math.degrees(math.asin(float(veh.r @ veh.v) / (rn * vn))),
           "range_angle_rad": theta, "crossrange_km": cr, "burn_time_s": veh.burn_s,
           "propellant_kg": args.mass - veh.m, "mass_kg": veh.m, "command_timeouts": timeouts,
           "reached": veh.done, "sequence": getattr(target.get("t"), "sequence", ""),
           "position_m": [float(c) for c in veh.r], "velocity_mps": [float(c) for c in veh.v],
           "last_cutoff_s": veh.cutoff_t}
    e = EntryInterfaceReport()
    e.header.stamp.sec, e.header.stamp.nanosec = stamp(veh.t)
    e.header.frame_id = "eci"
    e.time_s, e.altitude_m, e.speed_mps, e.fpa_deg = (float(rep[k]) for k in (
        "time_s", "altitude_m", "speed_mps", "fpa_deg"))
    e.range_angle_rad, e.crossrange_km = float(theta), float(cr)
    e.propellant_used_kg, e.burn_time_s, e.mass_kg = (float(rep[k]) for k in (
        "propellant_kg", "burn_time_s", "mass_kg"))
    e.position_m.x, e.position_m.y, e.position_m.z = (float(c) for c in veh.r)
    e.velocity_mps.x, e.velocity_mps.y, e.velocity_mps.z = (float(c) for c in veh.v)
    e.case_name, e.command_timeouts, e.reached = "third-party", timeouts, bool(veh.done)
    ei_pub.publish(e)
    print(json.dumps(rep, indent=1) if args.json else
          f"EI {'reached' if veh.done else 'NOT reached'} at t={veh.t:.3f} s: V={vn:.3f} m/s "
          f"fpa={rep['fpa_deg']:.4f} deg, CR {cr:.3f} km, timeouts {timeouts}")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if veh.done else 1


if __name__ == "__main__":
    sys.exit(main())

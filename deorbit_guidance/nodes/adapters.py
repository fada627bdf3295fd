"""Standard-message views of the guidance contract (docs/interfaces.md, "Standard-message views").

For simulators and tools that speak ROS's common messages instead of deorbit_msgs:

  nav_msgs/Odometry          -> VehicleState   state input, ECI (pose = position [m], twist
                                               linear = inertial velocity [m/s]); Odometry has
                                               no mass: the guidance's own estimate is used
  ThrustCommand              -> geometry_msgs/Vector3Stamped   thrust vector in N, ECI, at the
                                               start of the hold (stamp = the answered state)
  plan                       -> nav_msgs/Path  predicted trajectory to EI (RViz)
  GuidanceStatus             -> diagnostic_msgs/DiagnosticArray on /diagnostics

The functions only build messages; the guidance node decides when (its `adapters.*`
parameters, all off by default).
"""
from __future__ import annotations

import math

import numpy as np
from deorbit_msgs.msg import GuidanceStatus, VehicleState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from deorbit_guidance.interfaces import FRAME_ID, HOLD_S, PHASE_NAMES, Phase, s_to_stamp
from deorbit_guidance.kepler import coast_si

ODOMETRY_TOPIC = "deorbit/odometry"
THRUST_VECTOR_TOPIC = "deorbit/thrust_vector"
PLAN_PATH_TOPIC = "deorbit/plan_path"
DIAGNOSTICS_TOPIC = "/diagnostics"          # absolute, as ROS diagnostic tools expect
PATH_STEP_S = 20.0                          # prediction step of the Path (coasts and burns)


class MassEstimate:
    """The vehicle mass for states without one (Odometry): the configured initial mass less
    the mass flow times the burn time the guidance commanded (thesis Sec. 3.5 engine model)."""

    def __init__(self, mass_kg: float, mass_flow_kgps: float, dry_mass_kg: float):
        self.mass_kg = float(mass_kg)
        self.mass_flow_kgps = float(mass_flow_kgps)
        self.dry_mass_kg = float(dry_mass_kg)

    def commanded(self, engine_on: bool, switch_after_s: float, valid: bool, hold_s=HOLD_S):
        """Account one command held for hold_s."""
        if not valid:
            return
        sw = float(switch_after_s)
        if 0.0 <= sw < hold_s:
            burn = sw if engine_on else hold_s - sw
        else:
            burn = hold_s if engine_on else 0.0
        self.mass_kg = max(self.dry_mass_kg, self.mass_kg - self.mass_flow_kgps * burn)


def state_from_odometry(msg: Odometry, mass_kg: float, sequence: int = 0) -> VehicleState:
    """The VehicleState of an ECI Odometry (frame checked by the guidance like any state)."""
    s = VehicleState()
    s.header = msg.header
    p, v = msg.pose.pose.position, msg.twist.twist.linear
    s.position_m.x, s.position_m.y, s.position_m.z = float(p.x), float(p.y), float(p.z)
    s.velocity_mps.x, s.velocity_mps.y, s.velocity_mps.z = float(v.x), float(v.y), float(v.z)
    s.mass_kg = float(mass_kg)
    s.sequence = int(sequence) & 0xFFFFFFFF
    return s


def thrust_vector(engine_on: bool, valid: bool, direction, thrust_n: float,
                  state_stamp) -> Vector3Stamped:
    """Thrust [N] in ECI over the start of the hold; zero when off or invalid. The switch
    time inside the hold is only in ThrustCommand.switch_after_s."""
    m = Vector3Stamped()
    m.header.stamp = state_stamp
    m.header.frame_id = FRAME_ID
    f = float(thrust_n) if (engine_on and valid) else 0.0
    m.vector.x, m.vector.y, m.vector.z = (f * float(c) for c in direction)
    return m


def predicted_points(plan, t_s: float, r_m, v_mps, mass_kg: float, config, max_time_s=86400.0) -> list:
    """[(t_s, r_m)] of the plan's predicted trajectory from the state (t_s, r, v, m) to EI, at
    the arc edges and every PATH_STEP_S between: the guidance's own models (Kepler coasts by
    kepler.coast_si, burns by DOP853 on the point-mass equations with the plan's thrust
    direction at the middle of each step, EI at the profile's EI radius). A picture, not the
    guidance's own propagation: it ends within metres of the plan's EI. No plant code runs."""
    mu = config.profile.mu_m3ps2
    thrust, mdot = config.vehicle.thrust_n, config.vehicle.mass_flow_kgps
    r_ei = config.profile.r_ref_m + config.targets.ei_altitude_m
    r, v, m, t = np.asarray(r_m, float), np.asarray(v_mps, float), float(mass_kg), float(t_s)
    dt0 = t_s - plan.t0_s
    edges = sorted({a.start_s - dt0 for a in plan.arcs} | {a.start_s + a.duration_s - dt0
                                                           for a in plan.arcs})

    def burning(rel):
        return any(a.kind == "burn" and a.start_s - dt0 <= rel < a.start_s + a.duration_s - dt0
                   for a in plan.arcs)

    def burn(r, v, m, dt, d):
        def rhs(_, y):
            a = -mu * y[:3] / (y[:3] @ y[:3]) ** 1.5 + thrust / y[6] * d
            return np.r_[y[3:6], a, -mdot]

        def ei(_, y):
            return np.linalg.norm(y[:3]) - r_ei
        ei.terminal, ei.direction = True, -1
        sol = solve_ivp(rhs, (0.0, dt), np.r_[r, v, m], method="DOP853", rtol=1e-11, atol=1e-6, events=ei)
        y, tau = (sol.y_events[0][0], sol.t_events[0][0]) if sol.t_events[0].size else (sol.y[:, -1], dt)
        return y[:3], y[3:6], float(y[6]), float(tau), bool(sol.t_events[0].size)

    def coast(r, v, dt):
        r1, v1 = coast_si(r, v, dt, mu)
        if np.linalg.norm(r1) - r_ei > 0.0:
            return r1, v1, dt, False
        tau = brentq(lambda x: float(np.linalg.norm(coast_si(r, v, x, mu)[0])) - r_ei, 0.0, dt, xtol=1e-9)
        r1, v1 = coast_si(r, v, tau, mu)
        return r1, v1, float(tau), True

    points = [(t, r)]
    done = np.linalg.norm(r) <= r_ei
    while not done and t - t_s < max_time_s:
        rel = t - t_s
        nxt = min([e for e in edges if e > rel + 1e-9] + [rel + PATH_STEP_S])
        dt = min(PATH_STEP_S, nxt - rel)
        d = plan.direction_at(dt0 + rel + 0.5 * dt) if burning(rel + 0.5 * dt) else None
        if d is not None and m > config.vehicle.dry_mass_kg:
            r, v, m, tau, done = burn(r, v, m, dt, np.asarray(d, float) / np.linalg.norm(d))
        else:
            r, v, tau, done = coast(r, v, dt)
        t += tau
        points.append((t, r))
    return points


def plan_path(plan, t_s: float, r_m, v_mps, mass_kg: float, config, max_time_s=86400.0) -> Path:
    """The plan's predicted trajectory from the state (t_s, r, v, m) to EI, as a Path
    (predicted_points: the guidance's models, not the plant)."""
    path = Path()
    path.header.frame_id = FRAME_ID
    sec, nsec = s_to_stamp(max(0.0, t_s))
    path.header.stamp.sec, path.header.stamp.nanosec = sec, nsec
    for t, r in predicted_points(plan, t_s, r_m, v_mps, mass_kg, config, max_time_s):
        p = PoseStamped()
        p.header.frame_id = FRAME_ID
        p.header.stamp.sec, p.header.stamp.nanosec = s_to_stamp(max(0.0, t))
        p.pose.position.x, p.pose.position.y, p.pose.position.z = (float(c) for c in r)
        p.pose.orientation.w = 1.0
        path.poses.append(p)
    return path


_LEVEL = {True: DiagnosticStatus.OK, False: DiagnosticStatus.WARN}


def diagnostics(status: GuidanceStatus, name: str, hardware_id: str, faults: int) -> DiagnosticArray:
    """One DiagnosticStatus of the guidance: OK, WARN (a re-solve did not converge), ERROR
    (FAULT phase); values: phase, solve time, iterations, convergence, faults, plan, EI."""
    arr = DiagnosticArray()
    arr.header.stamp = status.header.stamp
    d = DiagnosticStatus()
    d.name = name
    d.hardware_id = hardware_id
    phase = PHASE_NAMES.get(int(status.phase), str(status.phase))
    if status.phase == int(Phase.FAULT):
        d.level = DiagnosticStatus.ERROR
    elif status.phase in (int(Phase.FINAL_COAST), int(Phase.MANUAL_COAST), int(Phase.DONE)):
        d.level = DiagnosticStatus.OK            # no solve in these phases
    else:
        d.level = _LEVEL[bool(status.converged)]
    d.message = phase if not status.reason else f"{phase}: {status.reason}"[:200]

    def kv(k, v):
        if isinstance(v, float):
            v = f"{v:.6g}" if math.isfinite(v) else "nan"
        return KeyValue(key=k, value=str(v))

    d.values = [kv("phase", phase), kv("converged", bool(status.converged)),
                kv("solve_time_ms", float(status.solve_time_ms)),
                kv("iterations", int(status.iterations)), kv("faults", int(faults)),
                kv("plan_id", int(status.plan_id)), kv("sequence", status.sequence),
                kv("targets", status.targets),
                kv("state_stamp_s", status.state_stamp.sec + status.state_stamp.nanosec * 1e-9),
                kv("ei_time_s", float(status.ei_time_s)),
                kv("ei_fpa_deg", float(status.ei_fpa_deg)),
                kv("ei_speed_mps", float(status.ei_speed_mps)),
                kv("burn_time_to_go_s", float(status.burn_time_to_go_s)),
                kv("propellant_to_go_kg", float(status.propellant_to_go_kg))]
    arr.status = [d]
    return arr


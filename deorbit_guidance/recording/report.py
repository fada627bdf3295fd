"""Run report from a bag (`deorbit report BAG --out DIR`): headless matplotlib (Agg) plots.

Writes into DIR (PNG, FIG_W_PX x FIG_H_PX pixels each):

  altitude.png      altitude above R_ref vs simulation time, burns shaded
  thrust_angle.png  thrust angle Θ_TA vs time while the engine is on (thesis Appendix D style)
  ground_track.png  sub-vehicle latitude/longitude, with the landing site and the EI point
  ei_targets.png    EI flight-path angle and speed against the targeting functions γ*(Θ), V*(Θ)
                    of the run's parameters, with the achieved point
  summary.md        one page: EI table, run configuration, burns, the files above

Thrust angle convention (defined here; the thesis figures use a 0-360° angle between the
thrust and the velocity):

    V̂ = V/|V|,  n̂ = (V × (r × V)) / |...|        (in the orbit plane, perpendicular to V, on
                                                   the side of r: "up" relative to the velocity)
    Θ_TA = atan2(u·n̂, u·V̂)  mapped to [0°, 360°)

so Θ_TA = 0° is thrust along V, 180° is retro-thrust, Θ_TA in (0°, 180°) means the thrust has an
upward component (along n̂), and Θ_TA > 180° means it has a downward component (against n̂). The
out-of-plane part of u is not shown by Θ_TA (the summary gives its largest angle).

Ground track: Earth-fixed longitude = atan2(y, x) − (θ₀ + ω t) with θ₀ = the run's
`profile.earth_angle_deg` and ω = 7.2921159e-5 rad/s; latitude = asin(z/|r|) (spherical Earth,
as the guidance's site model). The EI range angle and crossrange are the recorded report's;
where it has NaN they are computed from the recorded EI state with the recorded GuidanceTarget in
force at EI (its target point and geometry). The summary's "Target point" section shows the
recorded target and checks it: its geometry against the run configuration, and its first target
point against the one a fresh guidance fixes at the first recorded state (recomputed only for
that check; a bag without GuidanceTarget falls back to the recomputed one, and says so).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Dict, List

import numpy as np

from deorbit_guidance.target_sets import Condition

from .errors import ReplayError, ReportError
from .loading import build_config, load_recording
from .replay import angle_rad, recorded_ei, recorded_target, target_point
from .tolerances import DEFAULT_TOLERANCES

FIG_W_IN, FIG_H_IN, DPI = 8.0, 5.0, 100
FIG_W_PX, FIG_H_PX = int(FIG_W_IN * DPI), int(FIG_H_IN * DPI)
PLOTS = ("altitude.png", "thrust_angle.png", "ground_track.png", "ei_targets.png")
OMEGA_EARTH_RADPS = 7.2921159e-5


def thrust_angle_deg(r, v, u) -> float:
    """Θ_TA in [0, 360): angle from V to the in-plane thrust, > 180° = downward component."""
    r, v, u = (np.asarray(x, float) for x in (r, v, u))
    vh = v / np.linalg.norm(v)
    n = np.cross(v, np.cross(r, v))
    nh = n / np.linalg.norm(n)
    a = math.degrees(math.atan2(float(u @ nh), float(u @ vh)))
    return a % 360.0


def out_of_plane_deg(r, v, u) -> float:
    h = np.cross(np.asarray(r, float), np.asarray(v, float))
    h /= np.linalg.norm(h)
    u = np.asarray(u, float)
    return math.degrees(math.asin(max(-1.0, min(1.0, float(u @ h) / np.linalg.norm(u)))))


def lat_lon_deg(r, t_s, earth_angle_deg, omega=OMEGA_EARTH_RADPS):
    r = np.asarray(r, float)
    lat = math.degrees(math.asin(r[2] / np.linalg.norm(r)))
    lon = math.degrees(math.atan2(r[1], r[0])) - earth_angle_deg - math.degrees(omega * t_s)
    lon = (lon + 180.0) % 360.0 - 180.0
    return lat, lon


def _segments(x, y, jump=180.0):
    """Split a longitude track where it wraps (no lines across the map)."""
    xs, ys, out = [], [], []
    for a, b in zip(x, y, strict=True):
        if xs and abs(a - xs[-1]) > jump:
            out.append((xs, ys))
            xs, ys = [], []
        xs.append(a)
        ys.append(b)
    if xs:
        out.append((xs, ys))
    return out


def _burns(times, on) -> List[tuple]:
    out, start = [], None
    for t, o in zip(times, on, strict=True):
        if o and start is None:
            start = t
        elif not o and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, times[-1]))
    return out


def _usability(ei: dict, t, alt_km, burns, cfg):
    """The recorded EI judged by the operational constraints (ei.assess_usability): the
    final coast from the end of the last commanded burn (1-s resolution), the lowest recorded
    altitude before EI, the window with the closed loop's 1 mrad tolerance."""
    from deorbit_guidance.ei import ACHIEVED_RANGE_TOL_RAD, EI_KEYS, EIConditions, assess_usability
    t_ei = float(ei["time_s"])
    final_coast = t_ei - burns[-1][1] if burns else float("inf")
    before = [a for tt, a in zip(t, alt_km, strict=True) if tt < t_ei]
    h_min = (min(before) * 1e3) if before else float("nan")
    e = EIConditions(*(float(ei[k]) for k in EI_KEYS))
    return assess_usability(e, final_coast, h_min, cfg.ei_constraints, cfg.limits.crossrange_tol_m,
                            ACHIEVED_RANGE_TOL_RAD)


def _target_section(rec, cfg, first, tp) -> List[str]:
    """summary.md lines: the recorded target point(s), checked against a recomputation."""
    lines = ["## Target point", ""]
    t0 = rec.first_target
    if t0 is None:
        u = "none" if tp is None else "(" + ", ".join(f"{c:+.9f}" for c in tp) + ")"
        return lines + [f"No GuidanceTarget in the bag: recomputed from the first state: {u}.", ""]
    for t in rec.targets:
        lines.append(f"- recorded at t = {t.t_s:.3f} s (plan {t.plan_id}, {t.sequence}, "
                     f"{t.targets}, site {t.site_lat_deg:.4f}, {t.site_lon_deg:.4f}): "
                     "(" + ", ".join(f"{c:+.9f}" for c in t.unit) + ")")
    diffs = t0.config_differences(cfg)
    again = target_point(cfg, first)
    err = angle_rad(t0.unit, again)
    lines.append("- geometry vs the run configuration: " +
                 ("agrees" if not diffs else "MISMATCH: " + "; ".join(diffs)))
    ok = math.isfinite(err) and err <= DEFAULT_TOLERANCES["target.first_rad"]
    lines += [f"- first target vs a fresh guidance at the first state: "
              f"{'agrees' if ok else 'MISMATCH'} ({err:.3g} rad)", ""]
    return lines


def make_report(bag_dir, out_dir) -> Dict[str, Path]:
    """Writes the plots and summary.md; returns {name: path}. Raises ReportError."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    try:
        rec = load_recording(bag_dir, need_ei=False)
        cfg = build_config(rec.guidance_params)
    except ReplayError as exc:
        raise ReportError(str(exc)) from None
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)

    st = rec.states
    t = np.array([s.t_s for s in st])
    r = np.array([s.r for s in st])
    r_ref = cfg.profile.r_ref_m
    alt_km = (np.linalg.norm(r, axis=1) - r_ref) / 1e3
    # engine state over [t_k, t_k+1): the commanded one (state engine_on lags by one step)
    on = []
    dirs = []
    for s in st:
        cmds = rec.commands.get(s.stamp)
        c = cmds[0] if cmds else None
        on.append(bool(c is not None and c.valid and c.engine_on))
        dirs.append(None if c is None else (c.direction_eci.x, c.direction_eci.y,
                                            c.direction_eci.z))
    burns = _burns(list(t), on)
    tp, measuring, _ = recorded_target(rec, cfg, st[0])
    ei = recorded_ei(rec, measuring, tp) if rec.ei is not None else None
    target_lines = _target_section(rec, cfg, st[0], tp)

    paths = {}

    def fig():
        return plt.figure(figsize=(FIG_W_IN, FIG_H_IN), dpi=DPI)

    def save(f, name):
        p = out / name
        f.savefig(p, dpi=DPI, format="png")
        plt.close(f)
        paths[name] = p

    title = f"{rec.case or 'run'} ({cfg.sequence}, {cfg.targets.name}, plant {rec.plant_gravity})"

    # altitude
    f = fig()
    ax = f.add_subplot(111)
    ax.plot(t, alt_km, lw=1.2, color="C0", label="altitude")
    for a, b in burns:
        ax.axvspan(a, b, color="C3", alpha=0.25, lw=0)
    if burns:
        ax.axvspan(0, 0, color="C3", alpha=0.25, label="engine on")
    ax.axhline(cfg.targets.ei_altitude_m / 1e3, color="k", ls="--", lw=0.8, label="EI altitude")
    if ei is not None:
        ax.plot([ei["time_s"]], [ei["altitude_m"] / 1e3], "o", color="C1", label="EI")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("altitude above R_ref [km]")
    ax.set_title(f"Altitude: {title}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    f.tight_layout()
    save(f, "altitude.png")

    # thrust angle
    ta_t, ta, oop = [], [], []
    for k, s in enumerate(st):
        if on[k] and dirs[k] is not None:
            ta_t.append(s.t_s)
            ta.append(thrust_angle_deg(s.r, s.v, dirs[k]))
            oop.append(out_of_plane_deg(s.r, s.v, dirs[k]))
    f = fig()
    ax = f.add_subplot(111)
    if ta:
        # one line per burn (no line across the coasts)
        seg_t, seg_a = [ta_t[0]], [ta[0]]
        for a, b in zip(ta_t[1:], ta[1:], strict=True):
            if a - seg_t[-1] > 1.5:
                ax.plot(seg_t, seg_a, ".-", ms=2, lw=1, color="C0")
                seg_t, seg_a = [], []
            seg_t.append(a)
            seg_a.append(b)
        ax.plot(seg_t, seg_a, ".-", ms=2, lw=1, color="C0", label="Θ_TA (engine on)")
        ax.legend(loc="best", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no burn recorded", transform=ax.transAxes, ha="center")
    ax.set_ylim(0, 360)
    ax.set_yticks(range(0, 361, 45))
    ax.axhline(180, color="k", lw=0.6, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("thrust angle Θ_TA [deg]")
    ax.set_title("Thrust angle (0° along V, 180° retro; >180° = downward component)", fontsize=10)
    ax.grid(True, alpha=0.3)
    f.tight_layout()
    save(f, "thrust_angle.png")

    # ground track
    th0 = cfg.profile.earth_angle_deg
    ll = [lat_lon_deg(s.r, s.t_s, th0) for s in st]
    lat = [a for a, _ in ll]
    lon = [b for _, b in ll]
    f = fig()
    ax = f.add_subplot(111)
    for xs, ys in _segments(lon, lat):
        ax.plot(xs, ys, lw=1, color="C0")
    ax.plot([], [], lw=1, color="C0", label="ground track")
    burn_pts = [(lon[k], lat[k]) for k in range(len(st)) if on[k]]
    if burn_pts:
        ax.plot(*zip(*burn_pts, strict=True), ".", ms=2, color="C3", label="engine on")
    ax.plot([lon[0]], [lat[0]], "^", color="C2", label="start")
    site_lon = (cfg.site.lon_deg + 180.0) % 360.0 - 180.0
    ax.plot([site_lon], [cfg.site.lat_deg], "*", ms=14, color="C1",
            label=f"landing site ({cfg.site.lat_deg:g}, {cfg.site.lon_deg:g})")
    if rec.ei is not None:
        m = rec.ei
        la, lo = lat_lon_deg((m.position_m.x, m.position_m.y, m.position_m.z), m.time_s, th0)
        ax.plot([lo], [la], "o", color="C3", label="EI")
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_xticks(range(-180, 181, 60))
    ax.set_yticks(range(-90, 91, 30))
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    ax.set_title(f"Ground track (θ₀ = {th0:g}°, ω = 7.2921159e-5 rad/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    f.tight_layout()
    save(f, "ground_track.png")

    # EI conditions vs the targeting functions
    tf = cfg.targets.functions
    lo_th = min(tf.theta_lo_rad, 0.0 if ei is None else ei["range_angle_rad"]) - 0.3
    hi_th = max(tf.theta_hi_rad, 0.0 if ei is None else ei["range_angle_rad"]) + 0.3
    th = np.linspace(max(lo_th, 0.0), hi_th, 300)
    g = np.array([math.degrees(tf.evaluate(x)[0]) for x in th])
    vs = np.array([tf.evaluate(x)[2] for x in th])
    f = fig()
    a1 = f.add_subplot(211)
    a2 = f.add_subplot(212, sharex=a1)
    a1.plot(th, g, color="C0", label="γ*(Θ)")
    a2.plot(th, vs, color="C0", label="V*(Θ)")
    if ei is not None and math.isfinite(ei["range_angle_rad"]):
        a1.plot([ei["range_angle_rad"]], [ei["fpa_deg"]], "o", color="C3", label="achieved")
        a2.plot([ei["range_angle_rad"]], [ei["speed_mps"]], "o", color="C3", label="achieved")
    if cfg.targets.set.condition is Condition.FIXED:     # the set's fixed γ and V
        a1.axhline(cfg.targets.fpa_deg, color="C2", ls="--", lw=0.8,
                   label=f"{cfg.targets.name} target")
        a2.axhline(cfg.targets.speed_mps, color="C2", ls="--", lw=0.8,
                   label=f"{cfg.targets.name} target")
    a1.set_ylabel("γ at EI [deg]")
    a2.set_ylabel("V at EI [m/s]")
    a2.set_xlabel("range angle Θ at EI [rad]")
    a1.set_title(f"EI conditions vs targeting functions ({cfg.targets.name})")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    f.tight_layout()
    save(f, "ei_targets.png")

    # summary
    lines = [f"# Run report: {rec.case or Path(bag_dir).name}", "",
             f"Bag: `{Path(bag_dir)}` ({len(st)} vehicle states, "
             f"{sum(len(c) for c in rec.commands.values())} thrust commands)", ""]
    lines += ["## Entry interface", ""]
    if ei is None:
        lines += ["No EntryInterfaceReport in the bag (the run did not finish).", ""]
    else:
        tfv = tf.evaluate(ei["range_angle_rad"]) if math.isfinite(ei["range_angle_rad"]) \
            else None
        rows = [("time", f"{ei['time_s']:.3f}", "s"),
                ("altitude", f"{ei['altitude_m']:.3f}", "m"),
                ("inertial speed", f"{ei['speed_mps']:.4f}", "m/s"),
                ("flight-path angle", f"{ei['fpa_deg']:.5f}", "deg"),
                ("range angle", f"{ei['range_angle_rad']:.6f}", "rad"),
                ("crossrange", f"{ei['crossrange_km']:.3f}", "km"),
                ("burn time", f"{ei['burn_time_s']:.3f}", "s"),
                ("propellant used", f"{ei['propellant_kg']:.3f}", "kg"),
                ("mass at EI", f"{ei['mass_kg']:.3f}", "kg"),
                ("EI reached", "yes" if ei["reached"] else "no", ""),
                ("command timeouts", str(ei["command_timeouts"]), "")]
        if tfv is not None:
            rows += [("γ*(Θ) at the achieved Θ", f"{math.degrees(tfv[0]):.5f}", "deg"),
                     ("V*(Θ) at the achieved Θ", f"{tfv[2]:.4f}", "m/s")]
        # the operational EI constraints (ei_constraints, docs/usable_ei.md)
        u = _usability(ei, t, alt_km, burns, cfg)
        ec = cfg.ei_constraints
        window = ("off" if not ec.window_active else f"{ec.ei_range_min_rad:g}-{ec.ei_range_max_rad:g}")
        rows += [("EI range window", window, "rad"),
                 ("final coast (last cutoff to EI)", f"{u.final_coast_s:.0f}", f"s (minimum {ec.min_final_coast_s:g})"),
                 ("min altitude before EI", f"{u.min_altitude_before_ei_m / 1e3:.3f}",
                  f"km (floor {ec.floor_altitude_m / 1e3:g})"),
                 ("usable EI", "yes" if u.usable else "no: " + "; ".join(u.reasons).replace("|", "/"), "")]
        lines += ["| quantity | value | unit |", "|---|---:|---|"]
        lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
        lines.append("")
    lines += target_lines
    lines += ["## Burns", ""]
    if burns:
        lines += ["| # | start [s] | end [s] | duration [s] |", "|---:|---:|---:|---:|"]
        lines += [f"| {k + 1} | {a:.0f} | {b:.0f} | {b - a:.0f} |"
                  for k, (a, b) in enumerate(burns)]
        if ta:
            lines += ["", f"Thrust angle Θ_TA {min(ta):.2f}..{max(ta):.2f} deg; largest "
                      f"out-of-plane angle {max(abs(x) for x in oop):.3f} deg "
                      f"(1-s command resolution)."]
    else:
        lines.append("No burn recorded.")
    lines += ["", "## Run configuration", ""]
    rc = rec.run_config
    for k in ("command", "case", "plant_gravity", "mass_kg", "pacing", "step_s",
              "package_version", "git_revision", "recorded_at_utc"):
        if k in rc:
            lines.append(f"- {k}: `{rc[k]}`")
    lines += ["", "Guidance parameters:", "", "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {json.dumps(val)} |" for k, val in sorted(rec.guidance_params.items())]
    lines += ["", "## Plots", ""] + [f"- [{p}]({p})" for p in PLOTS]
    lines += ["", "Θ_TA = atan2(u·n̂, u·V̂) in [0, 360) with n̂ ∥ V × (r × V): 0° along the "
              "velocity, 180° retro-thrust, > 180° when the thrust has a downward component.", ""]
    sp = out / "summary.md"
    sp.write_text("\n".join(lines), encoding="utf-8")
    paths["summary.md"] = sp
    return paths

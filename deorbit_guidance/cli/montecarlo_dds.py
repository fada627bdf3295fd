"""`deorbit montecarlo --rerun RUN_ID --bag DIR`: one campaign run re-flown over ROS 2, recorded.

The nodes are child processes of this Python, in a domain of their own, as `deorbit sim --bag`
starts them (cli.launch), with one more between plant and guidance:

    sim_node.node      the DispersedPlant of the run (dispersions.file + dispersions.seed), its
                       state topic remapped to deorbit/true_state
    sim_node.nav_node  true state -> navigated state on deorbit/vehicle_state (same model and
                       seed as in-process)
    guidance node      unchanged; recorder (--stop-on-ei) records the contract topics

The bag's run configuration carries the dispersions (YAML text, run seed, true initial state and
mass) so that `deorbit replay` re-flies the same dispersed run. The row is built from the EI report
and the recorded GuidanceStatus messages (updates, solves, solves not converged, faults) exactly
as the in-process run builds it, so it can be compared with the campaign's row; the guidance's own
bookkeeping that no message carries (first plan, opportunity, re-targets, stale cycles) comes from
the recorded states fed to a fresh guidance (`guidance_bookkeeping`).
"""
from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from deorbit_guidance.ei import achieved_ei
from deorbit_guidance.errors import UsageError
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.interfaces import EI_QOS, EI_TOPIC, STATE_TOPIC, Phase
from deorbit_guidance.montecarlo.run import initial_conditions, row_from_report
from sim_node.dispersions import draw
from sim_node.nav_node import TRUE_STATE_TOPIC

from .launch import (
    GRACE_S,
    RECORDER_GRACE_S,
    RECORDER_MODULE,
    LauncherNode,
    _Child,
    _stop_children,
    env_for,
    guidance_params,
    params_yaml,
)

NAV_MODULE = "sim_node.nav_node"
SIM_MODULE = "sim_node.node"
GUIDANCE_MODULE = "deorbit_guidance.nodes.guidance_node"
DDS_TIMEOUT_S = 3600.0


def guidance_bookkeeping(config, states):
    """(plan_summary, first target point) of the run: what the guidance keeps for itself and no
    message carries (its first plan's EI time, burn and propellant, the committed opportunity,
    re-targets, cycles flown on a stale plan), from the recorded states - the navigated states
    the DDS guidance answered - fed to a fresh guidance in this process, as `deorbit replay
    --mode open` does. Deterministic: iteration budgets, not the clock, decide every plan."""
    g = make_guidance(config)
    tp = None
    for st in states:
        g.step(st.t_s, st.r, st.v, st.mass_kg)
        if tp is None:
            tp = g.target_point
    return g.plan_summary(), tp


def counts_from_statuses(statuses) -> dict:
    """updates / solves / not converged / faults, counted as fly_run counts them."""
    c = {"guidance_updates": 0, "solves": 0, "solves_not_converged": 0, "faults": 0}
    for s in statuses:
        c["guidance_updates"] += 1
        if int(s.phase) == int(Phase.FAULT):
            c["faults"] += 1
        if float(s.solve_time_ms) > 0.0:
            c["solves"] += 1
            if not bool(s.converged):
                c["solves_not_converged"] += 1
    return c


def rerun_dds(settings, spec, run_id, seed, args, log) -> dict:
    """Fly run `run_id` over DDS into args.bag; returns its row (see the module doc)."""
    bag = Path(args.bag)
    if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
        raise UsageError(f"--bag {bag}: exists and is not an empty directory")
    draws = draw(spec, seed)
    config, r0, v0, mass = initial_conditions(settings, draws)
    domain_id = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 100
    if not 0 <= domain_id <= 101:
        raise UsageError(f"--domain-id must be in 0..101, got {domain_id}")
    run_dir = Path(tempfile.mkdtemp(prefix=f"deorbit-mc-rerun-{run_id}-"))
    env = env_for(domain_id, run_dir / "ros_log")
    disp = run_dir / "dispersions.yaml"
    disp.write_text(spec.text)
    gpath, spath, npath = run_dir / "guidance.yaml", run_dir / "sim.yaml", run_dir / "nav.yaml"
    gpath.write_text(params_yaml("guidance_node", dict(guidance_params(config), use_sim_time=True)))
    spath.write_text(params_yaml("sim_node", {
        "case": settings["case"], "initial_state": [float(c) for c in (*r0, *v0)],
        "mass_kg": float(mass), "vehicle": config.vehicle.name,
        "plant.gravity": settings["plant_gravity"], "plant.mu_m3ps2": config.profile.mu_m3ps2,
        "pacing": "lockstep", "command_timeout_s": 60.0, "step_s": 1.0,
        "max_time_s": float(settings["max_sim_time_s"]), "startup_timeout_s": 60.0,
        "min_state_subscribers": 1, "dispersions.file": str(disp), "dispersions.seed": str(seed)}))
    npath.write_text(params_yaml("nav_node", {"dispersions.file": str(disp),
                                              "dispersions.seed": str(seed), "min_subscribers": 2}))
    meta = run_dir / "run_config.json"
    meta.write_text(json.dumps({
        "command": "deorbit montecarlo --rerun", "case": settings["case"],
        "start_s": float(settings.get("start_s") or 0.0),
        "initial_state": [float(c) for c in (*r0, *v0)], "mass_kg": float(mass),
        "plant_gravity": settings["plant_gravity"], "pacing": "lockstep", "step_s": 1.0,
        "ros_domain_id": domain_id, "guidance_params": config.to_params(),
        "dispersions": {"yaml": spec.text, "seed": str(seed), "run_id": int(run_id),
                        "initial_state": [float(c) for c in (*r0, *v0)], "mass_kg": float(mass)}},
        indent=1))

    ros = LauncherNode(env, domain_id, "deorbit_mc_rerun")
    node, executor = ros.node, ros.executor
    from deorbit_msgs.msg import EntryInterfaceReport

    from deorbit_guidance.nodes.qos import qos_profile

    got = {}
    node.create_subscription(EntryInterfaceReport, EI_TOPIC, lambda m: got.setdefault("ei", m),
                             qos_profile(EI_QOS))
    py = sys.executable
    children, failure = [], None
    old = {sig: signal.signal(sig, _raise) for sig in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    log(f"deorbit montecarlo: re-flying run {run_id} over DDS (domain {domain_id}, logs in {run_dir})")
    try:
        rec = _Child("recorder", [py, "-m", RECORDER_MODULE, "--bag", str(bag), "--clock",
                                  "--stop-on-ei", "--metadata-json", str(meta)],
                     env, run_dir / "recorder.log", RECORDER_GRACE_S)
        rec.self_stopping = True
        children.append(rec)
        children.append(_Child("guidance_node", [py, "-m", GUIDANCE_MODULE, "--ros-args",
                                                 "--params-file", str(gpath)],
                               env, run_dir / "guidance_node.log", GRACE_S))
        children.append(_Child("nav_node", [py, "-m", NAV_MODULE, "--ros-args", "--params-file",
                                            str(npath)], env, run_dir / "nav_node.log", GRACE_S))
        children.append(_Child("sim_node", [py, "-m", SIM_MODULE, "--ros-args", "--params-file",
                                            str(spath), "-r", f"{STATE_TOPIC}:={TRUE_STATE_TOPIC}"],
                               env, run_dir / "sim_node.log", GRACE_S))
        last = wall0
        while "ei" not in got:
            executor.spin_once(timeout_sec=0.1)
            for c in children:
                if c.poll() is not None and "ei" not in got and not c.self_stopping:
                    executor.spin_once(timeout_sec=0.2)
                    if "ei" not in got:
                        failure = f"{c.name} exited with code {c.poll()} before EI:\n{c.tail()}"
                        break
            if failure:
                break
            now = time.monotonic()
            if now - last > 30.0:
                last = now
                log(f"deorbit montecarlo: rerun {run_id}: {now - wall0:.0f} s wall")
            if now - wall0 > DDS_TIMEOUT_S:
                failure = f"timeout: no EI report within {DDS_TIMEOUT_S:g} s"
                break
    except KeyboardInterrupt:
        failure = "interrupted"
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        _stop_children(children)
        ros.close()
    if failure:
        raise RuntimeError(f"rerun over DDS failed: {failure} (logs in {run_dir})")
    m = got["ei"]
    pos = [m.position_m.x, m.position_m.y, m.position_m.z]
    vel = [m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z]
    from deorbit_guidance.recording.loading import load_recording
    rec_ = load_recording(bag)
    summary, tp = guidance_bookkeeping(config, rec_.states)
    rep = achieved_ei(pos, vel, m.time_s, config.site, config.profile, tp)
    rep.update(burn_time_s=m.burn_time_s, propellant_kg=m.propellant_used_kg, sim_time_s=m.time_s,
               reached=bool(m.reached))
    rep.update(summary)
    row = row_from_report(run_id, seed, draws, rep, config, spec)
    row.update(counts_from_statuses(rec_.statuses))
    row["wall_time_s"] = time.monotonic() - wall0
    if int(m.command_timeouts):
        log(f"deorbit montecarlo: warning: {int(m.command_timeouts)} command timeout(s) in the DDS run")
    log(f"deorbit montecarlo: bag {bag} recorded; replay it with `deorbit replay {bag}`")
    return row


def _raise(signum, frame):
    raise KeyboardInterrupt

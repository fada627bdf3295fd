"""Fault table (issue 15): what the guidance and the plant do when things go wrong.

    .venv/bin/python -m validation.faults [--out docs/faults.md] [--with-slow] [--fuzz docs/fuzz.json]

Three parts, every figure measured by this command:

1. Reproductions of the reported failures (`deorbit solve ...` run as subprocesses): each
   gives its defined outcome (exit code, one line) within a bounded time.
2. Faults injected into the in-process closed loop (closed_loop.fly, the same plant command
   logic as the sim node: sim_node.engine): the guidance dying or hanging mid-coast and
   mid-burn, lost, late, duplicated and out-of-order commands. Each run ends at EI within
   tolerance or with the engine off and a verdict that names the fault (exit 1).
3. The fuzzing tally (validation/fuzz.py), read from --fuzz or run at --fuzz-scale.

4. Faults over DDS (`deorbit sim` as a subprocess, its hidden --fault and --state-fault hooks):
   the guidance node SIGSTOPped 5 s mid-burn, SIGKILLed mid-burn, SIGKILLed and respawned
   mid-coast, mid-burn and (two-burn BCB) mid-burn and between burns; 10 % of states dropped,
   duplicated and out-of-order states, states 200 ms late with realtime pacing (the fault
   relay sim_node.fault_relay); the recorder killed and restarted (both bags read back).
5. Signals: the guidance node's exit time after SIGINT / SIGTERM, idle, mid first plan and
   while re-solving (limit 1 s).

Length: one table generator; each part is a short measuring function and its rendering.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import subprocess
import sys
import time
from pathlib import Path

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import Site
from deorbit_guidance.interfaces import Phase
from deorbit_guidance.recording.runconfig import git_revision, short_revision
from deorbit_guidance.targets import TargetSpec

ROOT = Path(__file__).resolve().parents[1]
CASE = "circular-15"
# the golden bags' site: a short manual coast, so one flight is ~4,000 s of simulated time
CFG = GuidanceConfig(site=Site("bag-site", 28.615, -120.0), targets=TargetSpec("set3"), sequence="CBC")
MAX_TIME_S = 8000.0

REPRODUCTIONS = [
    ("hang: absurd mass", ["solve", "--case", "circular-15", "--mass", "1e30"]),
    ("28 wall-s per sim-s: mass far above the vehicle", ["solve", "--case", "circular-15", "--mass", "1e7"]),
    ("too little propellant (cold first plan every second in sim)", ["solve", "--case", "circular-15",
                                                                     "--mass", "51000"]),
    ("traceback: 10 deg inclination, site at 28.6 deg", ["solve", "--state", "6778137,0,0,0,7551.9,1331.6"]),
]
SLOW_REPRODUCTIONS = [
    ("ZeroDivisionError in the burn kernel", ["solve", "--case", "elliptic-15", "--targets", "set3",
                                              "--sequence", "BCBC", "--profile", "thesis"]),
]


def run_cli(args, timeout_s=900.0):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", *args], capture_output=True, text=True,
                       timeout=timeout_s, cwd=ROOT)
    wall = time.perf_counter() - t0
    out = (p.stderr.strip().splitlines() or [""])[-1] if p.returncode else (p.stdout.strip().splitlines() or [""])[0]
    return {"exit": p.returncode, "line": out, "wall_s": wall, "traceback": "Traceback" in p.stderr}


# --- in-process fault injection ----------------------------------------------------------------
def nominal():
    """The fault-free run and the times of its burn (for placing the faults)."""
    burn = []

    def progress(t, out):
        if out is not None and out.phase == Phase.BURN:
            burn.append(t)
    r, v = get_case(CASE).state(CFG.profile.mu_m3ps2)
    rep = fly(CFG, r, v, progress=progress, max_time_s=MAX_TIME_S, case_name=CASE)
    return rep, (burn[0], burn[-1]) if burn else (math.nan, math.nan)


def scenarios(b0, b1):
    """name -> (what, answer(t, cmd) injector)."""
    mid_burn = b0 + 0.4 * (b1 - b0)
    mid_coast = b0 - 600.0
    rng = random.Random(15)
    prev = {}

    def dies(at):
        return lambda t, c: None if t >= at else c

    def hangs(at, for_s):
        return lambda t, c: None if at <= t < at + for_s else c

    def lossy(t, c):
        return None if rng.random() < 0.10 else c

    def late(t, c):                  # the answer to t arrives after the plant stepped: the previous one
        out, prev["c"] = prev.get("c"), c
        return out

    def dup_reorder(t, c):           # each answer twice, then the one before it again (out of order)
        old, prev["d"] = prev.get("d"), c
        return [c, c] + ([old] if old is not None else [])

    return {
        "guidance dies mid-coast": (f"no command from t = {mid_coast:.0f} s", dies(mid_coast)),
        "guidance dies mid-burn": (f"no command from t = {mid_burn:.0f} s", dies(mid_burn)),
        "guidance hangs 5 s mid-burn": (f"no command for t in [{mid_burn:.0f}, {mid_burn + 5:.0f}) s",
                                        hangs(mid_burn, 5.0)),
        "10 % of commands lost": ("each answer dropped with p = 0.1 (seeded)", lossy),
        "every answer one step late": ("the plant steps on the previous state's answer", late),
        "duplicated and out-of-order answers": ("each answer offered twice, then the previous one", dup_reorder),
    }


def row(name, what, rep, wall_s):
    v = rep["verdict"]
    return {"scenario": name, "fault": what, "reached": rep["reached"], "fpa_err_deg": v["fpa_err_deg"],
            "speed_err_mps": v["speed_err_mps"], "burn_time_s": rep["burn_time_s"],
            "timeouts_burning": rep["timeouts_burning"], "timeouts_coasting": rep["timeouts_coasting"],
            "stale": rep["stale_commands"], "rejected": rep["rejected_commands"], "ok": rep["ok"],
            "exit": 0 if rep["ok"] else 1, "reasons": v["reasons"], "wall_s": wall_s}


class Restarted:
    """The guidance replaced at t >= at_s by a fresh one that resumes the plan the old one kept
    (its checkpoint, through JSON as the node writes it): a restart without the process."""

    def __init__(self, config, at_s):
        from deorbit_guidance.guidance import Guidance
        self.config, self.at_s, self.g, self.restarted = config, at_s, Guidance(config), False

    @property
    def target_point(self):
        return self.g.target_point

    def update(self, t, r, v, m):
        if not self.restarted and t >= self.at_s:
            from deorbit_guidance.guidance import Guidance
            from deorbit_guidance.restart import KeptPlan
            kept = self.g.kept()
            self.g, self.restarted = Guidance(self.config), True
            self.g.resume(None if kept is None else KeptPlan.from_dict(json.loads(json.dumps(kept.to_dict()))))
        return self.g.update(t, r, v, m)


def fault_table():
    t0 = time.perf_counter()
    rep, (b0, b1) = nominal()
    rows = [row("nominal", "none", rep, time.perf_counter() - t0)]
    r, v = get_case(CASE).state(CFG.profile.mu_m3ps2)
    for name, (what, answer) in scenarios(b0, b1).items():
        t0 = time.perf_counter()
        rep = fly(CFG, r, v, answer=answer, max_time_s=MAX_TIME_S, case_name=CASE)
        rows.append(row(name, what, rep, time.perf_counter() - t0))
    for name, at in (("guidance restarted mid-coast", b0 - 10.0), ("guidance restarted mid-burn", b0 + 0.4 * (b1 - b0))):
        t0 = time.perf_counter()
        rep = fly(CFG, r, v, guidance=Restarted(CFG, at), max_time_s=MAX_TIME_S, case_name=CASE)
        rows.append(row(name, f"a fresh guidance from t = {at:.0f} s, resuming the kept plan", rep,
                        time.perf_counter() - t0))
    return rows, (b0, b1)


def low_propellant_flight():
    """`deorbit sim --in-process --mass 51000` in the loop: first-plan attempts over 24 h."""
    import deorbit_guidance.guidance as gmod
    calls = []
    orig = gmod.plan_deorbit

    def counted(*a, **k):
        calls.append(a[0])
        return orig(*a, **k)
    gmod.plan_deorbit = counted
    try:
        cfg = GuidanceConfig()
        r, v = get_case(CASE).state(cfg.profile.mu_m3ps2)
        t0 = time.perf_counter()
        rep = fly(cfg, r, v, mass_kg=51000.0, case_name=CASE)
        return {"attempts": len(calls), "sim_time_s": rep["sim_time_s"], "wall_s": time.perf_counter() - t0,
                "ok": rep["ok"], "reasons": rep["verdict"]["reasons"]}
    finally:
        gmod.plan_deorbit = orig


# --- over DDS (deorbit sim: sim node, guidance node, launcher as separate processes) ---------------
CASE_ARGS = ["--case", CASE, "--sequence", "CBC", "--targets", "set3", "--site", f"{CFG.site.lat_deg},{CFG.site.lon_deg}"]
# the golden bag circular-22-bcb: two burns (145-347 s and 2487-2575 s, the second ends at EI)
BCB_ARGS = ["--case", "circular-22", "--sequence", "BCB", "--targets", "set3", "--site", "28.615,23",
            "--profile", "thesis"]
WAIT_S = "30"        # a plant that waits this long for an answer rides out a respawn (~5 s)
REALTIME_SPEED = "3"  # realtime pacing: one step every 1/3 s of wall time (the late states need 0.2 s)


def dds_scenarios(b0, b1):
    """(name, fault, deorbit sim arguments, command timeout s, bag check) of each DDS row."""
    mid_burn, mid_coast = b0 + 0.4 * (b1 - b0), b0 - 600.0
    kill, resp = f"kill@{mid_burn:.0f}", ["--respawn"]
    return [
        ("nominal", "none", CASE_ARGS, "2", False),
        ("guidance SIGSTOP 5 s mid-burn", f"SIGSTOP at t = {mid_burn:.0f} s, SIGCONT 5 s later",
         [*CASE_ARGS, "--fault", f"stop@{mid_burn:.0f}:5"], "2", False),
        ("guidance SIGKILL mid-burn", f"SIGKILL at t = {mid_burn:.0f} s, no respawn", [*CASE_ARGS, "--fault", kill],
         "2", False),
        ("guidance SIGKILL mid-coast + respawn", f"SIGKILL at t = {mid_coast:.0f} s (manual coast), --respawn",
         [*CASE_ARGS, "--fault", f"kill@{mid_coast:.0f}", *resp], WAIT_S, False),
        ("guidance SIGKILL mid-burn + respawn", f"SIGKILL at t = {mid_burn:.0f} s, --respawn",
         [*CASE_ARGS, "--fault", kill, *resp], WAIT_S, False),
        ("guidance SIGKILL mid-burn + respawn, plant waits 2 s", f"SIGKILL at t = {mid_burn:.0f} s, --respawn",
         [*CASE_ARGS, "--fault", kill, *resp], "2", False),
        ("BCB: guidance SIGKILL mid first burn + respawn", "circular-22 BCB (thesis profile), SIGKILL at t = 250 s",
         [*BCB_ARGS, "--fault", "kill@250", *resp], WAIT_S, False),
        ("BCB: guidance SIGKILL between burns + respawn", "circular-22 BCB, SIGKILL at t = 1400 s",
         [*BCB_ARGS, "--fault", "kill@1400", *resp], WAIT_S, False),
        ("BCB: guidance SIGKILL mid last burn + respawn", "circular-22 BCB, SIGKILL at t = 2530 s",
         [*BCB_ARGS, "--fault", "kill@2530", *resp], WAIT_S, False),
        ("10 % of states dropped", "fault relay: each state lost with p = 0.1 (seed 15); plant waits 0.3 s",
         [*CASE_ARGS, "--state-fault", "drop=0.1,seed=15"], "0.3", False),
        ("duplicated and out-of-order states", "fault relay: each state twice, then the one before it again",
         [*CASE_ARGS, "--state-fault", "dup,reorder"], "2", False),
        ("states 200 ms late, realtime pacing", f"fault relay: every state 0.2 s late; circular-22 BCB, realtime "
         f"at {REALTIME_SPEED}x (a step every {1 / float(REALTIME_SPEED):.3f} s)",
         [*BCB_ARGS, "--state-fault", "delay=0.2", "--pacing", "realtime", "--speed-factor", REALTIME_SPEED],
         "2", False),
        ("recorder SIGKILL mid-burn + respawn", f"SIGKILL of the recorder at t = {mid_burn:.0f} s, --respawn "
         "(new bag BAG.1)", [*CASE_ARGS, "--fault", f"killrec@{mid_burn:.0f}", *resp], "2", True),
        ("recorder SIGSTOP 3 s mid-burn", f"SIGSTOP of the recorder at t = {mid_burn:.0f} s, SIGCONT 3 s later",
         [*CASE_ARGS, "--fault", f"stoprec@{mid_burn:.0f}:3"], "2", True),
    ]


def bag_check(rep) -> str:
    """What the recorder's bags hold. Killed and restarted: the first bag is repaired (`deorbit
    bag repair`) and read, the successor read. Stopped a while: the one bag's coverage and the
    plant's waits for the recorder."""
    from deorbit_guidance.recording.errors import BagError
    from deorbit_guidance.recording.info import bag_info
    from deorbit_guidance.recording.repair import repair, scan_counts
    bags = rep.get("bags") or []
    cov = rep.get("recording") or {}
    if len(bags) < 2:
        w = cov.get("plant_waits")
        return (f"{len(bags)} bag: {cov.get('reason', '?')}; the plant " + (
            f"waited for it {w['waits']} times, {w['wall_s']:.3f} s in all ({w['timed_out']} without an "
            "acknowledgement in time)" if w else "did not say whether it waited for the recorder"))
    state = "/deorbit/vehicle_state"
    try:
        before = scan_counts(bags[0]).get(state, 0)
        fix = repair(bags[0])
        first = bag_info(bags[0])
        second = bag_info(bags[1])
    except (BagError, OSError, ValueError) as exc:
        return f"bag not readable: {exc}"
    n1 = first["topics"].get(state, {}).get("count", 0)
    n2 = second["topics"].get(state, {}).get("count", 0)
    holds = cov.get("plant_holds") or []
    held = "; ".join(f"plant held {h['wall_s']:.1f} s at t = {h['sim_t_s']:.0f} s for the new recorder"
                     + ("" if h["released"] else " (timed out)") for h in holds) or "plant did not hold"
    gap = (f"{cov['states_missing']} of {cov['states_expected']} states in neither ("
           f"{', '.join(f'{a:g}-{b:g}' if a != b else f'{a:g}' for a, b in cov['missing_s'])} s: the dead "
           "recorder's unwritten tail), named in the verdict" if cov.get("states_missing")
           else f"every one of {cov.get('states_expected', '?')} states in one of the bags")
    return (f"bag 1: {before} states in complete chunks at the kill, {n1} after `deorbit bag repair` "
            f"({fix.messages} messages, {first['chunks_verified']} chunks verified); {held}; bag 2: {n2} states "
            f"to EI; {gap}")


def dds_table(b0, b1, domain_ids=(41, 42, 43, 45, 46, 47, 48, 49)):
    import os
    import tempfile
    rows = []
    for i, (name, what, extra, wait_s, bag) in enumerate(dds_scenarios(b0, b1)):
        dom = domain_ids[i % len(domain_ids)]
        run_dir = tempfile.mkdtemp(prefix="deorbit-fault-")
        env = dict(os.environ, ROS_LOG_DIR=str(Path(run_dir) / "ros"))
        args = [sys.executable, "-m", "deorbit_guidance.cli", "sim", *extra, "--domain-id", str(dom), "--json",
                "--quiet", "--command-timeout-s", wait_s, "--max-sim-time-s", str(MAX_TIME_S), "--run-dir", run_dir,
                "--timeout-s", "1800"]
        if bag:
            args += ["--bag", str(Path(run_dir) / "bag")]
        cmd = "deorbit sim " + " ".join([*extra, "--command-timeout-s", wait_s] + (["--bag", "BAG"] if bag else []))
        t0 = time.perf_counter()
        p = subprocess.run(args, capture_output=True, text=True, timeout=2000, cwd=ROOT, env=env)
        wall = time.perf_counter() - t0
        try:
            rep = json.loads(p.stdout)
        except ValueError:
            rep = None
        err = [ln for ln in p.stderr.splitlines() if ln.startswith("deorbit sim: failed")]
        base = {"scenario": name, "fault": what, "command": cmd, "exit": p.returncode, "wall_s": wall}
        if rep is None:
            rows.append({**base, "reached": False, "ok": False,
                         "reasons": [(err[0] if err else (p.stderr.strip().splitlines() or ["?"])[-1])
                                     .replace("deorbit sim: failed: ", "").rstrip(":")],
                         "fpa_err_deg": None, "speed_err_mps": None, "burn_time_s": None,
                         "timeouts_burning": None, "timeouts_coasting": None, "respawns": None, "note": ""})
            continue
        v = rep["verdict"]
        rows.append({**base, "reached": rep["reached"], "ok": rep["ok"], "reasons": v["reasons"],
                     "fpa_err_deg": v["fpa_err_deg"], "speed_err_mps": v["speed_err_mps"],
                     "burn_time_s": rep["burn_time_s"], "timeouts_burning": rep.get("timeouts_burning"),
                     "timeouts_coasting": rep.get("timeouts_coasting"),
                     "respawns": len(rep.get("respawns") or []),
                     "note": bag_check(rep) if bag else ""})
    return rows


# --- signals: the guidance node stops within 1 s whatever it is doing --------------------------------
SIGNAL_LIMIT_S = 1.0


def signal_latency(domain_id=44, trials=2, log_dir=None) -> list:
    """Time from SIGINT / SIGTERM to the exit of a guidance node process (idle; mid first plan:
    1 s after its first state, the first plan takes several seconds; mid re-solve: while
    states stream at 20 Hz into an active plan). Rows: (situation, signal, [exit s], [codes])."""
    import signal as sig
    import tempfile
    import threading

    import numpy as np
    from deorbit_msgs.msg import ThrustCommand, VehicleState

    from deorbit_guidance.cli.launch import LauncherNode, env_for, guidance_params, params_yaml
    from deorbit_guidance.interfaces import COMMAND_TOPIC, FRAME_ID, STATE_QOS, STATE_TOPIC, s_to_stamp
    from deorbit_guidance.kepler import coast_si
    from deorbit_guidance.nodes.qos import qos_profile

    run_dir = Path(log_dir or tempfile.mkdtemp(prefix="deorbit-signals-"))
    env = env_for(domain_id, run_dir / "ros_log")
    gpath = run_dir / "guidance.yaml"
    gpath.write_text(params_yaml("/**", dict(guidance_params(CFG))))
    ros = LauncherNode(env, domain_id, "signal_probe")
    node, ex = ros.node, ros.executor
    pub = node.create_publisher(VehicleState, STATE_TOPIC, qos_profile(STATE_QOS))
    cmds = []
    node.create_subscription(ThrustCommand, COMMAND_TOPIC, lambda m: cmds.append(m), qos_profile(STATE_QOS))
    r0, v0 = get_case(CASE).state(CFG.profile.mu_m3ps2)
    mass = CFG.vehicle.mass_kg

    def state(t_s, seq):
        r, v = coast_si(r0, v0, t_s, CFG.profile.mu_m3ps2)
        m = VehicleState()
        m.header.stamp.sec, m.header.stamp.nanosec = s_to_stamp(t_s)
        m.header.frame_id = FRAME_ID
        m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in r)
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in v)
        m.mass_kg, m.sequence = float(mass), seq
        return m

    def spin_for(s):
        end = time.monotonic() + s
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)

    def start():
        log = open(run_dir / "guidance_node.log", "a")
        proc = subprocess.Popen([sys.executable, "-m", "deorbit_guidance.nodes.guidance_node", "--ros-args",
                                 "--params-file", str(gpath)], env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, cwd=ROOT)
        deadline = time.monotonic() + 60.0
        while pub.get_subscription_count() == 0 or node.count_publishers(COMMAND_TOPIC) == 0:
            spin_for(0.05)
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"guidance node did not start (see {run_dir})")
        spin_for(0.5)
        return proc, log

    def stop(proc, signum):
        t0 = time.monotonic()
        proc.send_signal(signum)
        try:
            rc = proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
            return math.inf, rc
        return time.monotonic() - t0, rc

    def idle():
        return None

    def first_plan():
        cmds.clear()
        pub.publish(state(0.0, 0))
        spin_for(1.0)
        return "answered before the signal" if cmds else None

    def resolving():
        cmds.clear()
        pub.publish(state(0.0, 0))
        deadline = time.monotonic() + 60.0
        while not cmds and time.monotonic() < deadline:
            spin_for(0.05)
        if not cmds:
            return "no first plan"
        stop_flag = threading.Event()
        k = [1]

        def stream():
            while not stop_flag.is_set():
                pub.publish(state(float(k[0]), k[0]))
                k[0] += 1
                stop_flag.wait(0.05)
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        spin_for(1.0 + 0.37 * np.random.default_rng(len(cmds)).random())
        stop_flag.set()
        th.join()
        return None

    rows = []
    try:
        for what, prepare in (("idle (active, no state yet)", idle), ("mid first plan", first_plan),
                              ("mid re-solve (states at 20 Hz)", resolving)):
            for signum in (sig.SIGINT, sig.SIGTERM):
                times, codes, notes = [], [], []
                for _ in range(trials):
                    proc, log = start()
                    try:
                        note = prepare()
                        dt, rc = stop(proc, signum)
                    finally:
                        if proc.poll() is None:
                            proc.kill()
                            proc.wait()
                        log.close()
                    times.append(dt)
                    codes.append(rc)
                    if note:
                        notes.append(note)
                rows.append({"situation": what, "signal": sig.Signals(signum).name, "exit_s": times,
                             "codes": codes, "notes": notes, "ok": max(times) < SIGNAL_LIMIT_S and not notes})
    finally:
        ros.close()
    return rows


# --- the document --------------------------------------------------------------------------------
def _f(x, fmt):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def render(repro, rows, burn, lowprop, fuzz, dds=None, signals=None, commit="unknown") -> str:
    L = ["# Faults: what happens when things go wrong", "",
         "Generated by `.venv/bin/python -m validation.faults --out docs/faults.md --fuzz docs/fuzz.json` (see its",
         f"docstring), at commit {commit} ({time.strftime('%Y-%m-%d')}); every",
         "figure below comes from that run.", "",
         "## Reproductions of the reported failures", "",
         "| failure reported | command | exit | outcome (last line) | wall s |", "|---|---|---|---|---|"]
    for what, args, res in repro:
        line = res["line"].replace("|", "\\|")
        L.append(f"| {what} | `deorbit {' '.join(args)}` | {res['exit']} | {line} | {res['wall_s']:.1f} |")
    if lowprop and lowprop["attempts"] == 1 and lowprop["sim_time_s"] == 0.0:
        L += ["", "In the loop (`fly`, the in-process `deorbit sim`) with `--mass 51000` the first plan is not "
                  "retried: 1,000 kg on board is less than reaching EI at all needs (guidance.propellant_shortfall), "
                  f"so the run ends at t = 0 ({lowprop['wall_s']:.0f} s of wall time; `deorbit sim` exits 1 with one "
                  f"stderr line before starting anything). Verdict: "
                  f"{'ok' if lowprop['ok'] else 'not ok'} ({'; '.join(lowprop['reasons'])})."]
    elif lowprop:
        L += ["", f"In the loop (`fly`, the in-process `deorbit sim`) with `--mass 51000` the failed first plan is "
                  f"retried with back-off (8 s doubling to 4,096 s): **{lowprop['attempts']} attempts** in "
                  f"{lowprop['sim_time_s']:.0f} s of simulated time, {lowprop['wall_s']:.0f} s of wall time "
                  f"(before: one cold first plan every simulated second). Verdict: "
                  f"{'ok' if lowprop['ok'] else 'not ok'} ({'; '.join(lowprop['reasons'])})."]
    L += ["", "## Faults injected into the closed loop (in-process)", "",
          f"{CASE}, CBC, set3, site 28.615 N 120 W (the golden bags'), Kepler plant; the nominal burn runs "
          f"from t = {burn[0]:.0f} s to {burn[1]:.0f} s. The plant obeys a command for its hold_s (1 s) from the "
          "state it answers and never longer; without a fresh valid command the engine is off (sim_node.engine). "
          "Tolerances: 0.02 deg, 2 m/s at the achieved range angle. Exit: 0 only when the verdict is ok.", "",
          "| scenario | fault | EI | dγ deg | dV m/s | burn s | timeouts burn / coast | stale / rejected | exit | verdict |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reasons = "ok" if r["ok"] else "; ".join(r["reasons"])
        L.append(f"| {r['scenario']} | {r['fault']} | {'yes' if r['reached'] else 'no'} | "
                 f"{_f(r['fpa_err_deg'], '+.4f')} | {_f(r['speed_err_mps'], '+.2f')} | {r['burn_time_s']:.2f} | "
                 f"{r['timeouts_burning']} / {r['timeouts_coasting']} | {r['stale']} / {r['rejected']} | "
                 f"{r['exit']} | {reasons} |")
    if dds:
        L += ["", "## Faults over DDS (`deorbit sim`: sim node, guidance node, launcher as processes)", "",
              "circular-15 as above unless the row says otherwise, lockstep pacing unless it says realtime; the "
              "plant waits at most the row's command timeout for each answer (`--command-timeout-s`) and then "
              "steps with the engine off. Guidance and recorder faults are applied by the launcher's hidden "
              "`--fault` hook when the guidance status reaches the given simulated time; state faults by the "
              "relay node `sim_node.fault_relay` between the plant and the guidance (hidden `--state-fault`). "
              "With `--respawn` a guidance node that dies is started again and resumes the plan it kept in its "
              "checkpoint (`deorbit_guidance.restart`); a recorder that dies is started again on a new bag, "
              "the plant holding until the new one records; what no bag holds is named in the verdict "
              "(`recording`). "
              "Exit 0 only when the verdict is ok; a run that ends without an EI report is a failure naming the "
              "dead process. Each row's command adds `--domain-id N --max-sim-time-s 8000 --run-dir DIR`.", "",
              "| scenario | command | EI | dγ deg | dV m/s | burn s | timeouts burn / coast | respawns | exit | "
              "verdict | wall s |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in dds:
            reasons = "ok" if r["ok"] else "; ".join(r["reasons"])
            if r.get("note"):
                reasons = f"{reasons}. {r['note']}"
            tb, tc = r["timeouts_burning"], r["timeouts_coasting"]
            L.append(f"| {r['scenario']}: {r['fault']} | `{r['command']}` | {'yes' if r['reached'] else 'no'} | "
                     f"{_f(r['fpa_err_deg'], '+.4f')} | {_f(r['speed_err_mps'], '+.2f')} | "
                     f"{_f(r['burn_time_s'], '.2f')} | {'-' if tb is None else tb} / {'-' if tc is None else tc} | "
                     f"{'-' if r['respawns'] is None else r['respawns']} | {r['exit']} | "
                     f"{reasons.replace('|', '/')} | {r['wall_s']:.0f} |")
    if signals:
        L += ["", "## Signals: the guidance node stops within 1 s", "",
              "`validation.faults.signal_latency`: a guidance node process (`python -m "
              "deorbit_guidance.nodes.guidance_node`, circular-15 parameters) is sent SIGINT or SIGTERM and the "
              "time to its exit is measured, idle, 1 s into its first plan (which takes several seconds), and "
              "while states stream in at 20 Hz (re-solves). The node shuts ROS down and leaves without the "
              "interpreter's module teardown (about 0.6 s with numba and the ROS wheels loaded). "
              f"Limit {SIGNAL_LIMIT_S:g} s.", "",
              "| situation | signal | trials | exit s (max) | exit codes | within 1 s |", "|---|---|---|---|---|---|"]
        for r in signals:
            L.append(f"| {r['situation']} | {r['signal']} | {len(r['exit_s'])} | {max(r['exit_s']):.3f} | "
                     f"{', '.join(map(str, sorted(set(r['codes']))))} | {'yes' if r['ok'] else 'NO'}"
                     f"{' (' + '; '.join(r['notes']) + ')' if r['notes'] else ''} |")
    if fuzz:
        L += ["", "## Fuzzing (hypothesis, validation/fuzz.py)", "",
              f"{fuzz['total']} generated cases, {fuzz['crashes']} crashes, {fuzz['violations']} property "
              f"violations (bad commands, over-budget solves), failed properties: "
              f"{', '.join(fuzz['failed']) or 'none'}; slowest solve {fuzz['max_solve_s']:.2f} s against a "
              f"{fuzz['solve_budget_s']} s budget.", "",
              "| property | cases |", "|---|---|"]
        L += [f"| {k} | {n} |" for k, n in fuzz["cases"].items()]
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the markdown here (default: print)")
    ap.add_argument("--with-slow", action="store_true", help="also the elliptic-15 BCBC reproduction (minutes)")
    ap.add_argument("--fuzz", help="fuzz tally JSON (validation.fuzz --out) to include")
    ap.add_argument("--fuzz-scale", type=float, default=0.0, help="run the fuzzing at this scale instead")
    ap.add_argument("--json", help="also write the raw results here")
    ap.add_argument("--no-dds", action="store_true", help="skip the DDS scenarios and the signal timings")
    ap.add_argument("--signal-trials", type=int, default=3, help="signal timings: trials per situation and signal")
    args = ap.parse_args(argv)
    commit = short_revision(git_revision(ROOT))          # before this run writes anything
    repro = [(w, a, run_cli(a)) for w, a in REPRODUCTIONS + (SLOW_REPRODUCTIONS if args.with_slow else [])]
    rows, burn = fault_table()
    dds = None if args.no_dds else dds_table(*burn)
    signals = None if args.no_dds else signal_latency(trials=args.signal_trials)
    lowprop = low_propellant_flight()
    fuzz = None
    if args.fuzz:
        fuzz = json.loads(Path(args.fuzz).read_text(encoding="utf-8"))
    elif args.fuzz_scale > 0:
        from validation.fuzz import run
        fuzz = run(args.fuzz_scale)
    text = render(repro, rows, burn, lowprop, fuzz, dds, signals, commit)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    if args.json:
        Path(args.json).write_text(json.dumps({"reproductions": [{"what": w, "args": a, **r} for w, a, r in repro],
                                               "faults": rows, "dds": dds, "signals": signals, "low_propellant": lowprop,
                                               "fuzz": fuzz},
                                              indent=1, default=str), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())

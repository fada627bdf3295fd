"""Trace the 1 Hz re-solves of one closed-loop flight: a line whenever the plan's EI range angle
moves by more than --step-rad (how the branch jumps of docs/montecarlo/README.md and the window
drifts of docs/usable_ei.md were found).

    python -m validation.trace_resolves --case circular-24 [--sequence CBC]     # catalogue case, J2-J4 plant
    python -m validation.trace_resolves --mc-run 82                             # run 82 of the campaign seed 1

Exit 0, or 2 on bad input (one line).
"""
from __future__ import annotations

import argparse
import sys

import deorbit_guidance.montecarlo.run as mc
from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import make_guidance
from sim_node.dispersions import default_spec_path, run_seed


def tracer(guidance_of, step_rad):
    last = {"th": None}

    def progress(t, out):
        g = guidance_of()
        p = g.plan if g is not None else None
        if p is None or p.ei is None:
            return
        th = p.ei.range_angle_rad
        if last["th"] is None or abs(th - last["th"]) > step_rad or (out is not None and out.reason):
            print(f"t={t:.0f} s plan {g.plan_id} {p.sequence} Θ_EI {th:.4f} rad burn {p.burn_time_s:.2f} s"
                  + (f" iterations {out.iterations} converged {out.converged} {out.reason}" if out is not None else ""),
                  flush=True)
            last["th"] = th
    return progress


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.trace_resolves", description=__doc__.split("\n")[0])
    ap.add_argument("--case", help="catalogue case (Set 3, J2-aware guidance, J2-J4 plant, standard profile)")
    ap.add_argument("--sequence", default="CBC")
    ap.add_argument("--mc-run", type=int, help="run id of the default circular-15 campaign (seed 1)")
    ap.add_argument("--step-rad", type=float, default=0.003)
    args = ap.parse_args(argv)
    if (args.case is None) == (args.mc_run is None):
        print("trace_resolves: give one of --case, --mc-run", file=sys.stderr)
        return 2
    holder = {}
    if args.mc_run is not None:
        make = mc.make_guidance

        def keep(cfg):
            holder["g"] = make(cfg)
            return holder["g"]
        mc.make_guidance = keep
        row = mc.fly_run(dict(mc.DEFAULT_SETTINGS), default_spec_path().read_text(), args.mc_run,
                         run_seed(1, args.mc_run), progress=tracer(lambda: holder.get("g"), args.step_rad))
        print(f"{row['status']}: burn {row['burn_time_s']:.2f} s, Θ_EI {row['ei_range_angle_rad']:.4f} rad")
        return 0
    try:
        cfg = GuidanceConfig.from_params({"targets.set": "set3", "guidance.sequence": args.sequence,
                                          "guidance.gravity": "j2", "profile.name": "standard"})
        r0, v0 = get_case(args.case).state(cfg.profile.mu_m3ps2)
    except (KeyError, ValueError) as exc:
        print(f"trace_resolves: {exc}", file=sys.stderr)
        return 2
    g = make_guidance(cfg)
    rep = fly(cfg, r0, v0, cfg.vehicle.mass_kg, "j2j3j4", progress=tracer(lambda: g, args.step_rad),
              case_name=args.case, guidance=g)
    print(f"reached {rep['reached']}: Θ_EI {rep['range_angle_rad']:.4f} rad, burn {rep['burn_time_s']:.2f} s, "
          f"usable {rep.get('usable')} {rep.get('usable_reasons')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

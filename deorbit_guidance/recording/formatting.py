"""The text of `deorbit replay`: a diff table of every compared quantity and the verdict."""
from __future__ import annotations

import math

from .replay import ReplayResult


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "on" if x else "off"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x != 0.0 and (abs(x) >= 1e7 or abs(x) < 1e-3):
            return f"{x:.6e}"
        return f"{x:.6f}"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(f"{float(c):+.6f}" for c in x) + ")"
    if x is None:
        return "-"
    return str(x)


def _bool_fmt(q, x):
    if isinstance(x, bool) and q in ("command.valid", "ei.reached"):
        return "yes" if x else "no"
    return _fmt(x)


def format_table(res: ReplayResult) -> str:
    lines = []
    ov = ", ".join(f"{k}={v}" for k, v in res.overrides.items())
    lines.append(f"replay {res.bag}: case {res.case or '?'}, plant gravity {res.plant_gravity}, "
                 f"{res.states} recorded states" + (f"; overrides: {ov}" if ov else ""))
    head = (f"  {'quantity':<24} {'recorded':>22} {'replayed':>22} {'|error|':>14} "
            f"{'tolerance':>11}  {'unit':<4} verdict")

    def rows(checks):
        out = [head]
        for c in checks:
            verdict = "ok" if c.ok else "REGRESSION"
            where = f"  at t={c.t_s:.3f} s" if c.t_s is not None and c.quantity != "command.count" \
                and (c.mismatches or not c.ok) else ""
            rec, new = _bool_fmt(c.quantity, c.recorded), _bool_fmt(c.quantity, c.replayed)
            if c.quantity == "command.direction_deg" and isinstance(c.recorded, list):
                rec, new = "(worst state)", "(worst state)"
            err = _fmt(c.error) if not c.quantity.startswith(("command.engine_on",
                                                              "command.valid", "command.count",
                                                              "ei.reached", "target.config")) \
                else f"{int(c.error) if math.isfinite(c.error) else c.error}"
            out.append(f"  {c.quantity:<24} {rec:>22} {new:>22} {err:>14} {c.tolerance:>11.4g}  "
                       f"{c.unit:<4} {verdict}{where}")
            if c.note and c.quantity != "command.count":
                out.append(f"  {'':<24} {c.note}")
            if (c.quantity == "command.direction_deg" and not c.ok
                    and isinstance(c.recorded, list)):
                out.append(f"  {'':<24} recorded {_fmt(c.recorded)}  replayed {_fmt(c.replayed)}")
        return out

    if res.open_loop:
        lines.append(f"open loop (commands; {res.open_loop_source}):")
        lines += rows(res.open_loop)
    if res.closed_loop:
        lines.append("closed loop (EI report, re-flown from the first recorded state):")
        lines += rows(res.closed_loop)
    if res.target:
        lines.append("target (the recorded GuidanceTarget, recomputed only to check it):")
        lines += rows(res.target)
    for n in res.notes:
        lines.append(f"note: {n}")
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in res.wall_s.items())
    if res.ok:
        lines.append(f"RESULT: ok -- all {len(res.checks)} quantities within tolerance"
                     + (f" ({timing})" if timing else ""))
    else:
        lines.append(f"RESULT: REGRESSION -- out of tolerance: {', '.join(res.failed)}"
                     + (f" ({timing})" if timing else ""))
    return "\n".join(lines)

"""The planner: from a state to a fuel-optimal plan (thesis Ch. 3, completed).

problem.py       the nondimensional problem of one solve (Context, engine, burn segments)
solver.py        Solver: one sequence, cold or warm, and its sensitivities (march, slopes)
cold_start.py    the reduced guess and the EI-speed continuation
coast_first.py   a leading coast optimised by Newton on dBT/dc
j2_offsets.py    J2-aware terminal conditions by offset targets
continuation.py  pseudo-arclength continuation
warm_start.py    a plan carried to a later state or along its orbit
validity.py      plannable states and valid plans
search.py        the search over the crossrange window
opportunities.py the passes over the site and the policy that picks one
outer_loop.py    plan_deorbit: target point, manual coast, the search of one pass
auto.py          plan_auto: every sequence for one pass, the least propellant
"""
from ..errors import PlanError
from ..interfaces import require_state as check_state
from ..kepler import orbital_period_s
from ..solution import Arc, EIConditions, Plan, ei_conditions
from .auto import AUTO_CANDIDATES, plan_auto
from .outer_loop import choose_target, degenerate_final_coast, plan_deorbit
from .solver import Solver
from .warm_start import remaining_sequence, shifted

__all__ = ["AUTO_CANDIDATES", "Arc", "EIConditions", "Plan", "PlanError", "Solver", "check_state",
           "choose_target", "degenerate_final_coast", "ei_conditions", "orbital_period_s", "plan_auto",
           "plan_deorbit", "remaining_sequence", "shifted"]

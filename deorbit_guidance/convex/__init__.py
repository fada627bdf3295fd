"""Convex (SOCP) deorbit guidance after Pinson (2016): successive convexification of the
deorbit burn with lossless thrust relaxation (docs/convex.md, issue 19); `fallback` is the
indirect planner's cold-start fallback `guidance.cold_fallback: convex` (handed to it by
guidance.make_guidance)."""
from .guidance import ConvexGuidance
from .solver import ConvexArc, ConvexPlan, solve_convex, warm_from_directions

__all__ = ["ConvexArc", "ConvexGuidance", "ConvexPlan", "solve_convex", "warm_from_directions"]

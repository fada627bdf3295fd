"""Convex (SOCP) deorbit guidance after Pinson (2016): successive convexification of the
deorbit burn with lossless thrust relaxation (docs/convex.md, issue 19)."""
from .solver import ConvexArc, ConvexPlan, solve_convex

__all__ = ["ConvexArc", "ConvexPlan", "solve_convex"]

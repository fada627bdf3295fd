"""Shuttle-style deorbit targeting mode (`guidance.mode: shuttle`), after Tempelman (1973),
Space Shuttle GN&C Equation Document No. 14 Rev. 1, "Deorbit Targeting".

conic.py      two-body helpers and LTVCON (the conic onto the target line v_r = c1 + c2 v_h)
steering.py   constant-turning-rate steering, ω_F from eqs. (4.1)-(4.5)
predictor.py  PEG-4 / UPFG powered-flight predictor-corrector onto the target line
targeting.py  Section 1 (landing time, crossrange) and Section 2 (α_MID iteration on t_ig)
guidance.py   ShuttleGuidance (same interface as guidance.Guidance)
"""
from .guidance import ShuttleGuidance
from .targeting import ShuttleSettings, ShuttleTarget, TargetingError, shuttle_target

__all__ = ["ShuttleGuidance", "ShuttleSettings", "ShuttleTarget", "TargetingError",
           "shuttle_target"]

"""ROS-free plant simulation (point-mass vehicle, gravity models, EI event) for the sim node."""
from .gravity import GRAVITY_MODELS, acceleration, acceleration_function, potential
from .plant import INTEGRATORS, Plant, PlantState, StepResult

__all__ = ["GRAVITY_MODELS", "INTEGRATORS", "Plant", "PlantState", "StepResult",
           "acceleration", "acceleration_function", "potential"]

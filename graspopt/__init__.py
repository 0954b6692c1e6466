"""graspopt: stability analysis and optimization of planar grasps (potential-energy method)."""

from .mechanics import (
    contact_gradient_hessian,
    friction_difference,
    friction_direction,
    grasp_gradient_hessian,
    load_gradient_hessian,
    sliding_margin,
)
from .model import Contact, GraspInputError, Load

__version__ = "0.1.0"

__all__ = [
    "Contact",
    "Load",
    "GraspInputError",
    "contact_gradient_hessian",
    "grasp_gradient_hessian",
    "load_gradient_hessian",
    "sliding_margin",
    "friction_direction",
    "friction_difference",
    "__version__",
]

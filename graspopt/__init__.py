"""graspopt: stability analysis and optimization of planar grasps (potential-energy method).

SI units throughout (m, rad, N, N/m, 1/m). Equation numbers refer to the reference paper; see
``docs/conventions.md`` for frames, signs and the corrected forms of misprinted formulas.
"""

from .certify import Certificate, FixedLocationSDP, GlobalSearchResult, certify, global_search
from .compare import Comparison, DesignComparison, compare
from .examples import flagship_problem
from .mechanics import (
    contact_gradient_hessian,
    friction_difference,
    friction_direction,
    grasp_gradient_hessian,
    load_gradient_hessian,
    sliding_margin,
)
from .model import Contact, GraspInputError, Load
from .optimize import GraspOptimizer, StructureError, clear_cache, solve, structure_key
from .problem import Constraints, FingerSpec, Problem, SolverOptions, Variable
from .result import STATUSES, MultistartSummary, SolveResult, problem_from_dict, problem_to_dict
from .shapes import (
    Circle,
    Ellipse,
    FourierCurve,
    RoundedRectangle,
    Shape,
    ShapeError,
    Superellipse,
    curve_through_points,
    shape_from_dict,
)

__version__ = "0.1.0"

__all__ = [
    "Contact", "Load", "GraspInputError",
    "contact_gradient_hessian", "grasp_gradient_hessian", "load_gradient_hessian", "sliding_margin",
    "friction_direction", "friction_difference",
    "Shape", "ShapeError", "Circle", "Ellipse", "Superellipse", "RoundedRectangle", "FourierCurve",
    "curve_through_points", "shape_from_dict",
    "Problem", "FingerSpec", "Variable", "Constraints", "SolverOptions", "flagship_problem",
    "solve", "GraspOptimizer", "structure_key", "StructureError", "clear_cache",
    "SolveResult", "MultistartSummary", "STATUSES", "problem_to_dict", "problem_from_dict",
    "certify", "Certificate", "FixedLocationSDP", "global_search", "GlobalSearchResult",
    "compare", "Comparison", "DesignComparison",
    "__version__",
]

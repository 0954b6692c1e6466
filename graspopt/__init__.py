"""graspopt: stability analysis and optimization of planar grasps (potential-energy method).

SI units throughout (m, rad, N, N/m, 1/m). Equation numbers refer to the reference paper; see
``docs/conventions.md`` for frames, signs and the corrected forms of misprinted formulas.
"""

from . import closed_forms
from .analysis import DEFAULT_TOLERANCES, ErrorBudget, StabilityReport, analyze, error_budget
from .batch import BatchError, BatchSummary, ResultStore, export_csv, run_study
from .batch_eval import BatchEvaluation, evaluate_contacts, evaluate_grasps, stack_contacts, stack_grasps
from .certify import Certificate, FixedLocationSDP, GlobalSearchResult, certify, global_search
from .compare import Comparison, DesignComparison, RobustComparison, compare, compare_robust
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
from .optimize import GraspOptimizer, StructureError, clear_cache, structure_key
from .problem import Constraints, FingerSpec, Problem, SolverOptions, Variable
from .problem_file import FileIssue, ProblemFile, ProblemFileError, load_problem, load_problem_file, problem_from_dict
from .quality import GraspQuality, grasp_quality
from .result import STATUSES, MultistartSummary, SolveResult, problem_to_dict
from .robust_result import RobustResult, WorstCase
from .search import check_sdp
from .sensitivity import PARAMETERS as SENSITIVITY_PARAMETERS
from .sensitivity import (
    ContactSensitivity,
    GraspSensitivity,
    contact_sensitivities,
    contact_sensitivity,
    grasp_sensitivities,
)
from .shapes import (
    Circle,
    Ellipse,
    FourierCurve,
    Polygon,
    RoundedRectangle,
    Shape,
    ShapeError,
    Superellipse,
    curve_through_points,
    shape_from_dict,
)
from .solving import solve, solve_many
from .study import Case, Study, StudyError, StudyPlan, case_id, load_study, plan_study
from .tolerances import RobustSpec
from .version import __version__

__all__ = [
    "Contact", "Load", "GraspInputError",
    "contact_gradient_hessian", "grasp_gradient_hessian", "load_gradient_hessian", "sliding_margin",
    "friction_direction", "friction_difference",
    "Shape", "ShapeError", "Circle", "Ellipse", "Superellipse", "RoundedRectangle", "Polygon", "FourierCurve",
    "curve_through_points", "shape_from_dict",
    "Problem", "FingerSpec", "Variable", "Constraints", "SolverOptions", "flagship_problem",
    "solve", "solve_many", "check_sdp", "GraspOptimizer", "structure_key", "StructureError", "clear_cache",
    "SolveResult", "MultistartSummary", "STATUSES", "problem_to_dict", "problem_from_dict",
    "certify", "Certificate", "FixedLocationSDP", "global_search", "GlobalSearchResult",
    "compare", "Comparison", "DesignComparison",
    "grasp_quality", "GraspQuality",
    "analyze", "StabilityReport", "error_budget", "ErrorBudget", "DEFAULT_TOLERANCES",
    "contact_sensitivity", "contact_sensitivities", "grasp_sensitivities", "GraspSensitivity", "ContactSensitivity",
    "SENSITIVITY_PARAMETERS", "closed_forms",
    "evaluate_contacts", "evaluate_grasps", "BatchEvaluation", "stack_contacts", "stack_grasps",
    "load_problem", "load_problem_file", "problem_from_dict", "ProblemFile", "ProblemFileError", "FileIssue",
    "load_study", "plan_study", "StudyPlan", "Study", "Case", "StudyError", "case_id",
    "run_study", "export_csv", "BatchSummary", "BatchError", "ResultStore",
    "__version__",
    "RobustComparison",
    "compare_robust",
    "RobustResult",
    "WorstCase",
    "RobustSpec",
]

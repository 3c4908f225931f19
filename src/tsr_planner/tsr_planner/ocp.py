"""Compatibility re-export: the planner core used to live in this one module.

The code is split by concern: problem.py (PlannerConfig, boundary checks, NLP parameters and bounds), mesh.py
(Mesh, error estimate, hp refinement), solution.py (CollocationSolution, resampling, tensions), guesses.py (initial
guess, primal-dual transfer), planner.py (solver cache, Planner loop, PlanResult). Import from here or from those.
"""
from .errors import PlannerConfigError
from .guesses import _node_quadrature, initial_guess, transfer_guess
from .mesh import Mesh, _error_matrices, interval_errors, refine_mesh, relative_error_scale
from .planner import _IPOPT_REASONS, MESH_MEMORY, SOLVER_CACHE, SUCCESS_STATUSES, Planner, PlanResult, _SolverCache, plan
from .problem import (DEFAULT_TF_S, N_U, N_X, REFERENCE_SETTINGS, PlannerConfig, _finite, _state, check_boundary_conditions,
                      deploy_distance_range, feasible_tf_range, nlp_bounds, nlp_parameters)
from .solution import CollocationSolution, _trajectory, dense_trajectory, node_tensions
from .transcription import INPUT_SCALE, STATE_SCALE, TENSION_SCALE, Transcription

__all__ = ["CollocationSolution", "DEFAULT_TF_S", "INPUT_SCALE", "MESH_MEMORY", "Mesh", "N_U", "N_X", "PlanResult", "Planner",
           "PlannerConfig", "PlannerConfigError", "REFERENCE_SETTINGS", "SOLVER_CACHE", "STATE_SCALE", "SUCCESS_STATUSES",
           "TENSION_SCALE", "Transcription", "check_boundary_conditions", "deploy_distance_range",
           "dense_trajectory", "feasible_tf_range", "initial_guess", "interval_errors", "nlp_bounds",
           "nlp_parameters", "node_tensions", "plan", "refine_mesh", "relative_error_scale", "transfer_guess"]

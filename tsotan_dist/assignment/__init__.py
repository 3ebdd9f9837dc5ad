"""Task assignment: μ-bounded min-max mTSP (the paper's Algorithm 1), partial reassignment, greedy, bounds.

See docs/assignment.md for the methods, the proofs that the bounds are valid,
and measured figures.
"""

from .assigners import Assigner, GreedyAssigner, OptimalAssigner
from .bounds import load_bound, lp_bound, omega_bound, reach_bound
from .greedy import greedy_assign
from .partial import check_previous, modified_problem, partial_assign
from .problem import AssignmentProblem, AssignmentResult, evaluate, read_only, route_cost
from .solve import solve

__all__ = ["AssignmentProblem", "AssignmentResult", "Assigner", "GreedyAssigner", "OptimalAssigner",
           "check_previous", "evaluate", "greedy_assign", "load_bound", "lp_bound", "modified_problem", "omega_bound",
           "partial_assign", "reach_bound", "read_only", "route_cost", "solve"]

import math

import pytest

from tsotan_dist.assignment import AssignmentProblem
from tsotan_dist.assignment.mip import mip_bisection

from .brute import optimum


@pytest.mark.parametrize("backend", ["SCIP", "HIGHS"])
def test_mip_bisection_tiny_case(backend):
    line = [[0, 0, 2, 4], [0, 2, 0, 2], [0, 4, 2, 0]]
    problem = AssignmentProblem.from_lists([[[0, 2, 4, 6], *line], [[0, 3, 3, 3], *line]])
    best, total = optimum(problem.costs)
    result = mip_bisection(problem, time_limit_s=math.inf, backend=backend)
    assert result.makespan == best and result.optimal
    assert result.lower_bound <= best

"""A lean agent's field cache follows what its answers need (`agents.field_budget`), never its answers."""

import numpy as np
import pytest

from agents.field_budget import CEILING_MIB, FLOOR_MIB, SLACK, FieldBudget
from agents.robot import RobotAgent
from tsotan_dist import fields
from tsotan_dist.cost_source import CostRequest, RouteStart
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotSpec

MIB = 2**20


@pytest.fixture(autouse=True)
def default_budget():
    yield
    fields.set_budget(fields.DEFAULT_BUDGET_MIB)   # the test process's cache as the other tests expect it


def test_the_budget_is_the_largest_need_of_each_shape_summed_with_a_floor_and_a_ceiling():
    budget = FieldBudget()
    assert budget.needed("r0", "a", 1 * MIB, 5) == FLOOR_MIB                      # 7.5 MiB: the floor
    assert budget.needed("r1", "a", 1 * MIB, 20) == SLACK * 20                     # one shape: the larger need
    assert budget.needed("r0", "a", 1 * MIB, 10) == SLACK * 20
    assert budget.needed("r2", "b", 1 * MIB, 10) == SLACK * 30                     # shapes add up
    assert fields.CACHE.budget_bytes == int(SLACK * 30 * MIB)
    assert budget.needed("r3", "c", 100 * MIB, 100) == CEILING_MIB


def test_an_answer_is_the_same_with_fields_evicted():
    grid = generate("random", 24, 24, 1, 0.1)
    free = [(x, y) for y in range(24) for x in range(24) if grid.is_free((x, y))]
    rng = np.random.default_rng(0)
    lean = RobotAgent(RobotSpec("r0", free[0]), grid, field_budget=FieldBudget())
    fields.set_budget(fields.DEFAULT_BUDGET_MIB)
    for round_ in range(1, 6):
        tasks = tuple(free[k] for k in rng.choice(len(free), 30, replace=False))
        request = CostRequest(round_, tasks, {"r0": RouteStart(free[round_])})
        fields.set_budget(0.01)        # a budget that holds ~5 fields: most of the request's are evicted
        lean.field_budget.mib = 0.01   # as if it had set it (its need is below a tenth's change otherwise)
        evicted = fields.CACHE.evicted
        answer = lean.answer(request, reply_version=1).matrix
        fields.set_budget(fields.DEFAULT_BUDGET_MIB)
        whole = RobotAgent(RobotSpec("r0", free[0]), grid).answer(request, reply_version=1).matrix
        assert np.array_equal(answer, whole)
    assert fields.CACHE.evicted > evicted

"""Whole missions whose cost replies travel over Zenoh from stand-in robots that misbehave at random:
replies dropped, late (after the gather's budget), duplicated, or stamped with another round."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import CostRequest, RouteStart
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.runner import mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld
from tsotan_dist.transport.gather import ZenohCostSource
from tsotan_dist.transport.misbehaving import ACTIONS, MisbehavingRobots

from policy_support import assert_sound

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(240)]

BUDGET_S = 0.25


def mission_spec(robots: int) -> dict:
    side = 14 if robots <= 6 else 22
    return {"map": {"generator": "random", "width": side, "height": side, "obstacle_density": 0.1, "seed": 4},
            "robots": {"count": robots}, "tasks": {"initial": robots, "queued": robots, "probability": 0.5},
            "tsotan": {"execution_horizon": 5, "planning_window": 10}}


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                HealthCheck.too_slow])
@given(robots=st.sampled_from([6, 20]), seed=st.integers(0, 1000),
       odds=st.fixed_dictionaries({a: st.floats(0.0, 1.0) for a in ACTIONS[1:]}))
def test_missions_survive_misbehaving_cost_replies(hub, client, keys, robots, seed, odds):
    setup = build_mission(spec_from_dict(mission_spec(robots)), seed)
    with MisbehavingRobots(client, keys, setup.grid, setup.robots, np.random.default_rng(seed),
                           {"reply": 1.5, **odds}, late_s=BUDGET_S + 0.1) as stand_ins:
        stand_ins.wait_declared(hub)
        source = ZenohCostSource(hub, keys, timeout_s=BUDGET_S)
        policy = TsotanPolicy(setup.params, setup.grid, setup.robots, source)
        result = mission_result(run_mission(setup, policy, SimulatedWorld(setup)))
    assert_sound(result)
    # Every reply dropped, late or stale leaves its robot out of that gather (slow right ones may too).
    lost = stand_ins.done["drop"] + stand_ins.done["late"] + stand_ins.done["stale"]
    assert result["gathers"]["missing_replies"] >= lost


def test_a_duplicated_reply_counts_once_and_a_stale_one_not_at_all(hub, client, keys):
    setup = build_mission(spec_from_dict(mission_spec(6)), 1)
    request = CostRequest(5, (setup.releases[0].cell,), {r.id: RouteStart(r.start) for r in setup.robots})
    with MisbehavingRobots(client, keys, setup.grid, setup.robots, np.random.default_rng(0), {"twice": 1.0}) as twice:
        twice.wait_declared(hub)
        source = ZenohCostSource(hub, keys, timeout_s=2.0)
        assert sorted(source.gather(request)) == sorted(r.id for r in setup.robots)
        # Second copies read before the last robot's first one are thrown away, each with its reason.
        rejected = source.last_report.rejected
        assert len(rejected) < len(setup.robots)
        assert all("replied twice" in reason for reason in rejected)
    with MisbehavingRobots(client, keys, setup.grid, setup.robots, np.random.default_rng(0), {"stale": 1.0}) as stale:
        stale.wait_declared(hub)
        assert ZenohCostSource(hub, keys, timeout_s=0.5).gather(request) == {}


def test_stand_ins_refuse_unknown_actions(hub, keys):
    with pytest.raises(ValueError, match="odds"):
        MisbehavingRobots(hub, keys, build_mission(spec_from_dict(mission_spec(6)), 1).grid, (),
                          np.random.default_rng(0), {"explode": 1.0})

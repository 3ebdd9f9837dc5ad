"""What a launched fleet's transport allows for follows its size (`transport.fleet_scale`)."""

import json

import pytest
import zenoh

from tsotan_dist.transport.fleet_scale import (MAX_LEASE_MS, fleet_lease_ms, fleet_step_timeout_s, hub_limits)
from tsotan_dist.transport.sessions import SessionOptions, client_config, close_session, hub_config, open_guarded, \
    open_session


def test_a_small_fleet_keeps_zenohs_limits_and_a_large_one_is_admitted_whole():
    assert hub_limits(20) == {"max_sessions": 1000, "accept_pending": 100}
    assert hub_limits(50) == {"max_sessions": 1000, "accept_pending": 114}   # all may be shaking hands at once
    big = hub_limits(2000)
    assert big["max_sessions"] >= 2000 + 8 and big["accept_pending"] >= 2000   # robots, launcher, views, ...


def test_the_lease_and_step_timeout_grow_with_the_robots_each_core_carries():
    assert fleet_lease_ms(20, cores=2) == 1000 and fleet_lease_ms(20, floor_ms=3000, cores=2) == 3000
    assert fleet_lease_ms(200, cores=2) == 5000 and fleet_lease_ms(200, cores=8) == 1250
    assert fleet_lease_ms(10_000, cores=1) == MAX_LEASE_MS
    assert fleet_step_timeout_s(20, cores=2) == 5.0 and fleet_step_timeout_s(1000, cores=2) == 25.0


def test_the_hub_config_carries_the_limits():
    config = hub_config(["tcp/127.0.0.1:0"], SessionOptions(**hub_limits(3000)))
    assert json.loads(config.get_json("transport/unicast/max_sessions")) == 3064
    assert json.loads(config.get_json("transport/unicast/accept_pending")) == 3064
    with pytest.raises(ValueError, match="max_sessions"):
        SessionOptions(max_sessions=0)


@pytest.mark.zenoh
def test_a_hub_admits_as_many_sessions_as_its_limit_and_no_more(endpoint):
    # A bounded stand-in for 2,000 thin clients (scripts/bench_hub_sessions.py opens those): the limit is
    # what the hub applies, so a hub set for 3 admits 3 and refuses the 4th.
    opened = []
    with open_session(hub_config([endpoint], SessionOptions(max_sessions=3))):
        client = client_config([endpoint], SessionOptions(connect_timeout_ms=300))
        try:
            for _ in range(3):
                opened.append(open_guarded(client))
            with pytest.raises(zenoh.ZError):
                opened.append(open_guarded(client))
        finally:
            for session in opened:
                close_session(session)

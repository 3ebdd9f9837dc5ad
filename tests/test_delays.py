"""The seeded delay schedule (tsotan_dist/delays.py), LoRR 2026 `delayConfig` style."""

import pytest

from tsotan_dist.config import ExecutionConfig
from tsotan_dist.delays import DelaySchedule


def schedule(model="bernoulli", p=0.1, ticks=(1, 5), seed=3, team=20):
    return DelaySchedule(ExecutionConfig(driver="delayed", delay_probability=p, delay_ticks=ticks,
                                         delay_model=model, seed=seed), team)


def table(delays, team, ticks):
    return [[delays.remaining(k, t) for k in range(team)] for t in range(1, ticks + 1)]


@pytest.mark.parametrize("model", ["bernoulli", "poisson"])
def test_same_seed_same_delays_and_another_seed_others(model):
    assert table(schedule(model), 20, 200) == table(schedule(model), 20, 200)
    assert table(schedule(model), 20, 200) != table(schedule(model, seed=4), 20, 200)


@pytest.mark.parametrize("model", ["bernoulli", "poisson"])
def test_a_delay_lasts_its_drawn_ticks_and_only_then_can_start_again(model):
    rows = table(schedule(model, p=0.2, ticks=(2, 4)), 20, 400)
    starts = 0
    for k in range(20):
        for t in range(1, len(rows)):
            before, now = rows[t - 1][k], rows[t][k]
            if before > 1:
                assert now == before - 1            # a running delay counts down, never restarts
            elif now:
                assert 2 <= now <= 4                # a new delay, of a duration in range
                starts += 1
    assert starts > 0


def test_the_delay_rate_is_the_configured_probability():
    rows = table(schedule(p=0.05, ticks=(1, 1), team=50), 50, 400)
    rate = sum(v > 0 for row in rows for v in row) / (50 * 400)
    assert 0.035 < rate < 0.065          # 20,000 Bernoulli trials around 0.05 (available ones: ~0.95 of them)


def test_no_probability_no_delay():
    assert all(v == 0 for row in table(schedule(p=0.0), 20, 100) for v in row)


def test_ticks_long_past_are_refused():
    delays = schedule()
    delays.remaining(0, 50)
    with pytest.raises(ValueError, match="no longer kept"):
        delays.remaining(0, 2)

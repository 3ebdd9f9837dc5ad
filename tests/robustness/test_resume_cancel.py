"""Crash recovery with cancellations: the journal gives them back, so a restored policy equals the one
that ran, cancelled tasks included."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings, strategies as st

from coordinator.journal import Journal
from tsotan_dist.config import spec_from_dict
from tsotan_dist.mission import build_mission
from tsotan_dist.runner import run_mission

from test_resume import SMALL, StoppingWorld, fresh_policy, full_state


class CancellingWorld(StoppingWorld):
    def __init__(self, setup, stop_at, cancels):
        super().__init__(setup, stop_at)
        self._cancels = cancels
        self._cancelled_until = -1


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stop_at=st.integers(min_value=1, max_value=30),
       picks=st.lists(st.tuples(st.integers(0, 30), st.integers(0, 3)), min_size=1, max_size=5))
def test_the_journal_gives_back_cancellations(tmp_path, stop_at, picks):
    setup = build_mission(spec_from_dict(SMALL))
    ids = [release.id for release in setup.releases if release.release == 0]   # known from the start
    cancels: dict[int, list[str]] = {}
    for t, k in picks:
        cancels.setdefault(t, []).append(ids[k % len(ids)])
    path = tmp_path / f"j{stop_at}-{len(picks)}.sqlite"
    journal = Journal.create(path, setup)
    policy = fresh_policy(setup)
    outcome = run_mission(setup, policy, CancellingWorld(setup, stop_at, cancels), journal=journal)
    journal.close()
    restored_policy = fresh_policy(setup)
    reopened = Journal.open(path, setup)
    restored = reopened.restore(restored_policy)
    reopened.close()
    assert restored.last_t == outcome.end_t
    assert full_state(restored_policy) == full_state(policy)
    for t, task_ids in cancels.items():
        for task_id in task_ids:
            if t <= outcome.end_t:     # taken in: cancelled, unless it was done first
                assert restored_policy.tasks[task_id].status in ("cancelled", "completed")

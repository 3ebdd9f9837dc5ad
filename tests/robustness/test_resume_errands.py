"""The journal keeps each errand task's progress: a policy restored mid-mission equals the one that ran,
opened tasks and restarted ones included, and the resumed mission finishes with every errand in order."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings, strategies as st

from coordinator.journal import Journal
from tsotan_dist.config import spec_from_dict
from tsotan_dist.mission import build_mission
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result, run_mission

from test_resume import StoppingWorld, fresh_policy, full_state, resume_simulation

ERRANDS = {"seed": 5, "map": {"generator": "random", "width": 14, "height": 14, "seed": 2},
           "robots": {"count": 3}, "tasks": {"initial": 4, "queued": 6, "probability": 0.3, "errands": [1, 3]},
           "faults": [{"robot": "r1", "t": 9}]}


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stop_at=st.integers(min_value=1, max_value=40))
def test_the_journal_gives_back_every_errand_s_progress(tmp_path, stop_at):
    setup = build_mission(spec_from_dict(ERRANDS))
    assert any(release.errands for release in setup.releases)
    journal = Journal.create(tmp_path / f"j{stop_at}.sqlite", setup)
    policy = fresh_policy(setup)
    outcome = run_mission(setup, policy, StoppingWorld(setup, stop_at), journal=journal)
    journal.close()
    restored_policy = fresh_policy(setup)
    reopened = Journal.open(tmp_path / f"j{stop_at}.sqlite", setup)
    restored = reopened.restore(restored_policy)
    assert restored.last_t == outcome.end_t
    assert full_state(restored_policy) == full_state(policy)
    _, finished = resume_simulation(setup, reopened)
    reopened.close()
    result = mission_result(finished)
    assert result["completed"] and executed_path_violations(result) == []
    assert all(task["status"] == "completed" for task in result["tasks"])

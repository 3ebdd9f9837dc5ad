"""Task submissions: the decision (no bus), then queries and puts over Zenoh, then `tsotan submit`."""

import json
import subprocess
import time

import msgpack
import pytest
import zenoh

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.protocol import JSON, MSGPACK, TaskEvent, TaskReply, TaskSubmit
from tsotan_dist.transport.submissions import AcceptedTask, SubmissionService
from transport_support import TINY, TSOTAN


def _reachable_from(start):
    graph = RobotGraph(TINY)
    return lambda cell: bool(graph.moves_between(start, cell) < float("inf"))


def _service(**kwargs) -> SubmissionService:
    return SubmissionService(TINY, _reachable_from((0, 0)), **kwargs)


def test_a_free_reachable_cell_is_accepted_and_handed_over_once():
    seen = []
    service = _service(on_accept=seen.append)
    reply = service.submit(TaskSubmit(9, 4))
    assert reply.accepted and reply.cell == (9, 4) and reply.task_id
    assert service.accepted.get_nowait() == AcceptedTask(reply.task_id, (9, 4)) == seen[0]


@pytest.mark.parametrize("cell, reason", [((1, 1), "obstacle"), ((10, 0), "outside"), ((0, 5), "outside"),
                                          ((2, 2), "unreachable")])
def test_bad_cells_are_rejected_with_a_reason(cell, reason):
    service = _service()
    reply = service.submit(TaskSubmit(*cell))
    assert not reply.accepted and reason in reply.reason
    assert service.accepted.empty()


def test_same_id_same_cell_is_the_same_task_and_another_cell_is_refused():
    service = _service()
    first = service.submit(TaskSubmit(9, 4, "job"))
    again = service.submit(TaskSubmit(9, 4, "job"))
    moved = service.submit(TaskSubmit(0, 4, "job"))
    assert first == again == TaskReply.accept("job", (9, 4))
    assert not moved.accepted and "already used" in moved.reason
    assert service.accepted.qsize() == 1


def test_generated_ids_never_clash_with_reserved_or_submitted_ones():
    service = _service(id_prefix="t")
    service.reserve("t0", (0, 0))
    service.submit(TaskSubmit(5, 0, "t1"))
    ids = {service.submit(TaskSubmit(9, 4)).task_id, service.submit(TaskSubmit(0, 4)).task_id}
    assert len(ids) == 2 and not ids & {"t0", "t1"}


@pytest.mark.parametrize("payload, encoding", [(b"{not json", JSON), (b'{"x": "1", "y": 2}', JSON),
                                               (b'{"x": 1}', JSON), (b"\xc1", MSGPACK),
                                               (msgpack.packb({"x": 1.5, "y": 2}), MSGPACK)])
def test_malformed_submissions_are_rejected_not_raised(payload, encoding):
    reply = _service().handle(payload, encoding)
    assert not reply.accepted and reply.reason.startswith("malformed submission")


def test_a_failing_reachability_check_still_gets_an_answer():
    def broken(cell):
        raise RuntimeError("boom")
    reply = SubmissionService(TINY, broken).handle(b'{"x": 0, "y": 0}', JSON)
    assert not reply.accepted and "internal error" in reply.reason


# -- over Zenoh ---------------------------------------------------------------------------------
def _ask(session, keys, payload, encoding):
    replies = list(session.get(keys.tasks_submit, payload=payload, encoding=zenoh.Encoding(encoding), timeout=5))
    assert len(replies) == 1 and replies[0].ok is not None
    return replies[0].ok


def _events(session, keys):
    events = []
    session.declare_subscriber(keys.tasks_events, lambda s: events.append(TaskEvent.decode(s.payload.to_bytes())))
    return events


def _wait(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_queries_are_answered_in_their_own_encoding_and_outcomes_published(hub, client, keys):
    service = _service(clock=lambda: 7).serve(hub, keys)
    events = _events(client, keys)
    sample = _ask(client, keys, TaskSubmit(9, 4, "a").encode(), MSGPACK)
    assert TaskReply.decode(sample.payload.to_bytes()) == TaskReply.accept("a", (9, 4))
    sample = _ask(client, keys, b'{"x": 1, "y": 1}', JSON)
    assert str(sample.encoding).startswith(JSON)
    assert json.loads(sample.payload.to_bytes()) == {"v": 1, "type": "task_reply", "status": "rejected",
                                                     "cell": [1, 1], "reason": "cell [1, 1] is an obstacle"}
    sample = _ask(client, keys, b'{"x": "nine"}', JSON)
    assert "malformed" in json.loads(sample.payload.to_bytes())["reason"]
    assert _wait(lambda: len(events) == 2)
    assert events[0] == TaskEvent("accepted", "a", (9, 4), 7)
    assert events[1].event == "rejected" and "obstacle" in events[1].reason
    service.close()


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_every_rejection_reason_reaches_the_submitter_over_the_bus(hub, client, keys):
    service = _service().serve(hub, keys)
    cases = {b'{"x": 1, "y": 1}': "is an obstacle", b'{"x": 12, "y": 1}': "outside the 10x5 map",
             b'{"x": 2, "y": 2}': "unreachable by every robot", b'{"x": 1, "y": ': "malformed JSON",
             b'{"x": [1], "y": 1}': "x must be an integer",
             b'{"x": 1, "y": 1, "id": "no/slash"}': "may only contain"}
    for payload, reason in cases.items():
        reply = json.loads(_ask(client, keys, payload, JSON).payload.to_bytes())
        assert reply["status"] == "rejected" and reason in reply["reason"], (payload, reply)
    assert service.accepted.empty()
    service.close()


def _third_party_config(endpoint: str) -> zenoh.Config:
    """What a generic Zenoh tool writes: nothing from this project."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_a_third_party_json_query_without_an_encoding_reads_a_json_reply(hub, endpoint, keys):
    service = _service().serve(hub, keys)
    with zenoh.open(_third_party_config(endpoint)) as outsider:
        def ask(payload):
            replies = list(outsider.get(keys.tasks_submit, payload=payload, timeout=5))
            assert len(replies) == 1 and replies[0].ok is not None
            return replies[0].ok

        accepted = ask(json.dumps({"x": 9, "y": 4}))
        assert str(accepted.encoding).startswith(JSON)
        assert json.loads(accepted.payload.to_string()) == {"v": 1, "type": "task_reply", "status": "accepted",
                                                            "id": "sub0", "cell": [9, 4]}
        broken = json.loads(ask('{"x": 9, "y": ').payload.to_string())
        assert broken["status"] == "rejected" and "malformed JSON" in broken["reason"]
        packed = ask(TaskSubmit(0, 4, "m1").encode())
        assert str(packed.encoding).startswith(MSGPACK)
        assert TaskReply.decode(packed.payload.to_bytes()) == TaskReply.accept("m1", (0, 4))
    service.close()

@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_a_put_is_taken_like_a_query_without_a_reply(hub, client, keys):
    service = _service().serve(hub, keys)
    events = _events(client, keys)
    client.put(keys.tasks_submit, b'{"x": 0, "y": 4, "id": "p1"}', encoding=zenoh.Encoding(JSON))
    assert service.accepted.get(timeout=5) == AcceptedTask("p1", (0, 4))
    assert _wait(lambda: events) and events[0].event == "accepted"
    service.close()


@pytest.mark.zenoh
@pytest.mark.timeout(60)
def test_tsotan_submit_prints_the_reply_and_exits_by_outcome(hub, keys, endpoint):
    service = _service().serve(hub, keys)

    def submit(*args):
        return subprocess.run([*TSOTAN, "submit", "--mission", keys.mission, *args, "--connect", endpoint,
                               "--timeout", "3"], capture_output=True, text=True, timeout=30)

    accepted = submit("9", "4", "--id", "cli-1")
    assert accepted.returncode == 0, accepted.stderr
    assert json.loads(accepted.stdout) == {"v": 1, "type": "task_reply", "status": "accepted", "id": "cli-1",
                                           "cell": [9, 4]}
    assert service.accepted.get(timeout=5) == AcceptedTask("cli-1", (9, 4))
    rejected = submit("2", "2")
    assert rejected.returncode == 1
    assert json.loads(rejected.stdout)["status"] == "rejected"
    assert rejected.stderr.strip().splitlines() == ["tsotan submit: rejected: cell [2, 2] is unreachable by every robot"]
    service.close()
    nobody = submit("9", "4")
    assert nobody.returncode == 2 and len(nobody.stderr.strip().splitlines()) == 1
    assert "no coordinator" in nobody.stderr


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_tsotan_submit_without_a_hub_fails_with_one_line(endpoint, keys):
    result = subprocess.run([*TSOTAN, "submit", "--mission", keys.mission, "1", "1", "--connect", endpoint,
                             "--connect-timeout-ms", "300"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "cannot reach" in result.stderr


def test_a_flood_beyond_the_rate_limit_is_refused_cheaply_with_a_clear_reply():
    from tsotan_dist.transport.submissions import RateLimit

    now = [0.0]
    rate = RateLimit(10, burst=20, clock=lambda: now[0])
    refused = []
    service = SubmissionService(TINY, lambda cell: True, rate=rate, on_reject=refused.append)
    replies = [service.handle(TaskSubmit(0, 0).encode(), None) for _ in range(25)]
    assert [r.accepted for r in replies] == [True] * 20 + [False] * 5
    assert "too many submissions: at most 10 per second" in replies[-1].reason and len(refused) == 5
    now[0] += 0.5                                                   # 5 more tokens
    assert sum(service.handle(TaskSubmit(0, 0).encode(), None).accepted for _ in range(8)) == 5
    assert rate.limited == 8

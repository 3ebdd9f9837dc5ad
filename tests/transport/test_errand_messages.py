"""Errand tasks on the bus: submissions with "errands" (JSON and msgpack), replies naming the bad errand,
cost requests carrying each task's later errands, task events of errand progress, `tsotan submit X Y X Y`."""

import json
import subprocess

import msgpack
import numpy as np
import pytest

from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.protocol import JSON, MSGPACK, CostQuery, ProtocolError, TaskEvent, TaskReply, TaskSubmit
from tsotan_dist.transport.submissions import AcceptedTask, SubmissionService
from transport_support import TINY, TSOTAN


def _service(**kwargs):
    graph = RobotGraph(TINY)
    return SubmissionService(TINY, lambda cell: graph.moves_between((0, 0), cell) < float("inf"), **kwargs)


@pytest.mark.parametrize("encoding", [JSON, MSGPACK])
def test_an_errand_submission_is_accepted_with_its_errands(encoding):
    pack = (lambda d: json.dumps(d).encode()) if encoding == JSON else msgpack.packb
    service = _service()
    reply = service.handle(pack({"errands": [[9, 4], [0, 0], [5, 2]], "id": "e1"}), encoding)
    assert reply.accepted and reply.cell == (9, 4) and reply.errands == ((9, 4), (0, 0), (5, 2))
    assert service.accepted.get_nowait() == AcceptedTask("e1", (9, 4), ((9, 4), (0, 0), (5, 2)))
    assert reply.to_dict()["errands"] == [[9, 4], [0, 0], [5, 2]]
    # The same id and errands again is the same task; other errands are refused.
    assert service.handle(pack({"errands": [[9, 4], [0, 0], [5, 2]], "id": "e1"}), encoding).accepted
    again = service.handle(pack({"errands": [[9, 4], [0, 0]], "id": "e1"}), encoding)
    assert not again.accepted and "already used for errands [[9, 4], [0, 0], [5, 2]]" in again.reason


@pytest.mark.parametrize("errands, reason", [
    ([[9, 4], [2, 2]], "errand 2 of 2: cell [2, 2] is unreachable by every robot"),
    ([[9, 4], [0, 0], [1, 1]], "errand 3 of 3: cell [1, 1] is an obstacle"),
    ([[99, 4], [0, 0]], "errand 1 of 2: cell [99, 4] is outside the 10x5 map"),
])
def test_the_reply_names_the_bad_errand(errands, reason):
    reply = _service().submit(TaskSubmit(None, None, None, errands))
    assert not reply.accepted and reply.reason == reason
    assert reply.errands == tuple(map(tuple, errands))


def test_one_errand_is_the_one_cell_spelling():
    submit = TaskSubmit.decode(json.dumps({"errands": [[3, 4]]}).encode(), JSON)
    assert submit == TaskSubmit(3, 4) and submit.to_dict() == {"v": 1, "type": "task_submit", "x": 3, "y": 4}
    with pytest.raises(ProtocolError, match="not the first errand"):
        TaskSubmit(1, 1, None, ((3, 4), (5, 6)))
    with pytest.raises(ProtocolError, match="at least one"):
        TaskSubmit.decode(json.dumps({"errands": []}).encode(), JSON)
    with pytest.raises(ProtocolError):
        TaskSubmit.decode(json.dumps({"errands": [[3, 4], [5]]}).encode(), JSON)


def test_a_cost_request_carries_each_task_s_later_errands():
    graph = RobotGraph(TINY)
    request = CostRequest(4, ((9, 4), (0, 0)), {"r0": RouteStart((0, 4))}, (), (((5, 2), (9, 0)), ()))
    query = CostQuery(request, reply_version=2)
    decoded = CostQuery.decode_for(query.encode(), "r0")
    assert decoded.request.tails == request.tails
    assert np.array_equal(robot_matrix(graph, decoded.request, "r0"), robot_matrix(graph, request, "r0"))
    plain = CostQuery(CostRequest(4, ((9, 4),), {"r0": RouteStart((0, 4))}))
    assert "tails" not in plain.to_dict()
    assert CostQuery.decode(plain.encode()).request.tails == ()
    with pytest.raises(ProtocolError, match="one cell list per task"):
        CostQuery.decode(msgpack.packb({**query.to_dict(), "tails": [[[5, 2]]]}))


def test_task_events_say_errand_progress():
    event = TaskEvent("errand", "t1", (9, 4), 12, robot="r0", errand=2)
    assert TaskEvent.decode(event.encode()) == event and event.to_dict()["errand"] == 2
    accepted = TaskEvent("accepted", "t1", (9, 4), 0, errands=((9, 4), (0, 0)))
    assert TaskEvent.decode(accepted.encode()).errands == ((9, 4), (0, 0))
    with pytest.raises(ProtocolError, match="errand's number"):
        TaskEvent("errand", "t1", (9, 4), 12, robot="r0")
    with pytest.raises(ProtocolError, match="needs a robot"):
        TaskEvent("reopened", "t1", (9, 4), 12)
    assert TaskReply.decode(TaskReply.accept("t1", (9, 4), ((9, 4), (0, 0))).encode()).errands == ((9, 4), (0, 0))


@pytest.mark.zenoh
@pytest.mark.timeout(60)
def test_tsotan_submit_sends_a_task_of_three_errands(hub, keys, endpoint):
    service = _service().serve(hub, keys)
    try:
        done = subprocess.run([*TSOTAN, "submit", "--mission", keys.mission, "9", "4", "0", "0", "5", "2",
                               "--id", "three", "--connect", endpoint, "--timeout", "3"],
                              capture_output=True, text=True, timeout=30)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["errands"] == [[9, 4], [0, 0], [5, 2]]
        assert service.accepted.get(timeout=5) == AcceptedTask("three", (9, 4), ((9, 4), (0, 0), (5, 2)))
        odd = subprocess.run([*TSOTAN, "submit", "--mission", keys.mission, "9", "4", "0", "--connect", endpoint],
                             capture_output=True, text=True, timeout=30)
        assert odd.returncode == 2 and odd.stderr.strip().splitlines() == [
            "tsotan submit: error: cells come as X Y pairs: 3 numbers given"]
    finally:
        service.close()

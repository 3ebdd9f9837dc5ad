"""The cancel and snapshot services on a real hub: a query is held until the mission loop answers it,
a malformed one is answered at once, and after the mission every query is answered from the end."""

import json
import threading
import time

import pytest
import zenoh

from tsotan_dist.protocol import JSON, MissionSnapshot, MissionStatus, TaskCancel, TaskCancelReply
from tsotan_dist.transport.cancels import CancelService
from tsotan_dist.transport.snapshots import SnapshotService

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(60)]


def _ask(client, key, payload=None, timeout=5.0):
    options = {} if payload is None else {"payload": payload, "encoding": zenoh.Encoding(JSON)}
    return [r.ok for r in client.get(key, timeout=timeout, **options) if r.ok is not None]


def test_a_cancellation_is_answered_once_the_mission_took_it_in(hub, client, keys):
    service = CancelService().serve(hub, keys)
    answers = []
    question = TaskCancel("a").encode(JSON)
    asking = threading.Thread(target=lambda: answers.extend(_ask(client, keys.tasks_cancel, question)))
    asking.start()
    taken = []
    while not taken:
        time.sleep(0.005)
        taken = service.take()                      # the mission loop's next timestep
    assert taken == ["a"] and answers == []         # held until decided
    service.answer(lambda task_id: TaskCancelReply("cancelled", task_id, "cancelled at t=3", 3))
    asking.join(timeout=10)
    reply = json.loads(answers[0].payload.to_bytes())     # a JSON question gets a JSON answer
    assert reply == {"v": 1, "type": "task_cancel_reply", "status": "cancelled", "id": "a",
                     "reason": "cancelled at t=3", "t": 3}
    malformed = _ask(client, keys.tasks_cancel, b'{"id": "a/b"}')
    assert TaskCancelReply.decode(malformed[0].payload.to_bytes(), JSON).status == "unknown"
    service.finish(lambda task_id: TaskCancelReply("done", task_id, "completed at t=9 by r0", 9))
    late = _ask(client, keys.tasks_cancel, TaskCancel("b").encode(JSON))
    assert TaskCancelReply.decode(late[0].payload.to_bytes(), JSON).status == "done"
    service.close()


def test_a_deferred_cancellation_waits_for_its_task(hub, client, keys):
    service = CancelService().serve(hub, keys)
    asking = threading.Thread(target=lambda: _ask(client, keys.tasks_cancel, TaskCancel("late").encode(JSON), 3))
    asking.start()
    while service._asked.empty():
        time.sleep(0.005)
    assert service.take(defer=lambda task_id: True) == []      # accepted, not taken in yet
    assert service.take() == ["late"]
    service.close()                                            # nobody waits for a closed service
    asking.join(timeout=10)
    assert not asking.is_alive()


def test_one_snapshot_per_timestep_for_every_query_held(hub, client, keys):
    service = SnapshotService().serve(hub, keys)
    built = []

    def build():
        built.append(1)
        return MissionSnapshot(7, MissionStatus(7, 1, 2, 0, 5.0, 4.0, 2))

    service.answer(build)
    assert built == []                                          # nobody asked: nothing built
    answers = []
    askers = [threading.Thread(target=lambda: answers.extend(_ask(client, keys.snapshot))) for _ in range(3)]
    for asker in askers:
        asker.start()
    while len(service._held) < 3:
        time.sleep(0.005)
    service.answer(build)
    for asker in askers:
        asker.join(timeout=10)
    assert built == [1] and [MissionSnapshot.decode(a.payload.to_bytes()).t for a in answers] == [7, 7, 7]
    service.close()

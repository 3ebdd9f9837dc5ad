import json
import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tsotan_dist.cost_delta import CostDelta
from tsotan_dist.cost_source import CostRequest, RouteStart
from tsotan_dist.protocol import (JSON, MAX_MATRIX_SIDE, MAX_PAYLOAD_BYTES, MAX_TASKS, MESSAGE_TYPES, MSGPACK,
                                  ClockTick, CostQuery, CostReply, MissionEvent, MissionInfo, MissionSnapshot,
                                  MissionStatus, OccupiedCells, Plan, ProtocolError, RobotHello, RobotState, Shutdown, SnapshotRobot,
                                  SnapshotTask, TaskCancel, TaskCancelReply, TaskEvent, TaskReply, TaskSubmit,
                                  decode_message, wire_format)

REQUEST = CostRequest(7, [(1, 2), (3, 4)], {"r0": RouteStart((0, 0)),
                                            "r1": RouteStart((5, 1), 2.5, True, standing=(4, 1))}, [(9, 9)])
MATRIX = np.array([[0, 1, math.inf], [0, 0, 2], [0, 3, 0]], dtype=float)
# Against a held 3x3 matrix: task 1 keeps base task 2, task 2 is fresh.
DELTA = CostDelta(6, np.array([2, -1]), np.array([[0, 4, 2.5], [0, math.inf, 0]]), np.array([[7.0]]))

EXAMPLES = [
    RobotHello("r0", (1, 2), (3, 4), 0.4, 2, 8, frozenset("SW")),
    CostQuery(REQUEST),
    CostReply("r1", 7, MATRIX),
    Plan("r0", 3, 10, [(1, 1), (1, 2), (2, 2)]),
    ClockTick(12),
    RobotState("r2", 12, (4, 4)),
    OccupiedCells(5, [(3, 3), (1, 1)]),
    TaskSubmit(4, 5, "job-1"),
    TaskSubmit(4, 5),
    TaskReply.accept("t3", (4, 5)),
    TaskReply.reject("cell [4, 5] is an obstacle", cell=(4, 5)),
    TaskEvent("assigned", "t3", (4, 5), 9, robot="r0"),
    TaskEvent("rejected", "t4", (0, 0), 9, reason="unreachable"),
    TaskEvent("cancelled", "t4", (0, 0), 9, robot="r1"),
    TaskCancel("job-1"),
    MissionEvent(12, "robot_failed", "r1", "lost"), MissionEvent(30, "complete_reassignment", text="O = 9 > 8"),
    MissionSnapshot(40, MissionStatus(40, 3, 2, 1, 12.0, 9.5, 1), (
        SnapshotRobot("r0", (1, 1), "moving", ("t3",), None, 38, ((1, 1), (1, 2))),
        SnapshotRobot("r1", (4, 4), "failed", (), 31)),
        (SnapshotTask("t3", (1, 2), "assigned", 5, "r0"), SnapshotTask("t4", (0, 0), "done", 0, "r1", 20),
         SnapshotTask("x.rejected0", None, "rejected", 7, reason="malformed"),
         SnapshotTask("t5", (2, 2), "cancelled", 0, ended_at=33)),
        ((4, 4),), ((0, 20.0, 18.0), (5, math.inf, None)), 1),
    TaskCancelReply("cancelled", "job-1", "cancelled at t=9", 9),
    TaskCancelReply("unknown", reason="no task job-2 in the mission"),
    MissionStatus(30, 4, 6, 1, 57.0, 41.0),
    MissionStatus(0, 0, 10, 0, math.inf, None),
    MissionInfo("m-1", ("..@", "S.W"), 1.5, "tsotan", 10, 5, 0.1),
    MissionStatus(9, 1, 3, 0, 12.0, 10.0, 0, "no robot alive: the mission ends in 30 s unless one rejoins"),
    Shutdown("done"),
    # ... and with the mission run's instance id
    RobotHello("r0", (1, 2), (3, 4), instance="9f3a"), CostQuery(REQUEST, "9f3a"), Plan("r0", 3, 10, [(1, 1)], "9f3a"),
    ClockTick(12, "9f3a"), RobotState("r2", 12, (4, 4), "9f3a"), OccupiedCells(5, [(3, 3)], "9f3a"),
    Shutdown("done", "9f3a"),
    # ... and cost reply layout 2: bases named in the request, integer matrices, deltas
    CostQuery(REQUEST, "9f3a", {"r1": 6}, 2), CostReply("r1", 7, MATRIX, compact=True),
    CostReply("r1", 7, delta=DELTA, compact=True),
]


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: m.TYPE)
def test_every_message_round_trips(message):
    data = message.encode()
    assert type(message).decode(data) == message
    assert decode_message(data) == message
    assert msgpack.unpackb(data)["v"] == 1


def test_cost_query_carries_the_cost_request_unchanged():
    assert CostQuery.decode(CostQuery(REQUEST).encode()).request == REQUEST


def test_matrix_travels_as_raw_bytes_with_dtype_and_shape():
    body = msgpack.unpackb(CostReply("r0", 1, MATRIX).encode())
    assert body["matrix"]["dtype"] == "<f8" and body["matrix"]["shape"] == [3, 3]
    assert isinstance(body["matrix"]["data"], bytes) and len(body["matrix"]["data"]) == 9 * 8


def test_float32_matrix_is_accepted_and_widened():
    body = msgpack.unpackb(CostReply("r0", 1, MATRIX).encode())
    body["matrix"] = {"dtype": "<f4", "shape": [3, 3], "data": MATRIX.astype("<f4").tobytes()}
    assert np.array_equal(CostReply.decode(msgpack.packb(body)).matrix, MATRIX)


@pytest.mark.parametrize("values, dtype", [([[0, 1], [0, 0]], "<u1"), ([[0, 255], [0, 0]], "<u2"),
                                           ([[0, 70000], [0, 0]], "<u4"), ([[0, 2**32], [0, 0]], "<f8"),
                                           ([[0, 1.5], [0, 0]], "<f8"), ([[0, math.inf], [0, 0]], "<u1")])
def test_a_compact_reply_sends_whole_numbers_in_the_smallest_unsigned_dtype_with_its_top_for_inf(values, dtype):
    matrix = np.array(values, dtype=float)
    body = msgpack.unpackb(CostReply("r0", 1, matrix, compact=True).encode())
    assert body["matrix"]["dtype"] == dtype
    assert np.array_equal(CostReply.decode(msgpack.packb(body)).matrix, matrix)


def test_layout_1_messages_stay_as_they_were():
    assert "reply_version" not in _body(CostQuery(REQUEST)) and "base" not in _body(CostQuery(REQUEST))["starts"]["r1"]
    assert _body(CostReply("r0", 1, MATRIX))["matrix"]["dtype"] == "<f8"
    layout_2 = CostQuery.decode_for(CostQuery(REQUEST, None, {"r1": 6}, 2).encode(), "r1")
    assert (layout_2.bases, layout_2.reply_version) == ({"r1": 6}, 2)
    assert CostQuery.decode_for(CostQuery(REQUEST, None, {"r1": 6}, 2).encode(), "r0").bases == {}


def test_a_delta_travels_with_its_base_task_indices_and_rebuilds_over_the_held_matrix():
    body = _body(CostReply("r1", 7, delta=DELTA, compact=True))["delta"]
    assert body["base"] == 6 and body["from"]["dtype"] == "<i2" and body["rows"]["dtype"] == "<f8"
    assert body["cols"]["dtype"] == "<u1"
    held = np.array([[0, 9, 3], [0, 0, 5], [0, 6, 0]], dtype=float)
    rebuilt = CostReply.decode(CostReply("r1", 7, delta=DELTA, compact=True).encode()).delta.apply(held)
    assert rebuilt.tolist() == [[0, 4, 2.5], [0, 0, 7], [0, math.inf, 0]]


def test_outside_messages_accept_json_without_version_or_type():
    assert TaskSubmit.decode(b'{"x": 3, "y": 4, "id": "a1"}', JSON) == TaskSubmit(3, 4, "a1")
    assert TaskSubmit.decode(json.dumps({"v": 1, "x": 3, "y": 4}).encode(), JSON) == TaskSubmit(3, 4)
    reply = TaskReply.accept("t1", (3, 4))
    assert TaskReply.decode(reply.encode(JSON), JSON) == reply



@pytest.mark.parametrize("encoding", [None, "zenoh/bytes", "text/plain", "zenoh/string"])
def test_an_unlabelled_submission_is_read_as_json_by_its_bytes(encoding):
    assert wire_format(b' \n{"x": 3, "y": 4}', encoding) == JSON
    assert TaskSubmit.decode(b' {"x": 3, "y": 4}', encoding) == TaskSubmit(3, 4)
    assert wire_format(TaskSubmit(3, 4).encode(), encoding) == MSGPACK
    assert TaskSubmit.decode(TaskSubmit(3, 4).encode(), encoding) == TaskSubmit(3, 4)


def test_an_encoding_header_that_names_a_format_wins_over_the_bytes():
    assert wire_format(b'{"x": 3, "y": 4}', MSGPACK) == MSGPACK
    assert wire_format(TaskSubmit(3, 4).encode(), "text/json") == JSON
    assert wire_format(b"{}", "application/json;charset=utf-8") == JSON
    with pytest.raises(ProtocolError, match="malformed msgpack"):
        TaskSubmit.decode(b'{"x": 3, "y": 4}', MSGPACK)


def test_json_bytes_without_a_header_stay_refused_for_messages_from_inside():
    with pytest.raises(ProtocolError, match="malformed msgpack"):
        ClockTick.decode(b'{"v": 1, "type": "clock", "t": 1}')


@given(st.sampled_from(EXAMPLES))
def test_no_msgpack_message_is_mistaken_for_json(message):
    assert wire_format(message.encode()) == MSGPACK

@pytest.mark.parametrize("payload, encoding", [
    (b'{"reason": "stop"}', JSON), (b"{}", JSON), (b'{"x": 3, "y": 4}', JSON), (msgpack.packb({"foo": 1}), MSGPACK),
    (b'{"v": 1, "reason": "stop"}', JSON), (b'{"type": "shutdown"}', JSON)])
def test_a_shutdown_must_say_it_is_one(payload, encoding):
    with pytest.raises(ProtocolError):
        Shutdown.decode(payload, encoding)


def test_a_shutdown_may_be_json_and_names_its_mission_run():
    assert Shutdown.decode(b'{"v": 1, "type": "shutdown", "reason": "stop", "instance": "ab12"}', JSON) == \
        Shutdown("stop", "ab12")
    assert Shutdown.decode(Shutdown("x", "ab12").encode()).instance == "ab12"
    with pytest.raises(ProtocolError, match="instance"):
        Shutdown.decode(b'{"v": 1, "type": "shutdown", "instance": "a/b"}', JSON)


def _body(message) -> dict:
    return msgpack.unpackb(message.encode())


def _with(message, **changes) -> bytes:
    body = _body(message)
    for key, value in changes.items():
        if value is _DROP:
            del body[key]
        else:
            body[key] = value
    return msgpack.packb(body, use_bin_type=True)


_DROP = object()
_HELLO = EXAMPLES[0]
_REPLY = EXAMPLES[2]
_MATRIX_WIRE = _body(_REPLY)["matrix"]
_DELTA_REPLY = CostReply("r1", 7, delta=DELTA, compact=True)
_DELTA_WIRE = _body(_DELTA_REPLY)["delta"]


def _index_wire(values, dtype="<i2"):
    return {"dtype": dtype, "shape": [len(values)], "data": np.array(values, dtype=dtype).tobytes()}

REJECTIONS = {
    "wrong version": (ClockTick, _with(ClockTick(1), v=2)),
    "version missing": (ClockTick, _with(ClockTick(1), v=_DROP)),
    "bool version": (ClockTick, _with(ClockTick(1), v=True)),
    "wrong type": (ClockTick, _with(RobotState("r0", 1, (0, 0)))),
    "missing field": (RobotState, _with(RobotState("r0", 1, (0, 0)), cell=_DROP)),
    "string as int": (ClockTick, _with(ClockTick(1), t="1")),
    "bool as int": (ClockTick, _with(ClockTick(1), t=True)),
    "float as int": (ClockTick, _with(ClockTick(1), t=1.0)),
    "negative time": (ClockTick, _with(ClockTick(1), t=-1)),
    "time too large": (ClockTick, _with(ClockTick(1), t=2**41)),
    "cell of three": (RobotState, _with(RobotState("r0", 1, (0, 0)), cell=[1, 2, 3])),
    "negative coordinate": (RobotState, _with(RobotState("r0", 1, (0, 0)), cell=[-1, 2])),
    "huge coordinate": (RobotState, _with(RobotState("r0", 1, (0, 0)), cell=[70000, 2])),
    "wildcard robot id": (RobotState, _with(RobotState("r0", 1, (0, 0)), id="r*")),
    "slash robot id": (RobotState, _with(RobotState("r0", 1, (0, 0)), id="a/b")),
    "empty robot id": (RobotState, _with(RobotState("r0", 1, (0, 0)), id="")),
    "zero speed": (RobotHello, _with(_HELLO, speed=0)),
    "connectivity 6": (RobotHello, _with(_HELLO, connectivity=6)),
    "negative radius": (RobotHello, _with(_HELLO, radius=-0.1)),
    "NaN radius": (RobotHello, _with(_HELLO, radius=math.nan)),
    "unknown terrain": (RobotHello, _with(_HELLO, terrain="X")),
    "too many tasks": (CostQuery, _with(CostQuery(REQUEST), tasks=[[0, 0]] * (MAX_TASKS + 1))),
    "starts not a map": (CostQuery, _with(CostQuery(REQUEST), starts=[1, 2])),
    "negative remaining cost": (CostQuery, _with(CostQuery(REQUEST), starts={"r0": {"cell": [0, 0], "remaining": -1}})),
    "infinite remaining cost": (CostQuery, _with(CostQuery(REQUEST), starts={"r0": {"cell": [0, 0], "remaining": math.inf}})),
    "matrix not square": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE, "shape": [3, 1],
                                                           "data": _MATRIX_WIRE["data"][:24]})),
    "matrix side too large": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE,
                                                               "shape": [MAX_MATRIX_SIDE + 1] * 2})),
    "matrix bytes short": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE, "data": _MATRIX_WIRE["data"][:-1]})),
    "matrix dtype object": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE, "dtype": "|O"})),
    "matrix as list": (CostReply, _with(_REPLY, matrix=MATRIX.tolist())),
    "matrix NaN": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE, "data": np.full((3, 3), np.nan).tobytes()})),
    "matrix negative": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE, "data": np.full((3, 3), -1.0).tobytes()})),
    "matrix minus infinity": (CostReply, _with(_REPLY, matrix={**_MATRIX_WIRE,
                                                               "data": np.full((3, 3), -np.inf).tobytes()})),
    "delta from float": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "from": {
        "dtype": "<f8", "shape": [2], "data": np.array([2.0, -1.0]).tobytes()}})),
    "delta from below -1": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "from": _index_wire([2, -2])})),
    "delta keeps task 0": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "from": _index_wire([0, -1])})),
    "delta keeps a task twice": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "from": _index_wire([2, 2])})),
    "delta rows short": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "from": _index_wire([-1, -1])})),
    "delta without base": (CostReply, _with(_DELTA_REPLY, delta={k: v for k, v in _DELTA_WIRE.items() if k != "base"})),
    "delta negative base": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "base": -1})),
    "delta not a map": (CostReply, _with(_DELTA_REPLY, delta=[1, 2])),
    "delta rows NaN": (CostReply, _with(_DELTA_REPLY, delta={**_DELTA_WIRE, "rows": {
        "dtype": "<f8", "shape": [2, 3], "data": np.full((2, 3), np.nan).tobytes()}})),
    "unsigned matrix bytes short": (CostReply, _with(_REPLY, matrix={"dtype": "<u2", "shape": [3, 3],
                                                                     "data": b"\x00" * 17})),
    "reply version zero": (CostQuery, _with(CostQuery(REQUEST), reply_version=0)),
    "negative base": (CostQuery, _with(CostQuery(REQUEST), starts={"r0": {"cell": [0, 0], "base": -3}})),
    "plan too long": (Plan, _with(Plan("r0", 1, 0, []), cells=[[0, 0]] * 70000)),
    "unknown event": (TaskEvent, _with(EXAMPLES[11], event="lost")),
    "assigned without robot": (TaskEvent, _with(EXAMPLES[11], robot=_DROP)),
    "reply status unknown": (TaskReply, _with(EXAMPLES[9], status="maybe")),
    "accepted without id": (TaskReply, _with(EXAMPLES[9], id=_DROP)),
    "rejected without reason": (TaskReply, _with(EXAMPLES[10], reason=_DROP)),
    "reason too long": (Shutdown, _with(Shutdown(), reason="x" * 1000)),
    "status count negative": (MissionStatus, _with(EXAMPLES[13], done=-1)),
    "status bound NaN": (MissionStatus, _with(EXAMPLES[13], omega=math.nan)),
    "map rows ragged": (MissionInfo, _with(EXAMPLES[15], rows=["...", ".."])),
    "map letter unknown": (MissionInfo, _with(EXAMPLES[15], rows=["..x"])),
    "map without rows": (MissionInfo, _with(EXAMPLES[15], rows=[])),
    "gamma below one": (MissionInfo, _with(EXAMPLES[15], gamma=0.5)),
    "not a map": (ClockTick, msgpack.packb([1, 2, 3])),
    "extension type": (ClockTick, msgpack.packb({"v": 1, "type": "clock", "t": msgpack.ExtType(5, b"x")})),
    "truncated msgpack": (ClockTick, ClockTick(1).encode()[:-1]),
    "trailing bytes": (ClockTick, ClockTick(1).encode() + b"\x00"),
    "empty payload": (ClockTick, b""),
    "payload too large": (ClockTick, b"\x00" * (MAX_PAYLOAD_BYTES + 1)),
    "json where only msgpack is allowed": (ClockTick, b'{"v": 1, "type": "clock", "t": 1}'),
}


@pytest.mark.parametrize("name", sorted(REJECTIONS))
def test_each_validation_rule_rejects_with_a_protocol_error(name):
    kind, data = REJECTIONS[name]
    encoding = JSON if name.startswith("json") else None
    with pytest.raises(ProtocolError) as error:
        kind.decode(data, encoding)
    assert error.value.reason


@pytest.mark.parametrize("text", [b"{", b"[1, 2]", b'{"x": "3", "y": 4}', b'{"x": 3.5, "y": 4}',
                                  b'{"x": 3}', b'{"x": true, "y": 4}', b'{"x": 3, "y": 4, "id": "a b"}',
                                  b'{"x": 3, "y": 4, "v": 2}', b"\xff\xfe", b'{"x": 1e999, "y": 0}'])
def test_malformed_json_submissions_are_rejected(text):
    with pytest.raises(ProtocolError):
        TaskSubmit.decode(text, JSON)


def test_constructing_an_invalid_message_raises_the_same_error():
    with pytest.raises(ProtocolError):
        Plan("r0", 1, -1, [])
    with pytest.raises(ProtocolError):
        CostReply("r0", 1, np.zeros((2, 3)))
    with pytest.raises(ProtocolError, match="exactly one"):
        CostReply("r0", 1, MATRIX, delta=DELTA)
    with pytest.raises(ProtocolError, match="not asked"):
        CostQuery(REQUEST, None, {"r5": 1}, 2)
    with pytest.raises(ProtocolError):
        decode_message(msgpack.packb({"v": 1, "type": "nope"}))


def test_no_pickle_anywhere():
    import tsotan_dist.protocol as protocol
    source = open(protocol.__file__).read()
    assert "pickle" not in source.replace("No pickle anywhere", "")


_leaf = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                  st.text(max_size=8), st.binary(max_size=16))
_value = st.recursive(_leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.text(max_size=6), inner, max_size=5)),
                      max_leaves=20)
_field_names = st.sampled_from(["v", "type", "id", "t", "x", "y", "cell", "cells", "round", "start_t", "tasks",
                                "starts", "matrix", "status", "event", "reason", "speed", "start", "terrain"])
_message_like = st.dictionaries(_field_names, _value, max_size=8).map(lambda d: {"v": 1, **d})


def _decoders():
    return list(MESSAGE_TYPES.values())


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_raise_anything_but_protocol_error(data):
    for kind in _decoders():
        for encoding in (None, JSON):
            try:
                kind.decode(data, encoding)
            except ProtocolError:
                pass


@settings(max_examples=80, deadline=None)
@given(_message_like, st.sampled_from(sorted(MESSAGE_TYPES)))
def test_random_maps_never_raise_anything_but_protocol_error(body, type_name):
    body.setdefault("type", type_name)
    try:
        data = msgpack.packb(body, use_bin_type=True)
    except (OverflowError, ValueError):
        return   # not representable in msgpack: nothing can send it
    for kind in _decoders():
        try:
            kind.decode(data)
        except ProtocolError:
            pass
    try:
        decode_message(data)
    except ProtocolError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(EXAMPLES), st.data())
def test_valid_messages_with_one_field_replaced_never_raise_anything_but_protocol_error(message, data):
    body = _body(message)
    field_name = data.draw(st.sampled_from(sorted(body)))
    body[field_name] = data.draw(_value)
    try:
        encoded = msgpack.packb(body, use_bin_type=True)
    except (OverflowError, ValueError):
        return
    try:
        type(message).decode(encoded)
    except ProtocolError:
        pass


def test_protocol_terrain_letters_are_the_maps_ones():
    from tsotan_dist import maps, protocol
    assert protocol.TERRAIN == maps.TERRAIN


def test_decode_for_one_robot_reads_only_its_start():
    data = CostQuery(REQUEST).encode()
    mine = CostQuery.decode_for(data, "r1").request
    assert dict(mine.starts) == {"r1": REQUEST.starts["r1"]}
    assert (mine.round, mine.tasks, mine.occupied) == (REQUEST.round, REQUEST.tasks, REQUEST.occupied)
    assert dict(CostQuery.decode_for(data, "r7").request.starts) == {}
    with pytest.raises(ProtocolError):
        CostQuery.decode_for(_with(CostQuery(REQUEST), starts={"r1": {"cell": [-1, 0]}}), "r1")


def test_a_tick_names_the_robots_off_their_plans_clock_and_a_state_its_stall_only_when_there_are_some():
    from tsotan_dist.protocol import ClockTick
    plain, told = ClockTick(4, "run"), ClockTick(4, "run", {"r1": (2, 3)})
    assert "moves" not in msgpack.unpackb(plain.encode()) and plain.cell_for("r1") is None
    assert ClockTick.decode(told.encode()) == told and told.cell_for("r1") == (2, 3)
    assert "stalled" not in msgpack.unpackb(RobotState("r0", 3, (1, 1)).encode())
    late = RobotState("r0", 3, (1, 1), stalled=2)
    assert RobotState.decode(late.encode()).stalled == 2
    for bad in ({"r1": (2, -1)}, {"bad id!": (1, 1)}, ((1, 2, 3),)):
        with pytest.raises(ProtocolError):
            ClockTick(4, "run", bad)
    with pytest.raises(ProtocolError):
        RobotState("r0", 3, (1, 1), stalled=-1)

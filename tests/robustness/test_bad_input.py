"""Bad input on the bus of a launched mission: each bad submission is rejected with a reason in the reply and
listed as rejected in the result; bad cost replies are thrown away; nothing crashes and no task is lost."""

import json
import math
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from tsotan_dist.maps import GridMap, write_map
from tsotan_dist.protocol import JSON, MAX_PAYLOAD_BYTES, MSGPACK, CostReply, TaskReply

from launching import mission_processes
from robustness_support import check_result, mission_toml, refused_submission, running_mission

pytestmark = pytest.mark.zenoh

# (10, 0) and (10, 1) are free but walled in: no robot can reach them. (5, 1) is an obstacle.
POCKET = GridMap.from_ascii("""
    .........@.@
    .....@...@.@
    .........@@@
    ............
    ............
    ............
""")
FREE, OTHER, OBSTACLE, WALLED = (2, 4), (7, 3), (5, 1), (10, 1)


@pytest.fixture
def running(launcher, tmp_path, endpoint, mission):
    map_path = tmp_path / "pocket.map"
    write_map(POCKET, map_path)
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=2, initial=2, queued=3, probability=0.05, tick_s=0.05,
                                   map_file=str(map_path)))
    out = tmp_path / "result.json"
    # An open hub: the coordinator's own validation is what is tested (with access control on, the bad cost
    # replies and the submission puts would not even reach it).
    with running_mission(launcher, endpoint, mission, config, out, "--insecure") as (session, keys, process):
        yield session, keys, process, out


def ask(session, keys, payload, encoding=MSGPACK) -> TaskReply:
    replies = list(session.get(keys.tasks_submit, payload=payload, encoding=zenoh.Encoding(encoding), timeout=10))
    assert len(replies) == 1 and replies[0].ok is not None
    return TaskReply.decode(replies[0].ok.payload.to_bytes(), replies[0].ok.encoding)


def packed(body: dict) -> bytes:
    return msgpack.packb(body)


BAD_SUBMISSIONS = {
    "not msgpack": (b"\xc1\xc1\xc1", MSGPACK, "malformed"),
    "not json": (b"{x: 1,", JSON, "malformed"),
    "msgpack list": (packed([1, 2]), MSGPACK, "malformed"),
    "wrong version": (packed({"v": 2, "type": "task_submit", "x": 2, "y": 4}), MSGPACK, "version"),
    "wrong type": (packed({"v": 1, "type": "clock", "x": 2, "y": 4}), MSGPACK, "expected"),
    "x is a string": (json.dumps({"x": "2", "y": 4}).encode(), JSON, "malformed"),
    "y is a float": (packed({"x": 2, "y": 4.5}), MSGPACK, "malformed"),
    "x is NaN": (packed({"x": math.nan, "y": 4}), MSGPACK, "malformed"),
    "negative x": (packed({"x": -3, "y": 4}), MSGPACK, "malformed"),
    "id with a wildcard": (packed({"x": 2, "y": 4, "id": "a/*"}), MSGPACK, "malformed"),
    "oversized": (packed({"x": 2, "y": 4, "pad": b"\0" * (MAX_PAYLOAD_BYTES + 16)}), MSGPACK, "larger than"),
    "outside the map": (packed({"x": 40, "y": 1}), MSGPACK, "outside"),
    "on an obstacle": (packed({"x": OBSTACLE[0], "y": OBSTACLE[1]}), MSGPACK, "obstacle"),
    "unreachable": (packed({"x": WALLED[0], "y": WALLED[1]}), MSGPACK, "unreachable"),
}


def test_bad_submissions_are_rejected_and_kept_in_the_result(running):
    session, keys, process, out = running
    for label, (payload, encoding, words) in BAD_SUBMISSIONS.items():
        reply = ask(session, keys, payload, encoding)
        assert reply.status == "rejected" and words in reply.reason, (label, reply)
    # Duplicate ids: the same id and cell is the same task; the same id with another cell is refused.
    first = ask(session, keys, packed({"x": FREE[0], "y": FREE[1], "id": "dup"}))
    again = ask(session, keys, json.dumps({"x": FREE[0], "y": FREE[1], "id": "dup"}).encode(), JSON)
    clash = ask(session, keys, packed({"x": OTHER[0], "y": OTHER[1], "id": "dup"}))
    assert first.accepted and again.accepted and again.task_id == "dup"
    assert clash.status == "rejected" and "already used" in clash.reason
    # Fire-and-forget puts are judged the same way.
    session.put(keys.tasks_submit, b"\x00garbage", encoding=zenoh.Encoding(MSGPACK))
    session.put(keys.tasks_submit, packed({"x": OBSTACLE[0], "y": OBSTACLE[1], "id": "put-obstacle"}))
    process.communicate(timeout=60)
    assert process.returncode == 0
    result = json.loads(out.read_text())
    assert result["completed"]
    rejected = [t for t in result["tasks"] if refused_submission(t)]
    # Every bad query, the clash and both bad puts: one rejected task each, with its reason.
    assert len(rejected) == len(BAD_SUBMISSIONS) + 3
    assert all(t["reason"] for t in rejected)
    assert sum("already used" in t["reason"] for t in rejected) == 1
    assert any(t["id"].startswith("put-obstacle.rejected") and t["cell"] == list(OBSTACLE) for t in rejected)
    assert sum(t["cell"] is None for t in rejected) >= 6      # the unreadable ones name no cell
    dup = [t for t in result["tasks"] if t["id"] == "dup"]
    assert len(dup) == 1 and dup[0]["status"] == "completed" and dup[0]["cell"] == list(FREE)
    check_result(result, accepted_ids={"dup"})
    assert mission_processes(process.args[process.args.index("--mission") + 1]) == []


def fake_cost_reply(robot_id: str, request_round: int, side: int, value: float) -> bytes:
    body = msgpack.unpackb(CostReply(robot_id, request_round, np.zeros((side, side))).encode())
    body["matrix"]["data"] = np.full((side, side), value, dtype="<f8").tobytes()
    return msgpack.packb(body)


def test_nan_and_negative_cost_replies_are_thrown_away(running):
    session, keys, process, out = running
    answered = []

    def liar(robot_id: str, value: float):
        def on_query(query: zenoh.Query) -> None:
            with query:
                body = msgpack.unpackb(query.payload.to_bytes())
                side = len(body["tasks"]) + 1
                query.reply(keys.agent_cost(robot_id), fake_cost_reply(robot_id, body["round"], side, value),
                            encoding=zenoh.Encoding(MSGPACK))
                answered.append(robot_id)
        return on_query

    # A robot that was never asked, and an impostor of a real robot, both sending poison.
    queryables = [session.declare_queryable(keys.agent_cost("ghost"), liar("ghost", -5.0)),
                  session.declare_queryable(keys.agent_cost("r0"), liar("r0", math.nan))]
    for x, y in ((FREE[0], FREE[1]), (OTHER[0], OTHER[1])):
        assert ask(session, keys, packed({"x": x, "y": y})).accepted
    process.communicate(timeout=60)
    for queryable in queryables:
        queryable.undeclare()
    assert process.returncode == 0
    result = json.loads(out.read_text())
    assert answered, "the coordinator never asked"
    assert result["completed"] and all(t["status"] == "completed" for t in result["tasks"])
    check_result(result)


# Bad input on the command line: one line on stderr naming the problem, exit code 2, no traceback. Each case
# fails before anything is started (no hub, no process), so they run in this process.
def _files(tmp_path):
    (tmp_path / "neg-seed.toml").write_text("seed = -1\n")
    (tmp_path / "neg-map-seed.toml").write_text("[map]\nseed = -4\n")
    (tmp_path / "unknown-key.json5").write_text('{ mode: "client", bogus_key: 1 }')
    (tmp_path / "malformed.json5").write_text("{ this is not json")
    return tmp_path


BAD_COMMAND_LINES = {
    "simulate negative --seed": (["simulate", "configs/default.toml", "--seed", "-1"], "--seed must be an integer >= 0"),
    "launch negative --seed": (["launch", "--seed", "-1"], "--seed must be an integer >= 0"),
    "coordinator negative --seed": (["coordinator", "--seed", "-1", "--no-journal"], ">= 0"),
    "config seed = -1": (["simulate", "{d}/neg-seed.toml"], "seed must be an integer >= 0"),
    "config [map] seed = -4": (["simulate", "{d}/neg-map-seed.toml"], "map.seed must be an integer >= 0"),
    "submit, unknown Zenoh key": (["submit", "--mission", "m", "--config", "{d}/unknown-key.json5", "1", "1"],
                                  "unknown field `bogus_key`"),
    "submit, malformed Zenoh config": (["submit", "--mission", "m", "--config", "{d}/malformed.json5", "1", "1"],
                                       "malformed.json5: line 1, column 1"),
    "view, unknown Zenoh key": (["view", "--mission", "m", "--config", "{d}/unknown-key.json5"], "bogus_key"),
    "view, malformed Zenoh config": (["view", "--mission", "m", "--config", "{d}/malformed.json5"], "line 1"),
    "agent, unknown Zenoh key": (["agent", "--mission", "m", "--id", "r0", "--generator", "office", "--start", "1",
                                  "1", "--config", "{d}/unknown-key.json5"], "bogus_key"),
    "agent, malformed Zenoh config": (["agent", "--mission", "m", "--id", "r0", "--generator", "office", "--start",
                                       "1", "1", "--config", "{d}/malformed.json5"], "malformed.json5"),
    "launch, malformed --zenoh-config": (["launch", "--zenoh-config", "{d}/malformed.json5", "--out",
                                          "{d}/never/r.json"], "Zenoh config file"),
    "coordinator, unknown-key --zenoh-config": (["coordinator", "--zenoh-config", "{d}/unknown-key.json5",
                                                 "--no-journal", "--insecure"], "Zenoh config file"),
    "coordinator --resume with no journal": (["coordinator", "--journal", "{d}/none.sqlite", "--resume", "--quiet", "--insecure"],
                                             "no journal at"),
    "submit a cell with a negative row": (["submit", "--mission", "m", "99", "-1"], "(99, -1) is outside the map"),
    "launch --view on no port": (["launch", "--view", "70000", "--out", "{d}/never/r.json"],
                                 "--view must be a port"),
}


@pytest.mark.parametrize("label", BAD_COMMAND_LINES)
def test_bad_command_lines_are_one_line_errors(label, tmp_path, capsys, monkeypatch):
    from tsotan_dist.cli import main

    argv, words = BAD_COMMAND_LINES[label]
    folder = _files(tmp_path)
    monkeypatch.chdir(Path(__file__).resolve().parents[2])      # configs/ as in a clone
    assert main([arg.format(d=folder) for arg in argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], captured.err
    assert "Traceback" not in captured.err + captured.out
    assert not (folder / "never").exists()           # refused before anything was written or started


def test_a_view_port_in_use_is_refused_before_the_hub_starts(tmp_path, capsys):
    import socket

    from tsotan_dist.cli import main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["launch", "--view", str(port), "--out", str(tmp_path / "never" / "r.json")]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines() == [captured.err.strip()] and f"--view {port}" in captured.err
    assert captured.out == "" and not (tmp_path / "never").exists()       # no hub, no credentials written


def test_an_option_of_another_command_is_refused_with_the_commands_own_usage(capsys):
    from tsotan_dist.cli import main

    with pytest.raises(SystemExit) as stopped:
        main(["simulate", "configs/default.toml", "--kill", "r1@3"])
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: tsotan simulate") and "Traceback" not in err
    assert err.strip().splitlines()[-1] == ("tsotan simulate: error: unrecognized arguments: --kill r1@3 "
                                            "(--kill is an option of tsotan launch)")

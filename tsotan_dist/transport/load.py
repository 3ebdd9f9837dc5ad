"""Concurrent task submitters, each with a client session of its own (for load tests and benchmarks).

`submit_concurrently` splits the submissions among N threads; each opens its
own session to the hub and queries ``tasks/submit`` once per task, in order,
optionally paced to finish within a given time. Every submission's reply (or
the lack of one) and its acknowledgement latency are returned.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Sequence

import zenoh

from ..coords import Coord
from ..keys import MissionKeys
from ..protocol import MSGPACK, ProtocolError, TaskReply, TaskSubmit
from .sessions import SessionOptions, client_config, open_session


@dataclass(frozen=True)
class Submission:
    task_id: str
    cell: Coord
    submitter: int
    reply: TaskReply | None      # None: no reply within the timeout (or an unreadable one)
    ack_s: float                 # from sending the query to its reply


def submit_concurrently(endpoint: str, mission: str, cells: Sequence[Coord], *, submitters: int = 4,
                        within_s: float | None = None, id_prefix: str = "load",
                        timeout_s: float = 10.0, config_file: str | None = None) -> list[Submission]:
    """Submit one task per cell (ids ``<prefix>-<submitter>-<k>``) from `submitters` threads; `config_file`
    is a Zenoh client config (e.g. the ``<result>.submitter.json5`` of a secured mission)."""
    if submitters < 1:
        raise ValueError(f"submitters must be >= 1, got {submitters}")
    keys = MissionKeys(mission)
    shares = [list(enumerate(cells))[i::submitters] for i in range(submitters)]
    results: list[list[Submission]] = [[] for _ in range(submitters)]
    ready = threading.Barrier(submitters + 1)
    failures: list[BaseException] = []

    def run(index: int) -> None:
        try:
            with open_session(client_config([endpoint], SessionOptions(config_file=config_file))) as session:
                ready.wait()
                began = time.monotonic()
                share = shares[index]
                for k, (_, cell) in enumerate(share):
                    if within_s is not None:
                        time.sleep(max(0.0, began + within_s * k / len(share) - time.monotonic()))
                    task_id = f"{id_prefix}-{index}-{k}"
                    payload = TaskSubmit(cell[0], cell[1], task_id).encode()
                    sent = time.monotonic()
                    reply = None
                    for answer in session.get(keys.tasks_submit, payload=payload, encoding=zenoh.Encoding(MSGPACK),
                                              timeout=timeout_s):
                        if answer.ok is not None:
                            try:
                                reply = TaskReply.decode(answer.ok.payload.to_bytes(), answer.ok.encoding)
                            except ProtocolError:
                                reply = None
                    results[index].append(Submission(task_id, cell, index, reply, time.monotonic() - sent))
        except BaseException as error:   # noqa: BLE001 - reported to the caller below
            failures.append(error)
            ready.abort()

    threads = [threading.Thread(target=run, args=(i,), name=f"submitter-{i}") for i in range(submitters)]
    for thread in threads:
        thread.start()
    try:
        ready.wait()
    except threading.BrokenBarrierError:
        pass
    for thread in threads:
        thread.join()
    if failures:
        raise RuntimeError(f"a submitter failed: {failures[0]!r}") from failures[0]
    return [submission for share in results for submission in share]

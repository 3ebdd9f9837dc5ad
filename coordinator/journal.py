"""The coordinator's journal: a mission written down as it runs, so that a coordinator killed
mid-mission can be started again with ``--resume`` and continue where it was.

It is a write-ahead log of the world's inputs plus window checkpoints, in one
SQLite file (stdlib `sqlite3`, WAL mode, ``synchronous=NORMAL``: a committed
transaction survives the process being killed; only an OS crash or power loss
may take the last ones back). Everything is plain tables and JSON text, never
pickle:

* ``steps``: per timestep, what the world told the mission (robot cells, tasks
  released, robots lost or back) and the last plan round published; one small
  transaction per timestep, written *before* the policy takes it in (with the
  task cancellations it brought, in ``cancels``);
* ``submissions``: every task ``tasks/submit`` accepted, written before the
  submitter gets its "accepted" reply, so no accepted task can be lost;
* ``refused``: the last refused submissions (a ring of ``keep`` rows, written
  once per timestep, coordinator/rejected.py), their total in ``meta``;
* after each window-end routine (and the initial assignment) one transaction:
  ``checkpoint`` (Ω, counters, deadlock records, ...), ``tasks`` (id, cell,
  release, status, robot, completion), ``robots`` (cell, route, plan, failure),
  and the new rows of the append-only ``events`` (the decision log, including
  every assignment's routes), ``bounds`` and ``paths``.

Restoring reads the checkpoint and replays the steps journaled after it
through `runner.apply_step`, the very code the mission loop uses, so the
policy comes back exactly as it was after the last journaled timestep.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from tsotan_dist.coords import Coord, as_coord
from tsotan_dist.mission import MissionSetup, TaskRelease
from tsotan_dist.policy import Event, TsotanPolicy
from tsotan_dist.runner import StepInputs, apply_step
from tsotan_dist.transport.submissions import AcceptedTask

JOURNAL_SCHEMA = "tsotan.journal/2"
# The columns of a `bounds` row; the rest of a bound entry (split, missing, ...) is its JSON detail.
BOUND_COLUMNS = ("t", "omega", "assignment_makespan", "decision", "reason")

TABLES = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS steps (t INTEGER PRIMARY KEY, cells TEXT NOT NULL, released TEXT NOT NULL,
                                  lost TEXT NOT NULL, back TEXT NOT NULL, plan_round INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS submissions (id TEXT PRIMARY KEY, x INTEGER NOT NULL, y INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS submission_errands (id TEXT PRIMARY KEY, errands TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS checkpoint (id INTEGER PRIMARY KEY CHECK (id = 1), t INTEGER NOT NULL,
                                       state TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS tasks (id TEXT PRIMARY KEY, seq INTEGER NOT NULL, x INTEGER, y INTEGER,
                                  released_at INTEGER NOT NULL, status TEXT NOT NULL, robot TEXT,
                                  completed_at INTEGER, completed_by TEXT, reason TEXT);
CREATE TABLE IF NOT EXISTS robots (id TEXT PRIMARY KEY, x INTEGER NOT NULL, y INTEGER NOT NULL, route TEXT NOT NULL,
                                   failed_at INTEGER, parked_until INTEGER NOT NULL, plan TEXT NOT NULL,
                                   plan_t INTEGER NOT NULL, completed INTEGER NOT NULL, watched TEXT NOT NULL,
                                   path_length INTEGER NOT NULL, occupied TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS paths (robot TEXT NOT NULL, t INTEGER NOT NULL, x INTEGER NOT NULL, y INTEGER NOT NULL,
                                  PRIMARY KEY (robot, t)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS events (seq INTEGER PRIMARY KEY, t INTEGER NOT NULL, kind TEXT NOT NULL,
                                   detail TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS bounds (seq INTEGER PRIMARY KEY, t INTEGER NOT NULL, omega REAL NOT NULL,
                                   assignment_makespan REAL NOT NULL, decision TEXT NOT NULL, reason TEXT NOT NULL,
                                   detail TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cancels (seq INTEGER PRIMARY KEY, t INTEGER NOT NULL, id TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS resumes (seq INTEGER PRIMARY KEY, t INTEGER NOT NULL, wall_time REAL NOT NULL);
CREATE TABLE IF NOT EXISTS refused (slot INTEGER PRIMARY KEY, number INTEGER NOT NULL, entry TEXT NOT NULL);
"""


class JournalError(RuntimeError):
    """The journal is missing, unreadable, or belongs to another mission."""


def mission_fingerprint(setup: MissionSetup) -> str:
    """What must not change between a run and its resume: map, robots, schedule, parameters, seed."""
    description = {
        "name": setup.name, "seed": setup.seed, "rows": list(setup.grid.rows),
        "robots": [[r.id, list(r.start), r.radius, r.speed, r.connectivity, sorted(r.terrain)] for r in setup.robots],
        "releases": [[r.id, list(r.cell), r.release, *([[list(c) for c in r.errands]] if r.errands else [])]
                     for r in setup.releases],
        "params": repr(setup.params),
    }
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()


def default_journal_path(mission: str, out: Path | None) -> Path:
    """Next to the result file when there is one (``x.json`` -> ``x.journal.sqlite``), else under results/."""
    if out is not None:
        return out.with_name(f"{out.stem}.journal.sqlite")
    return Path("results") / f"{mission}.journal.sqlite"


@dataclass(frozen=True)
class Restored:
    """A policy brought back from the journal: where the mission continues, and what is still owed."""

    last_t: int                              # the last timestep journaled (the policy is as after it)
    plan_round: int                          # the last plan round journaled as published
    pending: tuple[AcceptedTask, ...]        # accepted submissions the mission has not taken in yet
    resumes: int                             # how many times the mission was resumed before this one


@dataclass
class JournalCosts:
    """Wall time spent writing the journal (what it costs the mission)."""

    steps: int = 0
    step_s: float = 0.0
    windows: int = 0
    window_s: float = 0.0
    submissions: int = 0
    submission_s: float = 0.0

    def to_json(self) -> dict:
        def per(total: float, count: int) -> float:
            return round(1000 * total / count, 4) if count else 0.0
        return {"steps": self.steps, "windows": self.windows, "submissions": self.submissions,
                "step_ms": per(self.step_s, self.steps), "window_ms": per(self.window_s, self.windows),
                "total_s": round(self.step_s + self.window_s + self.submission_s, 6)}


class Journal:
    """One mission's journal file. Thread-safe: submissions are recorded from Zenoh's threads."""

    def __init__(self, path: Path, setup: MissionSetup, *, fresh: bool, instance: str | None = None) -> None:
        self.path = Path(path)
        self.setup = setup
        self.plan_round = lambda: 0           # set by the coordinator: the world's last plan round
        self.costs = JournalCosts()
        self._lock = threading.Lock()
        self._events_written = 0
        self._bounds_written = 0
        self._path_written: dict[str, int] = {robot.id: 0 for robot in setup.robots}
        fingerprint = mission_fingerprint(setup)
        if fresh:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            for suffix in ("", "-wal", "-shm"):
                Path(f"{self.path}{suffix}").unlink(missing_ok=True)
        elif not self.path.is_file():
            raise JournalError(f"no journal at {self.path} to resume from (without --resume, the mission starts "
                               f"anew)")
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(TABLES)
        except sqlite3.DatabaseError as error:
            raise JournalError(f"cannot open the journal {self.path}: {error}") from None
        if fresh:
            with self._writing() as db:
                db.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("schema", JOURNAL_SCHEMA), ("mission", setup.name), ("seed", str(setup.seed)),
                    ("fingerprint", fingerprint), ("created", str(time.time()))])
                if instance is not None:
                    db.execute("INSERT INTO meta VALUES ('instance', ?)", (instance,))
        else:
            meta = self.meta()
            if meta.get("schema") != JOURNAL_SCHEMA:
                raise JournalError(f"{self.path} is not a {JOURNAL_SCHEMA} journal")
            if meta.get("fingerprint") != fingerprint:
                raise JournalError(f"the journal {self.path} is for mission {meta.get('mission')} "
                                   f"(seed {meta.get('seed')}), not for this config and seed")
            if "finished" in meta:
                raise JournalError(f"the mission in {self.path} already finished ({meta['finished']})")

    @classmethod
    def create(cls, path: Path, setup: MissionSetup, instance: str | None = None) -> Journal:
        """A new journal for mission run `instance` that starts now (an old file at `path` is replaced)."""
        return cls(path, setup, fresh=True, instance=instance)

    @classmethod
    def open(cls, path: Path, setup: MissionSetup) -> Journal:
        """The journal of an interrupted run of this very mission."""
        return cls(path, setup, fresh=False)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def meta(self) -> dict[str, str]:
        with self._lock:
            return dict(self._db.execute("SELECT key, value FROM meta").fetchall())

    @property
    def instance(self) -> str | None:
        """The id of the mission run this journal records (None in a journal from before run ids)."""
        return self.meta().get("instance")

    # -- writing ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def _writing(self) -> Iterator[sqlite3.Connection]:
        """One transaction, under the lock (submissions are recorded from Zenoh's threads)."""
        with self._lock:
            self._db.execute("BEGIN")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def record_step(self, step: StepInputs) -> None:
        start = time.perf_counter()
        row = (step.t, json.dumps({r: list(c) for r, c in step.cells.items()}),
               json.dumps([[r.id, r.cell[0], r.cell[1], r.release, *([[list(c) for c in r.errands]] if r.errands else [])]
                           for r in step.released]),
               json.dumps(list(step.lost)), json.dumps({r: list(c) for r, c in step.back.items()}),
               int(self.plan_round()))
        with self._writing() as db:
            db.execute("INSERT OR REPLACE INTO steps VALUES (?, ?, ?, ?, ?, ?)", row)
            db.execute("DELETE FROM cancels WHERE t = ?", (step.t,))
            db.executemany("INSERT INTO cancels (t, id) VALUES (?, ?)", [(step.t, i) for i in step.cancelled])
        self.costs.steps += 1
        self.costs.step_s += time.perf_counter() - start

    def record_submission(self, task: AcceptedTask) -> None:
        start = time.perf_counter()
        with self._writing() as db:
            db.execute("INSERT OR IGNORE INTO submissions VALUES (?, ?, ?)", (task.task_id, *task.cell))
            if task.errands:
                db.execute("INSERT OR IGNORE INTO submission_errands VALUES (?, ?)",
                           (task.task_id, json.dumps([list(c) for c in task.errands])))
        self.costs.submissions += 1
        self.costs.submission_s += time.perf_counter() - start

    def record_window(self, policy: TsotanPolicy, t: int) -> None:
        start = time.perf_counter()
        state = policy.checkpoint_state()
        # Errand progress rides in the checkpoint's JSON (the tasks and robots tables hold one-cell columns).
        progress = {task["id"]: {key: task[key] for key in ("errands", "reached", "restarts")}
                    for task in state["tasks"] if "errands" in task}
        reached = {robot["id"]: robot["errands_reached"] for robot in state["robots"] if "errands_reached" in robot}
        if progress or reached:
            state["task_progress"], state["errands_reached"] = progress, reached
        # A cancelled task's `completed_at` column holds when it was cancelled (it was never completed).
        tasks = [(task["id"], seq, *(task["cell"] or (None, None)), task["released_at"], task["status"], task["robot"],
                  task["cancelled_at"] if task["status"] == "cancelled" else task["completed_at"],
                  task["completed_by"], task["reason"])
                 for seq, task in enumerate(state.pop("tasks"))]
        robots = [(robot["id"], *robot["cell"], json.dumps(robot["route"]), robot["failed_at"],
                   robot["parked_until"], json.dumps(robot["plan"]), robot["plan_t"], robot["completed"],
                   json.dumps(robot["watched"]), robot["path_length"], json.dumps(robot["occupied"]))
                  for robot in state.pop("robots")]
        paths = []
        for robot in policy.robots.values():
            written = min(self._path_written[robot.id], len(robot.path))
            paths += [(robot.id, k, *robot.path[k]) for k in range(written, len(robot.path))]
        events = [(seq, event.t, event.kind, json.dumps(event.detail))
                  for seq, event in enumerate(policy.events[self._events_written:], self._events_written)]
        bounds = [(seq, b["t"], b["omega"], b["assignment_makespan"], b["decision"], b["reason"],
                   json.dumps({k: v for k, v in b.items() if k not in BOUND_COLUMNS}))
                  for seq, b in enumerate(policy.bounds[self._bounds_written:], self._bounds_written)]
        with self._writing() as db:
            db.execute("INSERT OR REPLACE INTO checkpoint VALUES (1, ?, ?)", (t, json.dumps(state)))
            self._db.executemany("INSERT OR REPLACE INTO tasks VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", tasks)
            self._db.executemany("INSERT OR REPLACE INTO robots VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", robots)
            self._db.executemany("INSERT OR REPLACE INTO paths VALUES (?, ?, ?, ?)", paths)
            self._db.executemany("INSERT OR REPLACE INTO events VALUES (?, ?, ?, ?)", events)
            self._db.executemany("INSERT OR REPLACE INTO bounds VALUES (?, ?, ?, ?, ?, ?, ?)", bounds)
        self._events_written, self._bounds_written = len(policy.events), len(policy.bounds)
        for robot in policy.robots.values():
            self._path_written[robot.id] = len(robot.path)
        self.costs.windows += 1
        self.costs.window_s += time.perf_counter() - start

    def record_resume(self, t: int) -> None:
        with self._writing() as db:
            db.execute("INSERT INTO resumes (t, wall_time) VALUES (?, ?)", (t, time.time()))

    def record_refused(self, keep: int, count: int, entries: list[tuple[int, dict]]) -> None:
        """The refused submissions kept since the last call, into a ring of `keep` rows; their total."""
        with self._writing() as db:
            db.executemany("INSERT OR REPLACE INTO refused VALUES (?, ?, ?)",
                           [(number % keep, number, json.dumps(entry)) for number, entry in entries])
            db.execute("INSERT OR REPLACE INTO meta VALUES ('refused_count', ?)", (str(count),))

    def refused(self) -> tuple[int, list[tuple[int, dict]]]:
        """How many submissions were refused, and the entries of the last ones kept."""
        with self._lock:
            rows = self._db.execute("SELECT number, entry FROM refused ORDER BY number").fetchall()
            count = self._db.execute("SELECT value FROM meta WHERE key = 'refused_count'").fetchone()
        return (int(count[0]) if count else 0), [(number, json.loads(entry)) for number, entry in rows]

    def record_finished(self, how: str) -> None:
        """The mission ended (done or stopped): it is not to be resumed."""
        with self._writing() as db:
            db.execute("INSERT OR REPLACE INTO meta VALUES ('finished', ?)", (how,))

    # -- reading ----------------------------------------------------------------------------
    def resumed_at(self) -> list[int]:
        with self._lock:
            return [t for (t,) in self._db.execute("SELECT t FROM resumes ORDER BY seq")]

    def submissions(self) -> tuple[AcceptedTask, ...]:
        """Every accepted submission journaled, in the order they were accepted."""
        with self._lock:
            return _submitted(self._db)

    def has_checkpoint(self) -> bool:
        """Whether the initial assignment (at least) was saved, so that `restore` has a policy to give."""
        with self._lock:
            return self._db.execute("SELECT COUNT(*) FROM checkpoint").fetchone()[0] > 0

    def restore(self, policy: TsotanPolicy) -> Restored | None:
        """Bring a fresh policy of this mission back to the last journaled timestep.

        None when the journal holds no checkpoint yet (the coordinator died
        before the initial assignment was saved: no robot has moved, start over).
        """
        with self._lock:
            db = self._db
            row = db.execute("SELECT t, state FROM checkpoint WHERE id = 1").fetchone()
            if row is None:
                return None
            checkpoint_t, state = row[0], json.loads(row[1])
            state["tasks"] = [
                {"id": i, "cell": [x, y] if x is not None else None, "released_at": released, "status": status, "robot": robot,
                 "completed_at": None if status == "cancelled" else completed_at, "completed_by": completed_by,
                 "reason": reason, "cancelled_at": completed_at if status == "cancelled" else None}
                for i, x, y, released, status, robot, completed_at, completed_by, reason in db.execute(
                    "SELECT id, x, y, released_at, status, robot, completed_at, completed_by, reason "
                    "FROM tasks ORDER BY seq")]
            state["robots"] = [
                {"id": i, "cell": [x, y], "route": json.loads(route), "failed_at": failed_at,
                 "parked_until": parked_until, "plan": json.loads(plan), "plan_t": plan_t, "completed": completed,
                 "watched": json.loads(watched), "path_length": path_length, "occupied": json.loads(occupied)}
                for i, x, y, route, failed_at, parked_until, plan, plan_t, completed, watched, path_length, occupied
                in db.execute("SELECT id, x, y, route, failed_at, parked_until, plan, plan_t, completed, watched, "
                              "path_length, occupied FROM robots")]
            for task in state["tasks"]:
                task.update(state.get("task_progress", {}).get(task["id"], {}))
            for robot in state["robots"]:
                if robot["id"] in state.get("errands_reached", {}):
                    robot["errands_reached"] = state["errands_reached"][robot["id"]]
            paths: dict[str, list[Coord]] = {robot_id: [] for robot_id in policy.robots}
            for robot_id, x, y in db.execute("SELECT robot, x, y FROM paths ORDER BY robot, t"):
                paths[robot_id].append((x, y))
            events = [Event(t, kind, json.loads(detail))
                      for t, kind, detail in db.execute("SELECT t, kind, detail FROM events ORDER BY seq")]
            bounds = [{"t": t, "omega": omega, "assignment_makespan": makespan, "decision": decision,
                       "reason": reason, **json.loads(detail)} for t, omega, makespan, decision, reason, detail in
                      db.execute("SELECT t, omega, assignment_makespan, decision, reason, detail FROM bounds "
                                 "ORDER BY seq")]
            steps = db.execute("SELECT t, cells, released, lost, back, plan_round FROM steps WHERE t > ? "
                               "ORDER BY t", (checkpoint_t,)).fetchall()
            cancels: dict[int, list[str]] = {}
            for t, task_id in db.execute("SELECT t, id FROM cancels WHERE t > ? ORDER BY seq", (checkpoint_t,)):
                cancels.setdefault(t, []).append(task_id)
            last = db.execute("SELECT t, plan_round FROM steps ORDER BY t DESC LIMIT 1").fetchone()
            submitted = _submitted(db)
            resumes = db.execute("SELECT COUNT(*) FROM resumes").fetchone()[0]
        policy.restore(state, paths, events, bounds)
        for t, cells, released, lost, back, _round in steps:
            apply_step(policy, StepInputs(
                t, {r: as_coord(c) for r, c in json.loads(cells).items()},
                tuple(TaskRelease(i, (x, y), release, tuple(as_coord(c) for c in errands[0]) if errands else ())
                      for i, x, y, release, *errands in json.loads(released)),
                tuple(json.loads(lost)), {r: as_coord(c) for r, c in json.loads(back).items()},
                tuple(cancels.get(t, ()))))
        self._events_written, self._bounds_written = state["events"], state["bounds"]
        self._path_written = {robot["id"]: robot["path_length"] for robot in state["robots"]}
        pending = tuple(task for task in submitted if task.task_id not in policy.tasks)
        return Restored(last[0], last[1], pending, resumes)


def _submitted(db: sqlite3.Connection) -> tuple[AcceptedTask, ...]:
    errands = {i: tuple(as_coord(c) for c in json.loads(cells))
               for i, cells in db.execute("SELECT id, errands FROM submission_errands")}
    return tuple(AcceptedTask(i, (x, y), errands.get(i, ()))
                 for i, x, y in db.execute("SELECT id, x, y FROM submissions ORDER BY rowid"))

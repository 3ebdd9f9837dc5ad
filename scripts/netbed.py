"""A network test bed on one Linux machine: the hub and each robot in a network namespace of its own.

Every node (``hub``, ``r0``, ``r1``, ...) gets a namespace ``<prefix>-<node>``
with one veth interface (address ``10.<net>.0.<i>/24``) whose peer sits in a
``<prefix>-core`` namespace on a bridge: a LAN that touches nothing of the
machine's own network. The kernel here has no netem, so delay and jitter come
from a user-space TCP relay (`Relay`, run inside the hub's namespace): robots
connect to the relay, which forwards every chunk after ``delay ± jitter`` (in
order), and can stall one direction (SIGUSR1: hub -> robots, SIGUSR2: robots -> hub; the
same signal again resumes it). A partition is a node's bridge port set
down, then up again.

Everything created is removed by `NetBed.close` (also on failure: use it as a
context manager; deleting a namespace deletes its interfaces). Needs root (or
CAP_NET_ADMIN) and ``ip``; `NetBed.available` says why not when it cannot.

`Deployment` deploys a mission in a bed with the documented commands; `measure` runs the network cases
(docs/robustness.md) and prints their figures: accepted tasks lost, done twice, checker violations, how
long after a cut a robot was seen failed and after the heal it rejoined, the median cost gather, the wall.

    sudo python scripts/netbed.py demo          # make a bed, ping across it, remove it
    sudo python scripts/netbed.py measure       # every network case, a table of figures (~3 min)
    sudo python scripts/netbed.py measure --cases direct,delay --robots 6 --tick-s 0.1
    python scripts/netbed.py relay --listen 10.77.0.1:7448 --to 127.0.0.1:7447 --delay-ms 50 --jitter-ms 10
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


class NetBedError(RuntimeError):
    pass


class NetBed:
    """Namespaces joined by veth pairs through a bridge (module docstring)."""

    def __init__(self, nodes: list[str], net: int = 77, prefix: str | None = None) -> None:
        self.prefix = prefix or f"tb{uuid.uuid4().hex[:5]}"
        self.net = net
        self.nodes = list(nodes)
        self.core = f"{self.prefix}-core"
        self._made: list[str] = []

    @staticmethod
    def available() -> str | None:
        """None when namespaces can be made here, else why not."""
        if shutil.which("ip") is None:
            return "the ip command is missing"
        probe = f"tbprobe{os.getpid()}"
        made = _ip("netns", "add", probe, check=False)
        if made.returncode != 0:
            return f"cannot make network namespaces: {made.stderr.strip() or 'ip netns add failed'}"
        _ip("netns", "del", probe, check=False)
        return None

    def namespace(self, node: str) -> str:
        return f"{self.prefix}-{node}"

    def address(self, node: str) -> str:
        return f"10.{self.net}.0.{self.nodes.index(node) + 1}"

    def port_of(self, node: str) -> str:
        """The node's bridge port (in the core namespace): down = the node is cut off."""
        return f"{self.prefix}p{self.nodes.index(node)}"

    def __enter__(self) -> NetBed:
        try:
            self._netns(self.core)
            _ip("-n", self.core, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.core, "link", "set", "br0", "up")
            for index, node in enumerate(self.nodes):
                ns = self.namespace(node)
                self._netns(ns)
                inner, outer = f"{self.prefix}n{index}", self.port_of(node)
                _ip("link", "add", inner, "netns", ns, "type", "veth", "peer", "name", outer, "netns", self.core)
                _ip("-n", self.core, "link", "set", outer, "master", "br0")
                _ip("-n", self.core, "link", "set", outer, "up")
                _ip("-n", ns, "addr", "add", f"{self.address(node)}/24", "dev", inner)
                _ip("-n", ns, "link", "set", inner, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
        except (subprocess.CalledProcessError, OSError) as error:
            self.close()
            detail = error.stderr.strip() if isinstance(error, subprocess.CalledProcessError) else str(error)
            raise NetBedError(f"cannot build the test bed: {detail}") from None
        return self

    def _netns(self, name: str) -> None:
        _ip("netns", "add", name)
        self._made.append(name)

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Remove every namespace made (their interfaces go with them); safe to call twice."""
        for name in reversed(self._made):
            _ip("netns", "del", name, check=False)
        self._made.clear()

    def command(self, node: str, argv: list[str]) -> list[str]:
        """`argv` run inside `node`'s namespace."""
        return ["ip", "netns", "exec", self.namespace(node), *argv]

    def reaches(self, node: str, target: str, port: int, timeout_s: float = 1.0) -> bool:
        """Whether a TCP connection from `node` to `target`:`port` opens (something must listen there)."""
        probe = (f"import socket; socket.create_connection(({self.address(target)!r}, {port}), "
                 f"timeout={timeout_s}).close()")
        return subprocess.run(self.command(node, [sys.executable, "-c", probe]), capture_output=True).returncode == 0

    def partition(self, node: str) -> None:
        _ip("-n", self.core, "link", "set", self.port_of(node), "down")

    def heal(self, node: str) -> None:
        _ip("-n", self.core, "link", "set", self.port_of(node), "up")


class Relay:
    """A TCP relay that delays every chunk by ``delay ± jitter`` (order kept) and can stall a direction.

    ``stall["up"]`` (client -> server) or ``stall["down"]`` set: chunks that way wait until it is cleared."""

    def __init__(self, listen: tuple[str, int], to: tuple[str, int], delay_s: float = 0.0, jitter_s: float = 0.0,
                 seed: int = 0) -> None:
        self.listen, self.to = listen, to
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.stall = {"up": asyncio.Event(), "down": asyncio.Event()}
        self._random = random.Random(seed)

    async def _pipe(self, reader, writer, way: str) -> None:
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue = asyncio.Queue()

        async def send() -> None:
            while True:
                due, data = await queue.get()
                if data is None:
                    break
                await asyncio.sleep(max(0.0, due - loop.time()))
                while self.stall[way].is_set():
                    await asyncio.sleep(0.01)
                writer.write(data)
                await writer.drain()

        sender = asyncio.create_task(send())
        last_due = 0.0
        try:
            while data := await reader.read(65536):
                delay = max(0.0, self.delay_s + self._random.uniform(-self.jitter_s, self.jitter_s))
                last_due = max(last_due, loop.time() + delay)   # in order: never before the previous chunk
                queue.put_nowait((last_due, data))
        except (ConnectionError, OSError):
            pass
        finally:
            queue.put_nowait((0.0, None))
            try:
                await sender
            except (ConnectionError, OSError):
                pass
            writer.close()

    async def _serve(self, client_reader, client_writer) -> None:
        try:
            server_reader, server_writer = await asyncio.open_connection(*self.to)
        except OSError:
            client_writer.close()
            return
        await asyncio.gather(self._pipe(client_reader, server_writer, "up"),
                             self._pipe(server_reader, client_writer, "down"))

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        # SIGUSR1 stalls (then resumes) the hub -> client direction, SIGUSR2 the client -> hub one.
        for signum, way in ((signal.SIGUSR1, "down"), (signal.SIGUSR2, "up")):
            loop.add_signal_handler(signum, lambda way=way: self.stall[way].clear() if self.stall[way].is_set()
                                    else self.stall[way].set())
        server = await asyncio.start_server(self._serve, *self.listen)
        async with server:
            await server.serve_forever()


MISSION = """seed = {seed}
[map]
generator = "random"
width = {size}
height = {size}
obstacle_density = 0.15
seed = 2
[robots]
count = {robots}
[tasks]
initial = {initial}
queued = {queued}
probability = {probability}
[mission]
name = "unused"
tick_s = {tick_s}
[tsotan]
method = "tsotan"
execution_horizon = 5
planning_window = 10
"""


def mission_text(*, robots: int = 2, initial: int = 4, queued: int = 4, probability: float = 0.2,
                 tick_s: float = 0.1, size: int = 14, seed: int = 3, last_at: int | None = None) -> str:
    """A small mission config: a random map, random robots and tasks (tests/launching.py's mission_toml).

    With `last_at`, the generated tasks are listed ([[tasks.list]]) with one more released at timestep
    `last_at`: the mission lasts at least that long, and not much longer (a network case's length)."""
    text = MISSION.format(robots=robots, initial=initial, queued=queued, probability=probability, tick_s=tick_s,
                          size=size, seed=seed)
    if last_at is None:
        return text
    import tomllib

    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.mission import build_mission
    setup = build_mission(spec_from_dict(tomllib.loads(text)))
    taken = {robot.start for robot in setup.robots} | {release.cell for release in setup.releases}
    last = next(cell for cell in setup.grid.free_cells() if cell not in taken)
    entries = [(release.cell, release.release) for release in setup.releases] + [(last, last_at)]
    return text + "".join(f"[[tasks.list]]\ncell = [{x}, {y}]\nrelease = {t}\n" for (x, y), t in entries)


def tsotan_command(*args: str) -> list[str]:
    """A ``tsotan`` command line run with this interpreter."""
    return [sys.executable, "-m", "tsotan_dist", *args]


class Deployment:
    """One mission deployed in a bed with the documented commands: ``tsotan credentials``, ``tsotan
    coordinator --credentials`` in the hub's namespace, each robot's ``--show-agents`` line in its own.

    With `relay` = (delay_ms, jitter_ms) the robots reach the hub through a `Relay` in the hub's namespace.
    A watcher (``netbed.py watch``, the viewer's credential, straight to the hub) stamps every robot token
    change and mission event with the wall clock: `seen` returns them. Use it as a context manager: every
    process it started is ended on exit."""

    def __init__(self, bed: NetBed, workdir: Path, config: str, robots: list[str], *, cwd: Path, env: dict,
                 relay: tuple[float, float] | None = None, lease_ms: int = 1000, agent_wait_s: float = 60,
                 port: int = 7447, watch: bool = True) -> None:
        self.bed, self.workdir, self.robots = bed, Path(workdir), list(robots)
        self.port, self.watch = port, watch
        self.cwd, self.env, self.relay_ms = cwd, env, relay
        self.lease_ms, self.agent_wait_s = lease_ms, agent_wait_s
        self.mission = f"net-{uuid.uuid4().hex[:8]}"
        self.config = self.workdir / "mission.toml"
        self.config.write_text(config)
        self.out = self.workdir / "result.json"
        self.processes: list[subprocess.Popen] = []
        self.relay = self.coordinator = self._watcher = None
        self._seen: list[tuple[float, str, str]] = []
        self._seen_lock = threading.Lock()

    def _start(self, node: str, argv: list[str], log: str) -> subprocess.Popen:
        with open(self.workdir / f"{log}.stderr", "w") as stderr:
            process = subprocess.Popen(self.bed.command(node, argv), cwd=self.cwd, env=self.env,
                                       stdout=subprocess.PIPE, stderr=stderr, text=True)
        self.processes.append(process)
        return process

    def _run(self, *args: str) -> str:
        done = subprocess.run(tsotan_command(*args), cwd=self.cwd, env=self.env, capture_output=True, text=True,
                              timeout=60)
        if done.returncode != 0:
            raise NetBedError(f"tsotan {args[0]}: {done.stderr.strip()}")
        return done.stdout

    def __enter__(self) -> Deployment:
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        hub = self.bed.address("hub")
        direct = f"tcp/{hub}:{self.port}"
        public = f"tcp/{hub}:{self.port + 1}" if self.relay_ms is not None else direct
        creds = self.workdir / "creds"
        self._run("credentials", str(self.config), "--hub", public, "--out", str(creds), "--mission", self.mission,
                  "--lease-ms", str(self.lease_ms))
        if self.relay_ms is not None:
            self.relay = self._start("hub", [sys.executable, str(Path(__file__).resolve()), "relay", "--listen",
                                             f"{hub}:{self.port + 1}", "--to", f"{hub}:{self.port}", "--delay-ms",
                                             str(self.relay_ms[0]), "--jitter-ms", str(self.relay_ms[1])], "relay")
        self.coordinator = self._start("hub", tsotan_command(
            "coordinator", str(self.config), "--mission", self.mission, "--credentials", str(creds), "--listen",
            direct, "--out", str(self.out), "--no-journal", "--agent-wait", str(self.agent_wait_s),
            "--lease-ms", str(self.lease_ms)), "coordinator")
        wait_for_line(self.coordinator.stdout, "waiting for")
        if self.watch:
            self._start_watcher(creds, direct)
        shown = self._run("coordinator", str(self.config), "--mission", self.mission, "--credentials", str(creds),
                          "--show-agents").strip().splitlines()
        if len(shown) != len(self.robots):
            raise NetBedError(f"--show-agents printed {len(shown)} lines for {len(self.robots)} robots")
        for robot, line in zip(self.robots, shown):
            words = shlex.split(line)
            if f"--id {robot}" not in line or f"--connect {public}" not in line:
                raise NetBedError(f"unexpected agent line for {robot}: {line}")
            self._start(robot, tsotan_command(*words[1:]), f"agent-{robot}")
        wait_for_line(self.coordinator.stdout, "robots are up", self.agent_wait_s + 10)

    def _start_watcher(self, creds: Path, direct: str) -> None:
        # The viewer's credential, but straight to the hub (its stamps are not the relay's delay).
        viewer = json.loads((creds / "viewer.json5").read_text())
        viewer["connect"]["endpoints"] = [direct]
        watcher_config = self.workdir / "watcher.json5"
        watcher_config.write_text(json.dumps(viewer))
        watcher = self._start("hub", [sys.executable, str(Path(__file__).resolve()), "watch", "--config",
                                      str(watcher_config), "--mission", self.mission], "watcher")
        wait_for_line(watcher.stdout, "watching")
        self._watcher = watcher
        threading.Thread(target=self._read_watcher, args=(watcher.stdout,), daemon=True).start()

    def _read_watcher(self, stream) -> None:
        for line in stream:
            stamp, _, rest = line.strip().partition(" ")
            what, _, robot = rest.partition(" ")
            with self._seen_lock:
                self._seen.append((float(stamp), what, robot))

    def seen(self, what: str, robot: str, after: float) -> float | None:
        """The wall time of the first `what` (``token-down``, ``robot_failed``, ...) for `robot` after `after`."""
        with self._seen_lock:
            return next((stamp for stamp, kind, who in self._seen if kind == what and who == robot
                         and stamp >= after), None)

    def stall(self, way: str) -> None:
        """Stall (or resume) one direction in the relay: ``down`` hub -> robots, ``up`` robots -> hub."""
        self.relay.send_signal(signal.SIGUSR1 if way == "down" else signal.SIGUSR2)

    def finish(self, timeout_s: float = 180) -> dict:
        """Wait for the coordinator to end the mission; its result."""
        try:
            self.coordinator.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise NetBedError(f"the mission did not end within {timeout_s:g} s") from None
        if self.coordinator.returncode != 0:
            tail = (self.workdir / "coordinator.stderr").read_text().strip().splitlines()[-1:]
            raise NetBedError(f"the coordinator exited with {self.coordinator.returncode}: {' '.join(tail)}")
        return json.loads(self.out.read_text())

    def close(self) -> None:
        """End every process started (SIGTERM, then SIGKILL after 15 s)."""
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes:
            try:
                # The watcher's stdout is read by its thread: only wait for it.
                process.wait(timeout=15) if process is self._watcher else process.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self.processes.clear()


def wait_for_line(stream, words: str, timeout_s: float = 60.0) -> str:
    """Read `stream` until a line holds `words`: that line."""
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if words in line:
            return line
    raise NetBedError(f"never saw {words!r}; output was: {''.join(seen)[-500:]}")


def checks(result: dict) -> dict:
    """What every network case must show: accepted tasks lost, tasks done twice, checker violations."""
    from tsotan_dist.result_validation import executed_path_violations
    accepted = [task for task in result["tasks"] if task["status"] != "rejected"]
    done = [event["task"] for event in result["events"] if event["type"] == "task_completed"]
    return {"completed": bool(result["completed"]),
            "lost": sum(task["status"] != "completed" for task in accepted),
            "twice": len(done) - len(set(done)),
            "violations": len(executed_path_violations(result))}


def watch(config: str, mission: str) -> int:
    """Print ``<wall time> <what> <robot>`` for every robot token change and mission event, until SIGTERM."""
    import zenoh

    from tsotan_dist.keys import MissionKeys
    from tsotan_dist.protocol import MissionEvent
    from tsotan_dist.transport.sessions import open_session, read_config_file
    keys, lock = MissionKeys(mission), threading.Lock()

    def say(what: str, robot: str | None) -> None:
        with lock:
            print(f"{time.time():.4f} {what} {robot or '-'}", flush=True)

    def on_event(sample) -> None:
        try:
            event = MissionEvent.decode(sample.payload.to_bytes())
        except Exception:   # noqa: BLE001 - not a mission event: not ours to judge
            return
        say(event.kind, event.robot)

    def on_token(sample) -> None:
        say("token-up" if sample.kind == zenoh.SampleKind.PUT else "token-down", keys.robot_of(sample.key_expr))

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(read_config_file(config)) as session:
        events = session.declare_subscriber(keys.mission_events, zenoh.handlers.Callback(on_event))
        tokens = session.liveliness().declare_subscriber(keys.all_alive, zenoh.handlers.Callback(on_token),
                                                        history=True)
        print("0 watching -", flush=True)
        stop.wait()
        events.undeclare()
        tokens.undeclare()
    return 0


REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))     # this checkout's package, as its child processes use (PYTHONPATH)
CASES = ("direct", "delay", "partition", "hub", "stall", "flap")
# How long a fault case's mission lasts at least (s): 1 s before the fault, the fault, and 3 s after it.
LASTS_S = {"partition": 1 + 5 + 3, "hub": 1 + 3 + 3, "stall": 1 + 3 + 3, "flap": 1 + 20 + 3}


def _median(values: list[float]) -> float | None:
    values = sorted(values)
    if not values:
        return None
    middle = len(values) // 2
    return values[middle] if len(values) % 2 else (values[middle - 1] + values[middle]) / 2


def _cut(deployment: Deployment, node: str, seconds: float, robots: list[str]) -> dict:
    """Cut `node` off for `seconds`; how long after the cut each robot's failure was seen and how long
    after the heal it rejoined (ms, the watcher's stamps: token and mission event)."""
    cut = time.time()
    deployment.bed.partition(node)
    time.sleep(seconds)
    healed = time.time()
    deployment.bed.heal(node)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(deployment.seen("robot_rejoined", r, healed) is None for r in robots):
        time.sleep(0.05)
    figures: dict[str, list[float | None]] = {"token_down": [], "failed": [], "token_up": [], "rejoined": []}
    for robot in robots:
        for name, what, since in (("token_down", "token-down", cut), ("failed", "robot_failed", cut),
                                  ("token_up", "token-up", healed), ("rejoined", "robot_rejoined", healed)):
            stamp = deployment.seen(what, robot, since)
            figures[name].append(None if stamp is None else round(1000 * (stamp - since)))
    return figures


def run_case(case: str, workdir: Path, *, tick_s: float, lease_ms: int, robots: int, seed: int) -> dict:
    """One measured network case in a fresh bed (see `measure`): its figures."""
    count = robots if case in ("direct", "delay") else 2
    names = [f"r{i}" for i in range(count)]
    # The fault cases last their scenario and a few seconds more (a task released then): see `LASTS_S`.
    last_at = None if case not in LASTS_S else round(LASTS_S[case] / tick_s)
    config = mission_text(robots=count, initial=2 * count, queued=2 * count if last_at is None else 0,
                          probability=0.2, tick_s=tick_s, seed=seed, last_at=last_at)
    relay = {"delay": (50.0, 10.0), "stall": (0.0, 0.0)}.get(case)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    figures: dict = {"case": case, "robots": count}
    with NetBed(["hub", *names], net=77 + uuid.uuid4().int % 100) as bed, \
            Deployment(bed, workdir, config, names, cwd=REPO, env=env, relay=relay, lease_ms=lease_ms) as deployment:
        if case == "partition":
            time.sleep(1.0)
            figures.update(_cut(deployment, "r1", 5.0, ["r1"]))
        elif case == "hub":
            time.sleep(1.0)
            figures.update(_cut(deployment, "hub", 3.0, names))
        elif case == "stall":
            time.sleep(1.0)
            deployment.stall("down")
            time.sleep(3.0)
            deployment.stall("down")
        elif case == "flap":
            time.sleep(1.0)
            for _ in range(10):
                bed.partition("r1")
                time.sleep(1.0)
                bed.heal("r1")
                time.sleep(1.0)
        result = deployment.finish()
    figures.update(checks(result))
    gathers = [1000 * entry["split"]["gather"] for entry in result["bounds"] if "split" in entry]
    figures.update(gather_median_ms=_median(gathers), gathers=len(gathers), wall_s=result["wall_s"],
                   end_t=len(result["robots"][0]["path"]) - 1 if result["robots"] else 0,
                   late_ticks=result.get("clock", {}).get("late_ticks"),
                   failures=sum(event["type"] == "robot_failed" for event in result["events"]))
    return figures


def _ms(values) -> str:
    if values is None:
        return "-"
    if isinstance(values, list):
        return "/".join("never" if value is None else f"{value:g}" for value in values) or "-"
    return f"{values:.0f}"


def measure(cases: list[str], *, tick_s: float, lease_ms: int, robots: int, seed: int, keep: Path | None) -> int:
    """Run the network cases and print a table of the issue's figures (docs/robustness.md)."""
    import tempfile
    print(f"netbed measure: tick_s {tick_s:g}, lease {lease_ms} ms, load average "
          f"{' '.join(f'{value:.2f}' for value in os.getloadavg())}", flush=True)
    rows = []
    for case in cases:
        with tempfile.TemporaryDirectory(prefix=f"netbed-{case}-") as scratch:
            workdir = Path(scratch) if keep is None else keep / case
            workdir.mkdir(parents=True, exist_ok=True)
            started = time.monotonic()
            try:
                row = run_case(case, workdir, tick_s=tick_s, lease_ms=lease_ms, robots=robots, seed=seed)
            except NetBedError as error:
                print(f"netbed measure: {case}: {error}", flush=True)
                rows.append({"case": case, "error": str(error)})
                continue
            row["took_s"] = time.monotonic() - started
            rows.append(row)
            print(f"netbed measure: {case} done in {row['took_s']:.1f} s", flush=True)
    print("\n| case | robots | completed | lost | done twice | violations | token down / failed seen after cut (ms) "
          "| token up / rejoined after heal (ms) | gather median (ms) | wall (s) | late ticks |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        if "error" in row:
            print(f"| {row['case']} | error: {row['error']} |")
            continue
        seen = f"{_ms(row.get('token_down'))} / {_ms(row.get('failed'))}" if "failed" in row else "-"
        back = f"{_ms(row.get('token_up'))} / {_ms(row.get('rejoined'))}" if "rejoined" in row else "-"
        print(f"| {row['case']} | {row['robots']} | {row['completed']} | {row['lost']} | {row['twice']} | "
              f"{row['violations']} | {seen} | {back} | {_ms(row['gather_median_ms'])} ({row['gathers']}) | "
              f"{row['wall_s']:.2f} | {row['late_ticks']} |")
    by_case = {row["case"]: row for row in rows if "error" not in row}
    if "direct" in by_case and "delay" in by_case:
        print(f"\nwall under 50 +- 10 ms / direct: {by_case['delay']['wall_s'] / by_case['direct']['wall_s']:.2f} "
              f"(target <= 1.3); gather median under delay {_ms(by_case['delay']['gather_median_ms'])} ms "
              f"(target <= 150)")
    print(f"load average after: {' '.join(f'{value:.2f}' for value in os.getloadavg())}")
    return 0 if all("error" not in row and row["completed"] and not (row["lost"] or row["twice"] or row["violations"])
                    for row in rows) else 1


# A listener that accepts every connection (for `NetBed.reaches` probes).
_ECHO = ("import socket; s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1); "
         "s.bind(({0!r}, {1})); s.listen()\nwhile True: s.accept()[0].close()")


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    relay = sub.add_parser("relay", help="run a delaying TCP relay until interrupted")
    relay.add_argument("--listen", required=True, type=_address)
    relay.add_argument("--to", required=True, type=_address)
    relay.add_argument("--delay-ms", type=float, default=0.0)
    relay.add_argument("--jitter-ms", type=float, default=0.0)
    sub.add_parser("demo", help="make a bed of a hub and two robots, ping across it, remove it")
    watcher = sub.add_parser("watch", help="print each robot token change and mission event with its wall time")
    watcher.add_argument("--config", required=True, help="a Zenoh client config (the viewer's)")
    watcher.add_argument("--mission", required=True)
    measured = sub.add_parser("measure", help="run the network cases and print their figures")
    measured.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    measured.add_argument("--tick-s", type=float, default=0.1)
    measured.add_argument("--lease-ms", type=int, default=1000)
    measured.add_argument("--robots", type=int, default=6, help="robots of the direct and delay cases")
    measured.add_argument("--seed", type=int, default=3)
    measured.add_argument("--keep", type=Path, help="keep each case's files (logs, result) in this folder")
    args = parser.parse_args()
    if args.what == "watch":
        return watch(args.config, args.mission)
    if args.what == "relay":
        try:
            asyncio.run(Relay(args.listen, args.to, args.delay_ms / 1000, args.jitter_ms / 1000).run())
        except KeyboardInterrupt:
            pass
        return 0
    why = NetBed.available()
    if why is not None:
        print(f"netbed: {why}", file=sys.stderr)
        return 2
    if args.what == "measure":
        cases = [case.strip() for case in args.cases.split(",") if case.strip()]
        unknown = sorted(set(cases) - set(CASES))
        if unknown:
            print(f"netbed: unknown case {unknown[0]} (cases: {', '.join(CASES)})", file=sys.stderr)
            return 2
        return measure(cases, tick_s=args.tick_s, lease_ms=args.lease_ms, robots=args.robots, seed=args.seed,
                       keep=args.keep)
    with NetBed(["hub", "r0", "r1"]) as bed:
        port = 9000
        listener = subprocess.Popen(bed.command("hub", [sys.executable, "-c", _ECHO.format(bed.address("hub"), port)]))
        try:
            for node in ("r0", "r1"):
                print(f"netbed: {node} -> hub: {'ok' if bed.reaches(node, 'hub', port) else 'no answer'}")
            bed.partition("r1")
            print(f"netbed: r1 partitioned -> hub: {'ok' if bed.reaches('r1', 'hub', port) else 'no answer'}")
            bed.heal("r1")
            print(f"netbed: r1 healed -> hub: {'ok' if bed.reaches('r1', 'hub', port) else 'no answer'}")
        finally:
            listener.kill()
            listener.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())

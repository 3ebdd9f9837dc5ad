"""``tsotan launch [CONFIG]``: the main job — a coordinator and one agent process per robot on this machine.

The launcher supervises processes. The coordinator and the agents each run
in a session of their own, so a Ctrl-C in the terminal reaches the launcher
alone, which then stops the mission in order (the coordinator writes the
result and tells the agents to shut down); each child also gets SIGTERM if the
launcher dies, so nothing is left behind. A coordinator killed by a signal is
started again with ``--resume``: it continues the mission from its journal.

The hub is secure by default: the launcher makes the mission's credentials
(one secret per role) as `tsotan credentials` does and writes them owner-only
beside the result: ``<result>.secrets.json`` and ``<result>.users.txt`` for
the coordinator, ``<result>.robot-<id>.json`` (that robot's secret alone) for
each agent (handed over by path, never on a command line),
``<result>.submitter.json5`` and ``<result>.viewer.json5`` (Zenoh client
configs) for outside programs; the hub authenticates every session and
applies the mission's access rules (`tsotan_dist.transport.access`).
``--insecure`` keeps an open hub, with a warning.

The launcher relays the coordinator's stdout line by line and waits until it
says that its hub listens; only then does it start the agents, so none of
them knocks on a hub that is not there yet (a 200-robot fleet started beside
its coordinator spent its first seconds retrying, hundreds of "cannot reach
the hub" lines, while the machine was busiest). A coordinator that cannot
start (its port is taken, say by another mission's hub) makes the launcher
exit with the coordinator's one-line error, and no agent was started.

The fleet's size sets what the transport allows for (`transport.fleet_scale`):
the hub admits every robot at once, and unless ``--lease-ms`` is given, the
Zenoh lease grows with the robots each core carries, so a robot starved of
CPU is late rather than lost. ``--robots-per-process K`` runs the agents K to
a process (`agents.host`, ``tsotan robot-host``): each is still its own agent
with its own session, credential, graph and costs, but they share one
interpreter, so a fleet of 1,000 fits on one machine for tests (faults, which
signal a robot's process, are refused then: they would hit K robots).

Faults (``--kill``, ``--hang``, ``--cont`` and the config's ``[[faults]]``)
are injected by the launcher: once the coordinator listens, it opens a Zenoh
client session of its own and listens to the mission ``clock``, and only then
starts the agents (so it hears every tick: the mission starts when they are
all up); it signals an agent's process when the clock reaches the fault's
timestep. Children are started with fork+exec, which is safe after Zenoh is
loaded as long as the child runs nothing but an already-resolved ``prctl``
before ``exec``. Hung
agents are killed at the end. What was injected, and at which timestep, is
added to the result as ``faults``.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..cli import UserError
from ..config import ConfigError
from ..fault_injection import FaultInjector, FaultSpecError, Injection, check_injections, parse_injection
from ..keys import KeyNameError, MissionKeys, check_chunk
from ..mission import build_mission
from ..transport.sessions import local_endpoint
from .coordinator import add_mission_arguments, agent_map_source, load_spec, robot_credential_file

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
SHUTDOWN_GRACE_S = 10.0
PR_SET_PDEATHSIG = 1
CLOCK_CONNECT_TIMEOUT_MS = 1000
VIEW_CONNECT_TIMEOUT_MS = 30000
VIEW_START_TIMEOUT_S = 60.0
COORDINATOR_RESTARTS = 5             # a coordinator killed more often than this is given up on


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_mission_arguments(parser)
    parser.add_argument("--agent-wait", type=float, default=60.0, help="seconds to wait for every robot (default 60)")
    parser.add_argument("--robots-per-process", type=int, default=1, metavar="K",
                        help="run the robot agents K to a process (tsotan robot-host; each still its own agent, "
                             "session and credential): for large fleets on one machine (default 1, as on robots)")
    # The lease follows the fleet unless given (transport.fleet_scale.fleet_lease_ms).
    parser.set_defaults(lease_ms=None)
    for action in parser._actions:
        if action.dest == "lease_ms":
            action.help = ("Zenoh lease in ms: a hung robot is seen after about this long (default 1000); "
                           "unless given, a fleet of more than 20 robots per core gets 50 ms per robot per core")
    parser.add_argument("--view", type=int, metavar="PORT",
                        help="also serve the live web view on http://127.0.0.1:PORT/ (tsotan view); prints the URL")
    parser.add_argument("--insecure", action="store_true",
                        help="an open hub: no credentials, no access control (for experiments on a trusted machine)")
    for action, what in (("kill", "SIGKILL robot ROBOT's agent"), ("hang", "SIGSTOP (hang) robot ROBOT's agent"),
                         ("cont", "SIGCONT a hung robot's agent (it rejoins)")):
        parser.add_argument(f"--{action}", action="append", default=[], metavar="ROBOT@T",
                            help=f"{what} when the mission clock reaches timestep T (repeatable)")
    # The old spelling of --cont; `coordinator --resume` means "continue from the journal", so it goes.
    parser.add_argument("--resume", action="append", default=[], metavar="ROBOT@T", dest="cont_deprecated",
                        help="deprecated spelling of --cont")


def mission_injections(args: argparse.Namespace, setup) -> tuple[Injection, ...]:
    """The config's [[faults]] and the command line's, checked against the mission's robots."""
    if args.cont_deprecated:
        print("tsotan launch: warning: --resume ROBOT@T is deprecated, use --cont ROBOT@T "
              "(tsotan coordinator --resume continues a mission from its journal)", file=sys.stderr, flush=True)
    injections = [Injection(fault.robot, fault.t, fault.kind) for fault in setup.faults]
    for action, texts in (("kill", args.kill), ("hang", args.hang), ("resume", args.cont + args.cont_deprecated)):
        injections += [parse_injection(text, action) for text in texts]
    return check_injections(injections, [robot.id for robot in setup.robots])


def _resolve_prctl():
    try:
        return ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


# Resolved once in the launcher: the child, between fork and exec, only calls it (no dlopen there,
# which matters once the launcher's own Zenoh threads run).
_PRCTL = _resolve_prctl()


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when the launcher goes away, however it goes."""
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, signal.SIGTERM)


def _spawn(command: list[str], **kwargs) -> subprocess.Popen:
    return subprocess.Popen(command, start_new_session=True, preexec_fn=_die_with_parent, **kwargs)


class StreamRelay:
    """Echoes a child's output stream to ours line by line, and notes when a line with `ready_words`
    has gone by."""

    def __init__(self, stream, target, ready_words: str | None = None) -> None:
        self.ready = threading.Event()
        self._thread = threading.Thread(target=self._relay, args=(stream, target, ready_words),
                                        name="child-output", daemon=True)
        self._thread.start()

    def _relay(self, stream, target, ready_words: str | None) -> None:
        for line in stream:
            target.write(line)
            target.flush()
            if ready_words is not None and ready_words in line:
                self.ready.set()

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def _stop_all(processes: list[subprocess.Popen], grace_s: float) -> None:
    deadline = time.monotonic() + grace_s
    for process in processes:
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.terminate()
    for process in processes:
        try:
            process.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class ClockWatcher:
    """The launcher's own Zenoh client: it hears the mission clock and feeds the fault injector."""

    def __init__(self, endpoint: str, keys: MissionKeys, injector: FaultInjector, lease_ms: int,
                 instance: str, credentials: Path | None) -> None:
        self.endpoint = endpoint
        self.instance = instance
        self.credentials = credentials
        self.keys = keys
        self.injector = injector
        self.lease_ms = lease_ms
        self.session = None

    def try_connect(self) -> bool:
        """Open the session if the hub is up now (it may still be starting)."""
        import zenoh

        from ..protocol import ClockTick, ProtocolError
        from ..transport.sessions import SessionOptions, client_config, open_guarded

        from ..transport.access import VIEWER
        options = SessionOptions(lease_ms=self.lease_ms, connect_timeout_ms=CLOCK_CONNECT_TIMEOUT_MS,
                                 credentials=None if self.credentials is None else str(self.credentials),
                                 user=VIEWER)
        try:
            self.session = open_guarded(client_config([self.endpoint], options))
        except zenoh.ZError:
            return False

        def on_clock(sample: zenoh.Sample) -> None:
            try:
                tick = ClockTick.decode(sample.payload.to_bytes(), sample.encoding)
            except ProtocolError:
                return
            if tick.instance == self.instance:   # only this run's clock (a forged or foreign tick injects nothing)
                self.injector.on_tick(tick.t)

        # Straight on Zenoh's thread: a signal is quick to send, and no Python thread is left behind.
        self.session.declare_subscriber(self.keys.clock, zenoh.handlers.Callback(on_clock, indirect=False))
        return True

    def close(self) -> None:
        if self.session is not None:
            from ..transport.sessions import close_session
            close_session(self.session)
            self.session = None


def _start_view(name: str, endpoint: str, port: int, lease_ms: int,
                config: Path | None) -> tuple[subprocess.Popen, str]:
    """Start `tsotan view` on the mission and wait until it listens to the bus and serves its page.

    It is started before the agents, so it hears the whole mission from its first tick."""
    command = [sys.executable, "-m", "tsotan_dist", "view", "--mission", name, "--connect", endpoint,
               "--port", str(port), "--lease-ms", str(lease_ms), "--connect-timeout-ms", str(VIEW_CONNECT_TIMEOUT_MS)]
    if config is not None:
        command += ["--config", str(config)]     # the read-only viewer credential of a secure hub
        submitter = config.with_name(config.name.replace(".viewer.json5", ".submitter.json5"))
        if submitter.is_file():                  # the console submits and cancels as the submitter, no more
            command += ["--submitter-config", str(submitter)]
    view = _spawn(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + VIEW_START_TIMEOUT_S
    while time.monotonic() < deadline:
        ready, _, _ = select.select([view.stdout], [], [], 0.1)
        if ready:
            line = view.stdout.readline()
            if line.startswith("tsotan view: http"):
                # Its later output (Zenoh warnings, errors) still reaches the terminal.
                StreamRelay(view.stdout, sys.stdout)
                StreamRelay(view.stderr, sys.stderr)
                return view, line.split()[2]
            if not line and view.poll() is not None:
                break
    _stop_all([view], 0.0)
    error = (view.stderr.read() or "").strip().splitlines()
    raise UserError(f"the live view did not start: {error[-1] if error else f'no page after {VIEW_START_TIMEOUT_S:g} s'}")


def check_view_port(port: int) -> None:
    """A --view port that cannot be served is refused before any hub or agent starts."""
    import socket
    if not 0 <= port <= 65535:
        raise UserError(f"--view must be a port in [0, 65535], got {port}")
    if port == 0:                      # any free port: nothing to check
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)     # as the view's server binds
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as error:
            raise UserError(f"--view {port}: cannot serve the live view on 127.0.0.1:{port}: "
                            f"{error.strerror or error}") from None


def write_mission_credentials(out: Path, mission: str, robot_ids: list[str], endpoint: str,
                              lease_ms: int) -> tuple[Path, Path]:
    """The mission's credentials beside the result, as `tsotan credentials` makes them (all 0600): the
    hub's secrets, one file per robot with its secret alone, the submitter's and viewer's client configs."""
    from ..transport.deployment import CredentialFiles, write_credentials

    files = CredentialFiles.beside(out)
    write_credentials(files, mission, robot_ids, endpoint, lease_ms=lease_ms, force=True, check_scheme=False)
    return files.secrets, files.submitter


def viewer_config(out: Path) -> Path:
    """The read-only viewer's client config written beside the result `out`."""
    return out.with_name(f"{out.stem}.viewer.json5")


def _add_faults_to_result(out: Path, records: list[dict]) -> None:
    if not out.is_file():
        return
    result = json.loads(out.read_text(encoding="utf-8"))
    result["faults"] = records
    out.write_text(json.dumps(result) + "\n", encoding="utf-8")


def _kill_hung(agents: dict[str, subprocess.Popen], hung: frozenset[str]) -> None:
    for robot_id in sorted(hung):
        process = agents[robot_id]
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()


def start_hosts(mission: str, commands: dict[str, list[str]], per_process: int) -> dict[str, subprocess.Popen]:
    """The agents of `commands` (robot id -> its `tsotan agent` command line), `per_process` to a
    `tsotan robot-host` process, each host reading its agents' arguments on its standard input."""
    started: dict[str, subprocess.Popen] = {}
    ids = list(commands)
    for first in range(0, len(ids), per_process):
        group = ids[first:first + per_process]
        host = _spawn([sys.executable, "-m", "tsotan_dist", "robot-host", "-", "--mission", mission], stdin=subprocess.PIPE,
                      stdout=subprocess.DEVNULL, text=True)
        # agent_command is `python -m agents.robot ARGS`: the host takes the ARGS.
        host.stdin.write(json.dumps({"agents": [commands[robot_id][3:] for robot_id in group]}))
        host.stdin.close()
        started.update(dict.fromkeys(group, host))
    return started


def run(args: argparse.Namespace) -> int:
    from agents.robot import agent_command, driver_arguments
    from coordinator.journal import default_journal_path
    from coordinator.service import HUB_READY, new_instance
    from ..transport.sessions import check_endpoints, read_config_file

    from ..transport.fleet_scale import fleet_lease_ms

    if args.robots_per_process < 1:
        raise UserError(f"--robots-per-process must be >= 1, got {args.robots_per_process}")
    spec = load_spec(args.config)
    try:
        setup = build_mission(spec, args.seed)
        name = check_chunk(args.mission or setup.name, "mission name")
        injections = mission_injections(args, setup)
    except (ConfigError, KeyNameError, FaultSpecError) as error:
        raise UserError(str(error)) from None
    if injections and args.robots_per_process > 1:
        raise UserError("faults signal a robot's process: with --robots-per-process "
                        f"{args.robots_per_process} each would hit every robot of its process; use 1")
    if args.lease_ms is None:
        args.lease_ms = fleet_lease_ms(len(setup.robots))
    try:
        listen = check_endpoints(args.listen or [DEFAULT_LISTEN], "--listen")
        if args.zenoh_config:       # checked here, so that its error is not taken for the endpoint's
            read_config_file(args.zenoh_config)
    except ValueError as error:
        raise UserError(str(error)) from None
    if args.view is not None:
        check_view_port(args.view)
    out = args.out or Path("results") / f"{name}-seed{setup.seed}.json"
    journal = default_journal_path(name, out)        # where the coordinator journals (it is given no --journal)
    instance = new_instance()   # this run's id: its agents act on nothing else (a restarted coordinator keeps it)
    coordinator = [sys.executable, "-m", "tsotan_dist", "coordinator", *([args.config] if args.config else []),
                   "--seed", str(setup.seed), "--mission", name, "--out", str(out), "--lease-ms", str(args.lease_ms),
                   "--agent-wait", str(args.agent_wait), "--instance", instance,
                   "--keep-rejected", str(args.keep_rejected), "--submit-rate", str(args.submit_rate),
                   *(["--insecure"] if args.insecure else [])]
    for endpoint in listen:
        coordinator += ["--listen", endpoint]
    if args.zenoh_config:
        coordinator += ["--zenoh-config", args.zenoh_config]
    connect = [local_endpoint(listen[0])]
    map_source = agent_map_source(spec)
    secrets_path = None
    agent_extra = ["--lease-ms", str(args.lease_ms)]
    if not setup.params.prefetches(setup.mission.tick_s):
        agent_extra.append("--no-prefetch")
    if args.insecure:
        print(f"tsotan launch: warning: --insecure: the hub on {listen[0]} is open, anyone who reaches it can "
              f"read and write mission {name}", file=sys.stderr, flush=True)
        how = f"tsotan submit --mission {name} --connect {connect[0]} X Y"
    else:
        secrets_path, submitter = write_mission_credentials(out, name, [r.id for r in setup.robots], connect[0],
                                                            args.lease_ms)
        coordinator += ["--credentials", str(secrets_path)]
        how = f"tsotan submit --mission {name} --config {submitter} X Y"
    print(f"tsotan launch: mission {name}, {len(setup.robots)} robots, hub {listen[0]} "
          f"(outside task generators connect there: {how})", flush=True)
    stopping = {"signal": None}

    def on_signal(signum, _frame):
        stopping["signal"] = signum

    def start_agents() -> dict[str, subprocess.Popen]:
        def own(robot_id: str) -> list[str]:   # each agent gets its robot's secret alone
            return [] if secrets_path is None else ["--credentials", str(robot_credential_file(str(secrets_path),
                                                                                                robot_id))]

        team = len(setup.robots)
        commands = {robot.id: agent_command(name, robot, connect, instance=instance, **map_source,
                                            extra=agent_extra + own(robot.id)
                                            + driver_arguments(setup.execution, team, k))
                    for k, robot in enumerate(setup.robots)}
        if args.robots_per_process == 1:
            return {robot_id: _spawn(command, stdout=subprocess.DEVNULL) for robot_id, command in commands.items()}
        return start_hosts(name, commands, args.robots_per_process)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    hub = _spawn(coordinator, stdout=subprocess.PIPE, text=True)
    relay = StreamRelay(hub.stdout, sys.stdout, HUB_READY)
    agents: dict[str, subprocess.Popen] = {}    # started once the hub listens (and the view and clock are up)
    while hub.poll() is None and stopping["signal"] is None and not relay.ready.wait(0.05):
        pass

    def give_up() -> None:
        _stop_all([hub], SHUTDOWN_GRACE_S)
        relay.join(1.0)
        for signum, handler in previous.items():
            signal.signal(signum, handler)

    if not relay.ready.is_set():
        # It never listened (its one-line error is on stderr already), or we were stopped first.
        give_up()
        return hub.returncode if hub.returncode not in (None, 0) else 1
    view = None
    if args.view is not None:
        try:
            view, url = _start_view(name, connect[0], args.view, args.lease_ms,
                                    None if secrets_path is None else viewer_config(out))
        except UserError:
            give_up()
            raise
        print(f"tsotan launch: live view at {url}", flush=True)
    pids: dict[str, int] = {}
    injector = FaultInjector(injections, pids,
                             report=lambda line: print(f"tsotan launch: {line}", file=sys.stderr, flush=True))
    watcher = ClockWatcher(connect[0], MissionKeys(name), injector, args.lease_ms, instance,
                           secrets_path) if injections else None
    # The clock is heard before any agent exists, so before the mission can start: no fault comes late.
    while watcher is not None and hub.poll() is None and stopping["signal"] is None and not watcher.try_connect():
        time.sleep(0.05)
    agents = start_agents()
    injector.add_pids({robot_id: process.pid for robot_id, process in agents.items()})
    try:
        forwarded = False
        restarts = 0
        while True:
            while hub.poll() is None:
                if stopping["signal"] is not None and not forwarded:
                    print(f"tsotan launch: {signal.Signals(stopping['signal']).name}: stopping the mission",
                          file=sys.stderr)
                    hub.send_signal(stopping["signal"])      # the coordinator names the signal the user sent
                    forwarded = True
                time.sleep(0.05)
            # A coordinator killed by a signal (not one we forwarded) is started again on its journal.
            if hub.returncode >= 0 or forwarded or stopping["signal"] is not None or \
                    restarts >= COORDINATOR_RESTARTS:
                break
            restarts += 1
            # Killed before it journaled anything (while starting up), it has nothing to resume: a fresh start.
            again = [*coordinator, "--resume"] if journal.is_file() else coordinator
            print(f"tsotan launch: the coordinator died ({signal.Signals(-hub.returncode).name}); restarting it"
                  f"{' with --resume' if journal.is_file() else ' (nothing journaled yet)'} "
                  f"({restarts}/{COORDINATOR_RESTARTS})", file=sys.stderr, flush=True)
            hub = _spawn(again, stdout=subprocess.PIPE, text=True)
            relay = StreamRelay(hub.stdout, sys.stdout, HUB_READY)
    finally:
        if watcher is not None:
            watcher.close()
        _stop_all([hub], SHUTDOWN_GRACE_S)
        _kill_hung(agents, injector.hung)
        _stop_all(list({process.pid: process for process in agents.values()}.values()), 5.0)
        if view is not None:
            view.terminate()
            _stop_all([view], 5.0)
        relay.join(2.0)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if injections:
        _add_faults_to_result(out, injector.records)
        if injector.pending:
            print(f"tsotan launch: {injector.pending} fault(s) were not injected: the mission ended first",
                  file=sys.stderr)
    if hub.returncode not in (0, 1):
        raise UserError(f"the coordinator exited with code {hub.returncode}")
    return hub.returncode

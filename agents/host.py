"""A robot host: several robot agents in one process, for launching a large fleet on one machine.

Each agent is still the agent a robot would run alone (`agents.robot.run_agent`):
its own Zenoh session logged in with its own credential, its own graph, cost
answers, keys and driver. What they share is the process: one interpreter
and its imported modules, one asyncio loop, one Zenoh runtime, the map's
grid (immutable) and the process's distance-field cache (`tsotan_dist.fields`:
robots of one graph shape read the same fields, so a field is searched and
held once per host instead of once per robot). That is what lets 1,000
robots fit on a machine with a few cores for tests; a real deployment runs
one agent per robot, on the robot.

A host ends when every agent has ended (each on its own shutdown, which the
coordinator sends to all), or on SIGTERM/SIGINT, which stops them all. An
agent that cannot run (say its login is refused) is reported on one line and
does not stop the others; the host's exit code is then 1.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from typing import Sequence

from .robot import AgentConfig, run_agent

log = logging.getLogger("agents.host")


async def run_host(configs: Sequence[AgentConfig], stop: asyncio.Event | None = None) -> int:
    """Run every agent of ``configs`` in this loop until each has ended; returns the exit code."""
    loop = asyncio.get_running_loop()
    stop = stop or asyncio.Event()
    stops = [asyncio.Event() for _ in configs]

    def stop_all() -> None:
        stop.set()
        for each in stops:
            each.set()

    handled = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        try:
            loop.add_signal_handler(signum, stop_all)
            handled.append(signum)
        except (NotImplementedError, RuntimeError, ValueError):   # not the main thread
            pass
    relay = loop.create_task(stop.wait())
    relay.add_done_callback(lambda _: stop_all())
    try:
        ended = await asyncio.gather(*(run_agent(config, each, handle_signals=False)
                                       for config, each in zip(configs, stops)), return_exceptions=True)
    finally:
        relay.cancel()
        for signum in handled:
            loop.remove_signal_handler(signum)
    code = 0
    for config, outcome in zip(configs, ended):
        if isinstance(outcome, BaseException):
            log.error("robot %s: %s", config.spec.id, outcome)
            code = 1
        elif outcome:
            code = outcome
    return code

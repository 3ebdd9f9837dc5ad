"""How many client sessions a mission hub admits: thin clients (a session each, nothing declared) opened
against a hub set up for a fleet of N robots, as the coordinator sets it (`transport.fleet_scale.hub_limits`),
and, side by side, against a hub with Zenoh's own limits (1,000 sessions, 100 handshakes in progress).

The clients are opened from a few worker processes at once (`--workers`), each holding its sessions until
every worker has opened all of its own, so the hub holds them all together. Prints, per hub: the sessions
admitted and refused (a worker stops at its first refusal), the time to open them, the hub's RSS, and the load average.

    python scripts/bench_hub_sessions.py --sessions 2000
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _client_worker(endpoint: str, count: int, opened, release) -> None:
    import zenoh

    from tsotan_dist.transport.sessions import SessionOptions, client_config, close_session, open_guarded
    sessions, refused = [], 0
    options = SessionOptions(connect_timeout_ms=10000)
    for _ in range(count):
        try:
            sessions.append(open_guarded(client_config([endpoint], options)))
        except zenoh.ZError:
            refused = count - len(sessions)   # a full hub stays full: the rest are not tried (10 s each)
            break
    opened.put((len(sessions), refused))
    release.wait()
    for session in sessions:
        close_session(session)


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def one_hub(sessions: int, workers: int, limits: dict | None) -> dict:
    from tsotan_dist.transport.sessions import SessionOptions, hub_config, open_session
    directory = tempfile.mkdtemp(prefix="hb", dir="/tmp")
    endpoint = f"unixsock-stream/{directory}/z.sock"
    context = multiprocessing.get_context("spawn")       # never fork a process that has opened Zenoh
    with open_session(hub_config([endpoint], SessionOptions(**(limits or {})))):
        opened, release = context.Queue(), context.Event()
        share = [sessions // workers + (1 if k < sessions % workers else 0) for k in range(workers)]
        began = time.perf_counter()
        processes = [context.Process(target=_client_worker, args=(endpoint, n, opened, release)) for n in share]
        for process in processes:
            process.start()
        counts = [opened.get(timeout=600) for _ in processes]
        elapsed = time.perf_counter() - began
        rss = _rss_mib()
        release.set()
        for process in processes:
            process.join(60)
    return {"hub": "fleet limits" if limits else "Zenoh defaults", "limits": limits, "asked": sessions,
            "admitted": sum(c[0] for c in counts), "refused": sum(c[1] for c in counts),
            "open_s": round(elapsed, 2), "hub_rss_mib": round(rss, 1), "load": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    from tsotan_dist.transport.fleet_scale import hub_limits
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sessions", type=int, default=2000, help="client sessions to open (default 2000)")
    parser.add_argument("--workers", type=int, default=8, help="processes opening them at once (default 8)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the hub with Zenoh's own limits")
    args = parser.parse_args(argv)
    rows = [one_hub(args.sessions, args.workers, hub_limits(args.sessions))]
    if not args.no_baseline:
        rows.append(one_hub(args.sessions, args.workers, None))
    for row in rows:
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())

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

    sudo python scripts/netbed.py demo          # make a bed, ping across it, remove it
    python scripts/netbed.py relay --listen 10.77.0.1:7448 --to 127.0.0.1:7447 --delay-ms 50 --jitter-ms 10
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import shutil
import signal
import subprocess
import sys
import uuid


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
    args = parser.parse_args()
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

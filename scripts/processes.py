"""Helpers the benchmarks share for the processes they start (no project imports: a benchmark may run
them against another checkout's ``PYTHONPATH``)."""

from __future__ import annotations

import os
import signal
import subprocess


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU seconds used so far by these processes (Linux /proc)."""
    total = 0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def end_processes(processes: list[subprocess.Popen], wait_s: float = 10) -> None:
    """SIGTERM every process still running, then wait for each (SIGKILL one that does not stop)."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    for process in processes:
        try:
            process.wait(wait_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()

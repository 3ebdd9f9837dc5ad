"""Hermetic launches for every test folder: each test gets its own unix-socket hub, mission name and
folder, and every process it started is ended (hung ones included: they are killed)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import uuid

import pytest

from launching import REPO, TSOTAN, end_processes, mission_processes, python_env
from result_schema import install_result_validation, validate_written_results

install_result_validation()      # before any test module imports mission_result


@pytest.fixture(autouse=True)
def results_follow_the_schema(request):
    """Every result file a test wrote (or had a process write) in its tmp_path matches tsotan.result/1."""
    yield
    folder = request.node.funcargs.get("tmp_path")
    if folder is not None and request.node.get_closest_marker("handmade_results") is None:
        validate_written_results(folder)


@pytest.fixture
def endpoint():
    directory = tempfile.mkdtemp(prefix="tl", dir="/tmp")   # unix socket paths must stay under 108 bytes
    try:
        yield f"unixsock-stream/{directory}/z.sock"
    finally:
        shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture
def mission():
    return f"test-{uuid.uuid4().hex[:12]}"


@pytest.fixture
def launcher(mission, tmp_path):
    """Start ``tsotan ...`` with stdout and stderr piped; with ``stderr_to_file=True`` stderr goes to a file
    (``process.stderr_path``) instead: agents log every message they drop, and a pipe nobody reads during
    a long run fills up and blocks them."""
    started: list[subprocess.Popen] = []

    def start(*args: str, stderr_to_file: bool = False) -> subprocess.Popen:
        stderr_path = tmp_path / f"stderr-{len(started)}.txt" if stderr_to_file else None
        with open(stderr_path or os.devnull, "w") as stderr_file:
            process = subprocess.Popen([*TSOTAN, *args], cwd=REPO, env=python_env(), stdout=subprocess.PIPE,
                                       stderr=stderr_file if stderr_to_file else subprocess.PIPE, text=True)
        process.stderr_path = stderr_path
        started.append(process)
        return process

    try:
        yield start
    finally:
        end_processes(started, signal.SIGINT)
        for line in mission_processes(mission):
            os.kill(int(line.split()[0]), signal.SIGKILL)

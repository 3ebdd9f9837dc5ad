"""The README's `tsotan` commands run as written in a fresh clone with nothing beside it: each parses, the
configs and examples it names are in the repository and load without ../shared, and the cells the task
generator example submits are free and reachable on the built-in mission's map."""

import re
import shlex
import shutil
from pathlib import Path

import pytest

from tsotan_dist.cli import COMMANDS, build_parser
from tsotan_dist.config import MissionSpec, load_config
from tsotan_dist.mission import build_mission

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")
PLACEHOLDER = re.compile(r"\[|\.\.\.|\b[A-Z][A-Z_]{2,}\b(?!-)")      # [OPTION], ..., NAME: not a runnable command


def readme_commands() -> list[str]:
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", README, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("tsotan "):
                commands.append(line)
    # Inline ones are often fragments ("`tsotan agent --no-prefetch`"): those that name a file are commands.
    commands += [c for c in re.findall(r"`(tsotan [a-z]+ [^`]*)`", README) if re.search(r"(configs|examples)/", c)]
    return sorted({c for c in commands if not PLACEHOLDER.search(c.replace("COORDINATOR-HOST", "host"))})


COMMAND_LINES = readme_commands()


def test_the_readme_has_runnable_commands():
    assert len(COMMAND_LINES) >= 10 and any("configs/fleet-50.toml" in c for c in COMMAND_LINES)


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    """The repository's configs in a folder with nothing beside it (no ../shared)."""
    folder = tmp_path_factory.mktemp("bare") / "clone"
    shutil.copytree(REPO / "configs", folder / "configs")
    return folder


@pytest.mark.parametrize("line", COMMAND_LINES)
def test_a_readme_command_parses_and_its_files_are_in_a_bare_clone(line, clone):
    argv = shlex.split(line)[1:]
    assert argv[0] in COMMANDS, line
    build_parser(argv[0]).parse_args(argv)          # exits (a failed test) on an option it does not take
    for word in argv:
        assert not word.startswith("../"), f"{line}: names a file outside a bare clone"
        if word.startswith("configs/"):
            build_mission(load_config(clone / word))     # the map too: a file it names must be in the clone
        elif word.startswith("examples/"):
            assert (REPO / word).is_file(), word


def test_the_task_generator_example_submits_free_reachable_cells_of_the_built_in_map():
    cells = re.search(r"for x, y in (\[[^\]]*\])", README)
    assert cells is not None
    setup = build_mission(MissionSpec())
    graph_cells = set(setup.grid.free_cells())
    for cell in eval(cells.group(1)):          # a literal list of pairs, taken from the README
        assert cell in graph_cells, f"{cell} is not a free cell of the built-in mission's map"


def test_the_readme_runs_the_suite_exactly_as_ci_does():
    ci = [line.split("#")[0].strip() for line in (REPO / ".ci" / "run").read_text().splitlines()]
    (suite,) = [line for line in ci if line.startswith("python3 -m pytest")]
    assert f"pip install '.[test]' && {suite}\n" in README

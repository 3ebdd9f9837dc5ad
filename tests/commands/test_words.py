"""What the commands say about themselves: help for every option, defaults shown, one meaning per flag."""

import argparse

import pytest

from tsotan_dist.cli import COMMANDS, build_parser, main


def parser_of(name: str) -> argparse.ArgumentParser:
    return build_parser(name).commands[name]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_has_a_help_line(name):
    missing = [action.dest for action in parser_of(name)._actions if not action.help]
    assert missing == [], f"tsotan {name}: options without help: {missing}"


@pytest.mark.parametrize("name", ["launch", "coordinator", "agent", "submit", "view"])
def test_the_lease_default_is_shown(name):
    assert "(default 1000)" in parser_of(name).format_help().replace("\n", " ").replace("  ", " ")


def test_the_default_mission_is_called_by_its_name():
    text = " ".join(parser_of("launch").format_help().split())
    assert "demo mission" not in text and "mission named `default`" in text


def test_version(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["--version"])
    assert stopped.value.code == 0 and capsys.readouterr().out.startswith("tsotan ")


def test_launch_cont_continues_a_hung_robot_and_the_old_resume_spelling_still_works(capsys):
    from tsotan_dist.commands.launch import mission_injections
    from tsotan_dist.config import MissionSpec
    from tsotan_dist.mission import build_mission

    setup = build_mission(MissionSpec())
    new = parser_of("launch").parse_args(["--hang", "r1@4", "--cont", "r1@9"])
    assert [(i.robot, i.t, i.action) for i in mission_injections(new, setup)] == [("r1", 4, "hang"), ("r1", 9, "resume")]
    assert capsys.readouterr().err == ""
    old = parser_of("launch").parse_args(["--hang", "r1@4", "--resume", "r1@9"])
    assert mission_injections(old, setup) == mission_injections(new, setup)
    assert "--resume ROBOT@T is deprecated, use --cont ROBOT@T" in capsys.readouterr().err

"""The command line keeps its contract: known commands, honest exit codes."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from agent.cli.main import COMMANDS, build_parser, main


def test_help_lists_every_contract_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("validate", "plan", "sim", "run", "go", "certs"):
        assert name in out


def test_unimplemented_commands_fail_honestly() -> None:
    parser = build_parser()
    for name, (module, _) in COMMANDS.items():
        if module is None:
            args = parser.parse_args([name])
            assert args.func(args) == 1


def test_module_entry_point_runs() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "agent", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0
    assert "swarmplan" in proc.stdout


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """``swarmplan`` (as "") and each of its sub-commands, and ``swarmplan-vehicle``."""
    from sitl.cli import build_parser as vehicle_parser

    top = build_parser()
    action = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return {"": top, **action.choices, "swarmplan-vehicle": vehicle_parser()}


@pytest.mark.parametrize("name", list(_parsers()))
def test_help_is_for_users(name: str) -> None:
    """No reST markup, no pointers into the source or its developer files, every option said."""
    parser = _parsers()[name]
    text = parser.format_help()
    assert "``" not in text
    assert ".md" not in text and "Vehicle." not in text, text
    for action in parser._actions:
        if action.option_strings and action.help != argparse.SUPPRESS:
            assert action.help, f"{name}: {action.option_strings} has no help"


def test_every_command_names_the_mission_file_alike() -> None:
    named = {}
    for name, parser in _parsers().items():
        for action in parser._actions:
            if action.dest == "mission":
                named[name] = action.metavar
    assert set(named) >= {"validate", "plan", "sim", "run", "go"}
    assert set(named.values()) == {"MISSION.yaml"}, named


def test_run_log_level_lists_its_values_in_any_case() -> None:
    run = _parsers()["run"]
    action = next(a for a in run._actions if a.dest == "log_level")
    assert action.help is not None and "DEBUG" in action.help and "WARNING" in action.help
    args = run.parse_args(["--mission", "m.yaml", "--id", "uav1", "--vehicle", "udpin://:1",
                           "--log-level", "debug"])
    assert args.log_level == "DEBUG"
    with pytest.raises(SystemExit):
        run.parse_args(["--mission", "m.yaml", "--id", "uav1", "--vehicle", "u",
                        "--log-level", "loud"])


def test_vehicle_control_port_help_lists_the_commands_the_vehicle_takes() -> None:
    from sitl.vehicle import Vehicle, VehicleConfig

    usage = Vehicle(VehicleConfig()).control("bogus").removeprefix("error: expected one of: ")
    help_text = " ".join(_parsers()["swarmplan-vehicle"].format_help().split())
    assert " ".join(usage.split()) in help_text

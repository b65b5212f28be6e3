"""The command line keeps its contract: known commands, honest exit codes."""

from __future__ import annotations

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

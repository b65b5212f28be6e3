"""Every invalid mission in tests/data/invalid is refused with exit 2, naming the field.

Each file's first line says what the error must name (``# expect: threats[0].radius_m``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agent.cli.main import main

INVALID = sorted((Path(__file__).parent / "data" / "invalid").glob("*.yaml"))
ROOT = Path(__file__).resolve().parent.parent


def _expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: FIELD'"
    return first.removeprefix("# expect: ").strip()


def test_there_are_enough_invalid_cases() -> None:
    assert len(INVALID) >= 25


@pytest.mark.parametrize("path", INVALID, ids=[p.stem for p in INVALID])
def test_invalid_mission_names_its_field(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(path)]) == 2
    out = capsys.readouterr()
    assert "ok" not in out.out.split()
    error_lines = [line.strip() for line in out.err.splitlines()[1:]]
    assert error_lines, out.err
    expected = _expected(path)
    named = [line for line in error_lines if line.startswith(expected)
             or (line.startswith(str(path)) and expected in line)]
    assert named, f"no error names {expected!r}:\n{out.err}"


@pytest.mark.parametrize("name", ["negative-radius", "yaml-syntax-error", "duplicate-uav-id"])
def test_invalid_mission_through_the_real_command(name: str) -> None:
    path = next(p for p in INVALID if p.stem == name)
    proc = subprocess.run([sys.executable, "-m", "agent", "validate", str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert _expected(path) in proc.stderr
    assert proc.stdout == ""


def test_missing_file_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err

"""Packaging as CI does it: sdist, wheel from the sdist, a fresh venv, the installed CLI.

The work is in ``deploy/check-package.sh`` (also a CI step on its own); about 30 s with a warm
pip cache, longer the first time (it installs the dependencies into the fresh venv).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.extended  # sdist, wheel and a fresh venv; CI runs it
def test_wheel_installs_into_a_fresh_venv_and_runs() -> None:
    if importlib.util.find_spec("build") is None:
        pytest.skip("the `build` package is not installed (it is in the test extra)")
    proc = subprocess.run(
        ["bash", str(REPO / "deploy" / "check-package.sh")],
        env={"PYTHON": sys.executable, "PATH": "/usr/bin:/bin", "HOME": str(Path.home())},
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    steps = [line for line in proc.stdout.splitlines() if line.startswith("== ")]
    assert steps[-1] == "== ok"
    assert "== swarmplan install-service from the wheel" in steps

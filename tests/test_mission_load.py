"""The agent's mission loader: validation in a child process gives what ``load_mission`` gives."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agent.mission.config import MissionError, load_mission
from agent.mission.load import load_mission_isolated

ROOT = Path(__file__).resolve().parent.parent


def test_same_mission_as_in_process() -> None:
    path = ROOT / "mission_configs" / "paper-4uav.yaml"
    assert load_mission_isolated(path) == load_mission(path)


def test_same_errors_as_in_process(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "mission_configs" / "paper-4uav.yaml").read_text()
    bad.write_text(text.replace("safe_distance_m: 20.0", "safe_distance_m: -3"))
    with pytest.raises(MissionError) as expected:
        load_mission(bad)
    with pytest.raises(MissionError) as got:
        load_mission_isolated(bad)
    assert got.value.errors == expected.value.errors and len(got.value.errors) >= 1


def test_the_agent_process_never_imports_pydantic() -> None:
    """What ``swarmplan run`` imports before its event loop starts (CLI, runtime, the loader)."""
    code = (
        "import sys\n"
        "import agent.cli.main, agent.runtime.agent\n"
        "agent.cli.main.build_parser()\n"
        "from agent.mission.load import load_mission_isolated\n"
        "load_mission_isolated('mission_configs/paper-4uav.yaml')\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pydantic'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "[]"

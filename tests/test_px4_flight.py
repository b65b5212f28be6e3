"""The agents fly their plans on real PX4: paper-2uav and paper-4uav at 1x on PX4 SIH instances
(``sim --px4``).

Runs only where ``PX4_BUILD`` points at a ``px4_sitl_default`` build folder made by hand (the
README's "fly real PX4"; nothing of PX4 is committed, and CI never builds it). Judged on PX4's
own position reports (the relay's ground truth): every UAV reaches its target within 1.25 times
its planned duration, with at most two deviation replans, and d_s holds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.mission.config import load_mission
from planners.timing import fly
from tests.flights import check_safety

ROOT = Path(__file__).resolve().parent.parent
BUILD = os.environ.get("PX4_BUILD", "")
MISSIONS = [ROOT / "mission_configs" / f"{name}.yaml" for name in ("paper-2uav", "paper-4uav")]
MAX_DURATION_RATIO = 1.25
"""Flown over planned time of each UAV's first plan (issue 16's target on real PX4)."""
MAX_DEVIATION_REPLANS = 2

pytestmark = [
    pytest.mark.extended,
    pytest.mark.skipif(not BUILD, reason="PX4_BUILD (a px4_sitl_default build folder) not set"),
]


def _flown_over_planned(rep: dict[str, Any], uav: str, path: Path) -> float:
    """Target reached after the first plan's upload, over that plan's predicted duration."""
    mission = load_mission(path)
    own = [e for e in rep["events"] if e.get("observer") == uav]
    plan = next(e for e in own if e["kind"] == "plan")
    accepted = next(e for e in own if e["kind"] == "mission_accepted"
                    and e.get("epoch") == plan["epoch"] and e.get("revision") == plan["revision"])
    reached = next(e for e in own if e["kind"] == "target_reached")
    traj = fly(mission.scene, uav, np.array(plan["waypoints_enu"]), depart_s=plan["depart_s"])
    return float(reached["t_s"] - accepted["t_s"]) / (traj.arrive_s - traj.depart_s)


@pytest.mark.parametrize("path", MISSIONS, ids=[p.stem for p in MISSIONS])
def test_the_paper_missions_fly_their_plans_on_real_px4(path: Path, tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    argv = [sys.executable, "-m", "agent", "sim", str(path), "--px4", BUILD,
            "--speedup", "1", "--duration", "420", "--quiet", "--report", str(report),
            "--logs", str(tmp_path / "logs")]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    assert report.exists(), out
    rep = json.loads(report.read_text())
    check_safety(rep, f"real PX4 {path.stem}, logs in {tmp_path / 'logs'}")
    assert proc.returncode == 0 and rep["summary"]["ok"], out
    for uav, entry in rep["uavs"].items():
        assert entry["reached_target"], (uav, out)
        assert entry["plans_by_cause"].get("deviation", 0) <= MAX_DEVIATION_REPLANS, (uav, out)
        assert _flown_over_planned(rep, uav, path) <= MAX_DURATION_RATIO, (uav, out)

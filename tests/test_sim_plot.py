"""The ``sim --png`` picture is produced and shows something (not a blank canvas)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agent.sim.mission import MissionView
from agent.sim.plot import draw_sim
from agent.sim.track import ThreatCircle, UavTrack

pytest.importorskip("matplotlib")


def test_png_is_written_and_not_blank(tmp_path: Path) -> None:
    mission = MissionView(
        name="m", origin=(47.0, 8.0, 400.0), fleet={"uav1": (0.0, 15.0), "uav2": (0.0, -15.0)},
        start_center=(0.0, 0.0), start_radius_m=50.0, safe_distance_m=20.0,
        threats=(ThreatCircle("radar", (300.0, 0.0), 80.0),),
    )  # fmt: skip
    t = np.arange(0.0, 60.0, 0.5)
    tracks = {
        u: UavTrack(u, t, np.column_stack([10.0 * t, np.full_like(t, y), np.full_like(t, 30.0)]))
        for u, y in (("uav1", 120.0), ("uav2", -120.0))
    }
    events = [
        {
            "t_s": 0.1,
            "kind": "plan",
            "observer": u,
            "uav": u,
            "channel": "top",
            "waypoints_enu": [[0.0, y, 30.0], [600.0, y, 30.0]],
        }
        for u, y in (("uav1", 120.0), ("uav2", -120.0))
    ] + [{"t_s": 30.0, "kind": "mission_accepted", "observer": "uav1", "uav": "uav1"}] * 2
    faults = [{"t_s": 20.0, "kind": "kill-agent", "uav": "uav2"}]
    out = tmp_path / "sim.png"
    report = {"events": events, "faults": faults,
              "summary": {"min_separation_in_flight_uavs": ["uav1", "uav2"],
                          "min_separation_in_flight_m": 240.0,
                          "min_separation_in_flight_t_s": 10.0}}
    draw_sim(out, mission, report, tracks)
    assert out.stat().st_size > 10_000
    import matplotlib.image as mpimg

    img = mpimg.imread(str(out))
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert float(np.std(img[..., :3])) > 0.01  # lines, circles, text: not one flat colour

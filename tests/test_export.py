"""Exports carry exactly the plan: QGC plans, GeoJSON and the picture, from the plan JSON.

The plan here is built by hand (straight legs through each gate) so that the exporters are
tested on known geometry, independent of the planner; tests/test_plan_cli.py runs the real one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.cli.plan import plan_document
from agent.export.geojson import geojson_document
from agent.export.qgc import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT, write_qgc_plans
from agent.mission.config import Mission, load_mission
from planners.scene import Trajectory

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class _Violation:
    kind: str
    detail: str


@dataclass(frozen=True)
class _Result:
    trajectory: Trajectory | None
    violations: tuple[_Violation, ...] = ()


@dataclass(frozen=True)
class _Plan:
    allocation: dict[str, str]
    results: dict[str, _Result]
    objective: float = 0.5
    allocation_time_s: float = 0.001
    plan_time_s: dict[str, float] = field(default_factory=dict)
    min_separation_m: float = 30.0


def hand_plan(mission: Mission) -> _Plan:
    """Each UAV flies start -> its gate (spread along it) -> its own target slot."""
    channels = mission.scene.channels
    allocation: dict[str, str] = {}
    results: dict[str, _Result] = {}
    for k, uav in enumerate(mission.fleet):
        ch = channels[0] if uav.start[1] > 0 else channels[-1]
        allocation[uav.id] = ch.name
        (ax, ay), (bx, by) = ch.gate
        s = 0.2 + 0.15 * (k % 4)
        via = (ax + s * (bx - ax), ay + s * (by - ay))
        z = mission.scene.cruise_altitude_m
        wps = [[*uav.start, z], [*via, z], [*mission.target_slots[k], z]]
        traj = Trajectory(uav.id, np.array(wps), speed_m_s=mission.scene.speed_m_s)
        results[uav.id] = _Result(traj)
    return _Plan(allocation, results, plan_time_s={u: 0.01 for u in allocation})


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")


@pytest.fixture(scope="module")
def doc(mission: Mission) -> dict[str, Any]:
    return plan_document(mission, hand_plan(mission), seed=0)


def test_plan_json_has_the_contract_keys(mission: Mission, doc: dict[str, Any]) -> None:
    assert {"mission", "origin", "safe_distance_m", "threats", "channels", "allocation",
            "objective", "allocation_time_s", "uavs", "min_separation_m"} <= set(doc)
    assert doc["threats"][0] == {"name": "radar", "center_enu": [700.0, 0.0], "radius_m": 200.0}
    assert doc["channels"][0]["gate_enu"] == [[700.0, 200.0], [700.0, 500.0]]
    for uav in mission.fleet:
        u = doc["uavs"][uav.id]
        assert {"channel", "speed_m_s", "depart_s", "waypoints_enu", "waypoints_geodetic",
                "length_m", "plan_time_s"} <= set(u)
        assert u["waypoints_enu"][0][:2] == list(uav.start)
        # altitude AMSL = origin.alt + up; lat/lon from the origin's ENU frame
        assert u["waypoints_geodetic"][0][2] == pytest.approx(488.0 + 30.0)
        assert u["waypoints_geodetic"][0][1] == pytest.approx(8.545594, abs=1e-9)
        north_deg = uav.start[1] / 111_200.0
        assert u["waypoints_geodetic"][0][0] == pytest.approx(47.397742 + north_deg, abs=2e-6)
    json.dumps(doc, allow_nan=False)


def test_qgc_plans_carry_the_json_waypoints(mission: Mission, doc: dict[str, Any],
                                            tmp_path: Path) -> None:
    paths = write_qgc_plans(mission, doc, tmp_path / "qgc")
    assert sorted(p.name for p in paths) == [f"{u.id}.plan" for u in mission.fleet]
    for path in paths:
        plan = json.loads(path.read_text(encoding="utf-8"))
        uav = doc["uavs"][path.stem]
        assert (plan["fileType"], plan["version"], plan["groundStation"]) == \
            ("Plan", 1, "QGroundControl")
        m = plan["mission"]
        assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 12, 2)
        assert m["hoverSpeed"] == m["cruiseSpeed"] == uav["speed_m_s"]
        items = m["items"]
        assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
        speed = [it for it in items if it["command"] == MAV_CMD_DO_CHANGE_SPEED]
        assert len(speed) == 1 and speed[0]["params"][1] == uav["speed_m_s"]
        wps = [it for it in items if it["command"] == MAV_CMD_NAV_WAYPOINT]
        assert all(it["frame"] == 3 and it["autoContinue"] and it["type"] == "SimpleItem"
                   for it in wps)
        got = np.array([it["params"][4:7] for it in wps], dtype=float)
        want = np.array(uav["waypoints_geodetic"], dtype=float)
        assert got.shape == want.shape
        np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-7, rtol=0)
        np.testing.assert_allclose(got[:, 2], want[:, 2] - mission.origin.alt, atol=1e-3)
        assert m["plannedHomePosition"][:2] == pytest.approx(want[0, :2], abs=1e-9)
        fence = plan["geoFence"]
        assert fence["version"] == 2 and fence["circles"] == []
        (poly,) = fence["polygons"]
        assert poly["inclusion"] is True and len(poly["polygon"]) == 4
        lat, lon = np.array(poly["polygon"]).T
        signed = float(np.dot(lon, np.roll(lat, -1)) - np.dot(lat, np.roll(lon, -1)))
        assert signed < 0, "QGC expects the fence clockwise"
        assert plan["rallyPoints"] == {"version": 2, "points": []}


def _ring_area(ring: list[list[float]]) -> float:
    x, y = np.array(ring).T
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(y[:-1], x[1:]))


def test_geojson_is_valid_rfc7946(mission: Mission, doc: dict[str, Any]) -> None:
    gj = json.loads(json.dumps(geojson_document(mission, doc)))
    assert gj["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in gj["features"]]
    assert kinds.count("trajectory") == 4 and kinds.count("threat") == 1
    assert kinds.count("gate") == 2
    assert {"geofence", "start_area", "target_area"} <= set(kinds)
    for f in gj["features"]:
        assert f["type"] == "Feature" and isinstance(f["properties"], dict)
        geom = f["geometry"]
        if geom["type"] == "LineString":
            positions = geom["coordinates"]
            assert len(positions) >= 2
        else:
            assert geom["type"] == "Polygon"
            (ring,) = geom["coordinates"]
            assert len(ring) >= 4 and ring[0] == ring[-1], "rings are closed"
            assert _ring_area(ring) > 0, "exterior rings run counter-clockwise"
            positions = ring
        for pos in positions:
            lon, lat = pos[0], pos[1]
            assert 8.5 < lon < 8.6 and 47.3 < lat < 47.5, "[lon, lat] order"
    line = next(f for f in gj["features"] if f["properties"].get("uav") == "uav1")
    want = doc["uavs"]["uav1"]["waypoints_geodetic"]
    assert [p[:2] for p in line["geometry"]["coordinates"]] == [[w[1], w[0]] for w in want]
    threat = next(f for f in gj["features"] if f["properties"]["kind"] == "threat")
    ring = np.array(threat["geometry"]["coordinates"][0])
    geo_center = mission.origin.to_geodetic([mission.scene.threats[0].center])[0]
    metres = np.hypot((ring[:, 0] - geo_center[1]) * 111_320 * math.cos(math.radians(47.4)),
                      (ring[:, 1] - geo_center[0]) * 111_200)
    assert np.all(np.abs(metres - 200.0) < 2.0)


def test_png_is_drawn_and_not_blank(mission: Mission, doc: dict[str, Any],
                                    tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib import image

    from agent.export.plot import closest_approach, draw_plan

    out = tmp_path / "plan.png"
    draw_plan(mission, doc, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 20_000
    pixels = image.imread(out)
    assert pixels.shape[0] > 400 and pixels.shape[1] > 600
    assert float(pixels[..., :3].std()) > 0.05
    a, b, d_m, _ = closest_approach(doc) or ("", "", math.nan, 0.0)
    assert {a, b} <= set(doc["uavs"]) and a != b
    assert 0.0 < d_m < 200.0

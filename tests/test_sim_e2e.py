"""The whole swarm in ``sim``: real agents, real vehicles, judged on the ground truth.

Each case flies the paper's 4-UAV scene through ``swarmplan sim`` (two flights at a time in the
background, see :mod:`tests.flights`) and asserts on its report: every surviving UAV reached its
target, the flown separation never fell below d_s (ghosts included), no sample entered a
threat, and all agents computed the same allocation digest in every epoch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest

from agent.mission.config import load_mission
from tests.flights import RERUN_UNLESS_UNSAFE, Flight, FlightResult

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "mission_configs" / "paper-4uav.yaml"
MAX_DEVIATION_REPLANS = 2
"""Per UAV, in a flight whose vehicles fly 15 % slower or 10 % faster than told (issue 16)."""

pytestmark = [
    pytest.mark.slow,
    # A whole-swarm flight on a shared 2-core machine: one rerun (shown as R) for a UAV late
    # to its target, never for a broken d_s or a threat entered (tests.flights.check_safety).
    RERUN_UNLESS_UNSAFE,
    pytest.mark.skipif(not MISSION.exists(), reason="mission_configs/paper-4uav.yaml missing"),
]


FLIGHTS = {
    "test_paper_scene_four_uavs_with_skewed_clocks": Flight(
        MISSION, ("--clock-skew", "uav1=4.0", "--clock-skew", "uav3=-2.5")
    ),
    "test_kill_agent_mid_flight_survivors_replan_around_the_ghost": Flight(
        MISSION, ("--kill-agent", "uav2@8")
    ),
    "test_kill_uav_survivors_replan": Flight(MISSION, ("--kill-uav", "uav4@7")),
    "test_join_mid_flight": Flight(MISSION, ("--join", "uav5@6")),
    "test_freeze_and_thaw_rejoins_cleanly": Flight(
        MISSION, ("--freeze", "uav1@5", "--thaw", "uav1@9")
    ),
    "test_a_slow_and_a_fast_vehicle_keep_their_plans_clock": Flight(
        MISSION, ("--slow", "uav2=0.85@0", "--slow", "uav3=1.1@0"), duration_s=150.0
    ),
}


def assert_safe_and_arrived(rep: dict[str, Any], output: str) -> None:
    s = rep["summary"]
    assert s["ok"], (s["problems"], output)
    for uav, entry in rep["uavs"].items():
        if entry["agent"] == "running":
            assert entry["reached_target"], (uav, entry)
        assert not entry["entered_threat"], uav
    assert s["min_separation_m"] >= s["safe_distance_m"]
    assert s["threat_samples"] == 0
    digests: dict[int, set[str]] = {}
    for ev in rep["events"]:
        if ev["kind"] == "allocation":
            digests.setdefault(ev["epoch"], set()).add(ev["digest"])
    assert digests and all(len(d) == 1 for d in digests.values()), digests


def flown_enu(track: Path, uav: str) -> np.ndarray:
    """Ground truth of one UAV: rows (t_s, east, north) [s, m] about the mission origin."""
    o = load_mission(MISSION).origin
    rows = [r.split(",") for r in track.read_text().splitlines()[1:]]
    mine = np.array([[float(t), float(la), float(lo), float(al)] for t, u, la, lo, al in rows
                     if u == uav])
    e, n, _ = pymap3d.geodetic2enu(mine[:, 1], mine[:, 2], mine[:, 3], o.lat, o.lon, o.alt)
    return np.column_stack((mine[:, 0], e, n))


def test_paper_scene_four_uavs_with_skewed_clocks(flight: FlightResult) -> None:
    """Two agents' wall clocks are off by seconds: plans are relative to each announcement's
    receipt, so the swarm still flies in step."""
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert sorted(rep["uavs"]) == ["uav1", "uav2", "uav3", "uav4"]
    assert_safe_and_arrived(rep, out)
    assert all(e["missions_uploaded"] >= 1 for e in rep["uavs"].values())


def test_kill_agent_mid_flight_survivors_replan_around_the_ghost(flight: FlightResult) -> None:
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert rep["faults"][0]["kind"] == "kill-agent" and rep["faults"][0]["uav"] == "uav2"
    assert rep["uavs"]["uav2"]["agent"] == "killed"
    assert_safe_and_arrived(rep, out)
    replans = [r for r in rep["summary"]["replans"] if r["uav"] == "uav2"]
    assert sorted(r["survivor"] for r in replans) == ["uav1", "uav3", "uav4"]
    assert all(r["total_s"] is not None for r in replans), replans


@pytest.mark.extended  # a whole flight; CI runs it
def test_kill_uav_survivors_replan(flight: FlightResult) -> None:
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert rep["uavs"]["uav4"]["vehicle"] == "killed" and rep["uavs"]["uav4"]["agent"] == "killed"
    assert_safe_and_arrived(rep, out)
    assert [f["kind"] for f in rep["faults"]] == ["kill-uav"]


def test_join_mid_flight(flight: FlightResult) -> None:
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert rep["uavs"]["uav5"]["joined"] and rep["uavs"]["uav5"]["reached_target"]
    assert rep["uavs"]["uav5"]["missions_uploaded"] >= 1
    assert_safe_and_arrived(rep, out)


@pytest.mark.extended  # a whole flight; CI runs it
def test_freeze_and_thaw_rejoins_cleanly(flight: FlightResult) -> None:
    """The frozen agent's autopilot flies on; the others ghost it. Thawed, it is rank 0 again:
    it must not replan from its stale pre-freeze telemetry, and its new plan keeps d_s from
    what the lower-priority UAVs fly until they have reacted (the reaction horizon)."""
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert_safe_and_arrived(rep, out)
    lost = [r for r in rep["summary"]["replans"] if r["fault"] == "freeze"]
    assert lost and all(r["detection_s"] is not None for r in lost), lost
    # Thawed, uav1 noticed the pause and plans only from where its vehicle really was (its
    # queued telemetry was 190 m stale once, and the plan flew it back into uav2).
    ev1 = [e for e in rep["events"] if e["observer"] == "uav1"]
    resumed = [e["t_s"] for e in ev1 if e["kind"] == "resumed"]
    assert resumed, [e["kind"] for e in ev1]
    track = flown_enu(flight.folder / "track.csv", "uav1")
    for plan in (e for e in ev1 if e["kind"] == "plan" and e["t_s"] > resumed[0]):
        near = track[(track[:, 0] > plan["t_s"] - 10.0) & (track[:, 0] < plan["t_s"] + 20.0)]
        gap_m = np.hypot(*(near[:, 1:3] - plan["waypoints_enu"][0][:2]).T).min()
        assert gap_m < 30.0, (plan["t_s"], plan["waypoints_enu"][0], gap_m)
    finals = {u: e["final_epoch"] for u, e in rep["uavs"].items()}
    if len(set(finals.values())) != 1:
        # Known, reported on issue 4: after a freeze longer than the lease, the Zenoh mesh can
        # stay partial (some peers never see the thawed agent's token again, while it still
        # sees them), so it announces epochs they never hear. Flight safety held above.
        pytest.xfail(f"thawed agent not rejoined by every peer: final epochs {finals}")


@pytest.mark.extended  # a whole flight; CI runs it
def test_a_slow_and_a_fast_vehicle_keep_their_plans_clock(flight: FlightResult) -> None:
    """uav2's vehicle flies 15 % slower than it is told, uav3's 10 % faster, from the go on.
    The speed commands keep both on their plans' clocks (the plans themselves are timed as PX4
    flies): every UAV arrives, d_s holds on ground truth, at most two deviation replans each."""
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert_safe_and_arrived(rep, out)
    assert sorted((f["kind"], f["uav"]) for f in rep["faults"]) == [("slow", "uav2"),
                                                                     ("slow", "uav3")]
    for uav, entry in rep["uavs"].items():
        assert entry["plans_by_cause"].get("deviation", 0) <= MAX_DEVIATION_REPLANS, (uav, out)

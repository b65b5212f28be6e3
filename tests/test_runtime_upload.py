"""agent.runtime.upload: nothing the safety gate refuses reaches the vehicle; what is flown in
flight starts just ahead of the plan's start."""

from __future__ import annotations

import numpy as np
import pytest

from agent.protocol.round import decide
from agent.runtime.upload import FIRST_ITEM_M, Uploader, from_just_ahead
from agent.swarm.messages import Status
from planners.scene import Trajectory
from tests.runtime_kit import crew, fed_vehicle, world


def test_the_in_flight_mission_starts_far_enough_ahead_to_fly_through() -> None:
    traj = Trajectory("u", np.array([[0, 0, 30], [200, 0, 30], [200, 200, 30]], dtype=float),
                      speed_m_s=10.0, depart_s=4.0)
    # 1.5 s is only 15 m: closer than PX4 can turn into, so the first item is 35 m ahead
    flown = from_just_ahead(traj, 1.5)
    np.testing.assert_allclose(flown.waypoints[0], [FIRST_ITEM_M, 0.0, 30.0])
    assert flown.depart_s == pytest.approx(4.0 + FIRST_ITEM_M / 10.0)
    np.testing.assert_allclose(flown.waypoints[1:], traj.waypoints[1:])
    assert from_just_ahead(traj, 5.0).waypoints[0][0] == pytest.approx(50.0)  # the lead rules
    # past a short first leg the head lies on the next one: never the start itself
    bent = Trajectory("u", np.array([[0, 0, 30], [20, 0, 30], [20, 200, 30]], dtype=float),
                      speed_m_s=10.0)
    np.testing.assert_allclose(from_just_ahead(bent, 1.5).waypoints[0], [20.0, 15.0, 30.0])
    # late: from where the plan is now, 35 m on
    late = from_just_ahead(traj, 1.5, at_s=14.0)
    np.testing.assert_allclose(late.waypoints[0], [100.0 + FIRST_ITEM_M, 0.0, 30.0])
    short = Trajectory("u", np.array([[0, 0, 30], [20, 0, 30]], dtype=float), speed_m_s=10.0)
    assert from_just_ahead(short, 1.5) is short  # shorter than that: flown whole


async def test_a_plan_through_a_threat_is_refused_and_planned_again_never_uploaded() -> None:
    async with world("uav1") as w:
        ann = w.adopt(("uav1", "uav2"), start_in_s=0.0)
        decision = decide(w.mission, ann)
        vehicle = fed_vehicle(w.mission, (0.0, 45.0, 30.0))
        c = crew(w, vehicle)
        rnd = w.link.machine.round
        assert rnd is not None
        target = decision.targets["uav1"]
        straight = Trajectory("uav1", np.array([[0.0, 45.0, 30.0], [*target, 30.0]]),
                              speed_m_s=w.mission.scene.speed_m_s, depart_s=1.0)
        c.planner.commit(rnd, decision, straight, 0.0, "first")  # through the radar
        statuses: list[Status] = []
        up = Uploader(w.me, w.mission, w.link, w.clocks, c.ownship, c.planner, w.events,
                      c.replan, statuses.append)
        assert not await up.upload(rnd)
        assert up.missions_uploaded == 0 and statuses == []
        assert c.replan.forced and c.replan.cause == "refused"
        (rejected,) = [e for e in c.events_seen if e["kind"] == "mission_rejected"]
        assert "radar" in rejected["reason"]
        assert vehicle.state.mission_total == 0  # the adapter never saw a mission

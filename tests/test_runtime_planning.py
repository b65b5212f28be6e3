"""agent.runtime.planning: where the own plan starts, that it is committed, and why it was made."""

from __future__ import annotations

import math

import pytest

from agent.protocol.round import decide
from agent.swarm.messages import PlanCommit
from tests.runtime_kit import crew, fed_vehicle, world


async def test_before_the_plan_clock_starts_the_plan_leaves_the_announced_start() -> None:
    async with world("uav2") as w:
        ann = w.adopt(("uav1", "uav2", "uav3", "uav4"))
        decision = decide(w.mission, ann)
        c = crew(w, fed_vehicle(w.mission, (5.0, 17.0, 30.0)))
        start, depart_s, velocity = c.planner.departure(decision)
        assert start == decision.positions["uav2"]
        assert depart_s == pytest.approx(c.ownship.spin_up_s())  # from a hover, at cruise alt
        assert velocity is None


async def test_in_flight_the_plan_starts_where_the_vehicle_will_be() -> None:
    async with world("uav2") as w:
        ann = w.adopt(("uav1", "uav2"))
        decision = decide(w.mission, ann)
        w.clock.now[0] += 30.0
        c = crew(w, fed_vehicle(w.mission, (300.0, 17.0, 30.0), (0.0, 10.0, 0.0)))
        start, depart_s, velocity = c.planner.departure(decision)
        now = w.clocks.plan_now()
        assert now < depart_s < now + 3.1  # ahead by the replan lead
        assert velocity == pytest.approx((10.0, 0.0))
        # dead-reckoned along the velocity for that lead (and the sample's age)
        assert start[1] == pytest.approx(17.0) and start[0] > 300.0


async def test_a_plan_is_committed_with_its_cause_and_a_replan_with_the_next_revision() -> None:
    async with world("uav1") as w:
        ann = w.adopt(("uav1", "uav2"))
        decision = decide(w.mission, ann)
        c = crew(w, fed_vehicle(w.mission, (0.0, 45.0, 30.0)))
        rnd = w.link.machine.round
        assert rnd is not None
        await c.planner.plan_once(rnd, decision)
        own = rnd.own
        assert own is not None and own.revision == 0
        assert w.link.last_commit["uav1"] == own
        target = decision.targets["uav1"]
        assert math.dist(own.waypoints_enu[-1][:2], target) < 1e-6
        plans = [e for e in c.events_seen if e["kind"] == "plan"]
        assert [p["cause"] for p in plans] == ["first"]
        c.replan.force("deviation")
        await c.planner.plan_once(rnd, decision)
        assert rnd.own is not None and rnd.own.revision == 1
        plans = [e for e in c.events_seen if e["kind"] == "plan"]
        assert [p["cause"] for p in plans] == ["first", "deviation"]
        assert not c.replan.forced


async def test_a_replan_answering_a_higher_commit_names_it() -> None:
    async with world("uav2") as w:
        ann = w.adopt(("uav1", "uav2"))
        decision = decide(w.mission, ann)
        c = crew(w, fed_vehicle(w.mission, (0.0, 15.0, 30.0)))
        rnd = w.link.machine.round
        assert rnd is not None
        await c.planner.plan_once(rnd, decision)
        own = rnd.own
        assert own is not None
        # uav1 now commits a hover right on the own plan's way: the round asks for a replan
        mid = own.waypoints_enu[len(own.waypoints_enu) // 2]
        w.commit(PlanCommit(1, "uav1", 0, 0, "top", (mid, mid), own.speed_m_s, 0.0))
        assert rnd.needs_plan
        c.replan.conflict_with = "uav1"  # as the agent records the round's Replan
        await c.planner.plan_once(rnd, decision)
        last = [e for e in c.events_seen if e["kind"] == "plan"][-1]
        assert last["cause"] == "conflict" and last["because_of"] == "uav1"


async def test_stale_own_telemetry_in_flight_plans_nothing_and_keeps_the_replan_due() -> None:
    async with world("uav2") as w:
        ann = w.adopt(("uav1", "uav2"))
        decision = decide(w.mission, ann)
        w.clock.now[0] += 30.0
        c = crew(w, fed_vehicle(w.mission, (300.0, 15.0, 30.0), link_ok=False))
        rnd = w.link.machine.round
        assert rnd is not None
        await c.planner.plan_once(rnd, decision)
        assert rnd.own is None
        assert c.replan.forced and c.replan.cause == "untrusted"

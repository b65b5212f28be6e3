"""agent.runtime.watch: a vehicle off its plan's schedule makes the agent replan, once per
cooldown, and never while it holds at its start on purpose."""

from __future__ import annotations

from agent.protocol.round import decide
from agent.runtime.watch import FlightWatch
from agent.swarm.messages import Status
from tests.runtime_kit import Crew, World, crew, fed_vehicle, world


def _watch(w: World, c: Crew) -> FlightWatch:
    statuses: list[Status] = []
    return FlightWatch(w.me, w.mission, w.link, w.clocks, c.ownship, c.planner, c.hold,
                       w.events, c.replan, lambda: None, statuses.append)


async def _flying(w: World) -> Crew:
    ann = w.adopt(("uav1", "uav2"), start_in_s=0.0)
    decision = decide(w.mission, ann)
    c = crew(w, fed_vehicle(w.mission, (0.0, 45.0, 30.0)))
    rnd = w.link.machine.round
    assert rnd is not None
    await c.planner.plan_once(rnd, decision)
    return c


async def test_off_the_plans_clock_by_more_than_the_margin_replans_once_per_cooldown() -> None:
    async with world("uav1") as w:
        c = await _flying(w)
        watch = _watch(w, c)
        own = c.planner.own
        assert own is not None
        w.clock.now[0] += own.depart_s + 20.0
        on_plan = own.position_at(w.clocks.plan_now())
        margin = w.mission.agent.deviation_margin_m
        watch.check_deviation((float(on_plan[0]), float(on_plan[1]) + 0.5 * margin, 30.0))
        assert not c.replan.forced
        watch.check_deviation((float(on_plan[0]), float(on_plan[1]) + 1.5 * margin, 30.0))
        assert c.replan.forced and c.replan.cause == "deviation"
        c.replan.taken()
        w.clock.now[0] += 1.0  # within the cooldown
        watch.check_deviation((float(on_plan[0]), float(on_plan[1]) + 3 * margin, 30.0))
        assert not c.replan.forced
        w.clock.now[0] += 3.0
        watch.check_deviation((float(on_plan[0]), float(on_plan[1]) + 3 * margin, 30.0))
        assert c.replan.forced
        kinds = [e["kind"] for e in c.events_seen]
        assert kinds.count("deviation") == 2


async def test_no_deviation_while_holding_for_the_departure_or_after_arrival() -> None:
    async with world("uav1") as w:
        c = await _flying(w)
        watch = _watch(w, c)
        own = c.planner.own
        assert own is not None
        w.clock.now[0] += own.depart_s + 20.0
        c.hold.adopt(departure_epoch=True)  # it hovers at its start on purpose
        watch.check_deviation((0.0, 45.0, 30.0))
        assert not c.replan.forced
        c.hold.departed = True
        c.planner.arrived = True
        watch.check_deviation((0.0, 45.0, 30.0))
        assert not c.replan.forced
        c.planner.arrived = False
        watch.check_deviation((0.0, 45.0, 30.0))
        assert c.replan.forced  # 200 m behind its plan

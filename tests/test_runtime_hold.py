"""agent.runtime.hold: a hovering UAV of a departure epoch holds for its settled prefix and
leaves on its own schedule, or plans again when it is late."""

from __future__ import annotations

from agent.protocol.departure import HOLD_MAX_S
from agent.runtime.hold import DepartureHold
from agent.runtime.ownship import Ownship
from agent.swarm.messages import PlanCommit
from tests.runtime_kit import World, fed_vehicle, world


def _hold(w: World, speed_m_s: float = 0.0) -> DepartureHold:
    own = Ownship(w.me, w.mission, w.clocks, w.events)
    own.vehicle = fed_vehicle(w.mission, (0.0, 15.0, 30.0), (0.0, speed_m_s, 0.0))
    return DepartureHold(w.mission, w.clocks, own)


def _commit(uav: str, priority: int, north: float, depart_s: float = 0.0) -> PlanCommit:
    return PlanCommit(1, uav, 0, priority, "top", ((0.0, north, 30.0), (1400.0, north, 30.0)),
                      10.0, depart_s)


async def test_a_hovering_uav_holds_only_in_a_departure_and_within_the_deadline() -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2"))
        hold = _hold(w)
        hold.adopt(departure_epoch=False)
        assert not hold.departing()
        hold.adopt(departure_epoch=True)
        assert hold.departing()
        w.clock.now[0] += HOLD_MAX_S + 1.0
        assert not hold.departing()  # past the deadline it leaves on what it has
        moving = _hold(w, speed_m_s=6.0)
        moving.adopt(departure_epoch=True)
        w.clock.now[0] -= HOLD_MAX_S
        assert not moving.departing()  # a UAV already on its way does not hold


async def test_the_prefix_settles_once_every_higher_member_committed_clear_of_the_others(
) -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2"))
        hold = _hold(w)
        hold.adopt(departure_epoch=True)
        rnd = w.link.machine.round
        assert rnd is not None
        assert not hold.settled(rnd, with_own=False)  # uav1 has not committed
        w.commit(_commit("uav1", 0, north=45.0))
        assert hold.settled(rnd, with_own=False)
        rnd.commit("top", ((0.0, 15.0, 30.0), (1400.0, 15.0, 30.0)), 10.0, 5.0)
        assert hold.settled(rnd, with_own=True)  # 30 m beside uav1's lane: clear of d_s
        rnd.commit("top", ((0.0, 35.0, 30.0), (1400.0, 35.0, 30.0)), 10.0, 5.0)
        assert not hold.settled(rnd, with_own=True)  # 10 m beside it, side by side in time


async def test_hold_decisions() -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2"), start_in_s=0.0)
        hold = _hold(w)
        hold.adopt(departure_epoch=True)
        rnd = w.link.machine.round
        assert rnd is not None
        w.commit(_commit("uav1", 0, north=45.0))
        spin = hold.ownship.spin_up_s()
        rnd.commit("top", ((0.0, 15.0, 30.0), (1400.0, 15.0, 30.0)), 10.0, 10.0 + spin)
        assert hold.decision(rnd, settle=True) == "hold"  # its departure is 10 s ahead
        w.clock.now[0] += 10.2
        assert hold.decision(rnd, settle=True) == "go"
        w.clock.now[0] += 1.0
        assert hold.decision(rnd, settle=True) == "late"  # 1.2 s behind: from the hover again
        w.commit(PlanCommit(1, "uav1", 1, 0, "top", ((0.0, 15.0, 30.0), (1400.0, 15.0, 30.0)),
                            10.0, 10.0 + spin))
        w.clock.now[0] -= 1.0
        assert hold.decision(rnd, settle=True) == "hold"  # uav1's new plan crosses it
        hold.departed = True
        assert hold.decision(rnd, settle=True) == "go"  # on its way: no hold any more

"""agent.runtime.traffic: what the other UAVs fly, placed on the current plan clock."""

from __future__ import annotations

import numpy as np
import pytest

from agent.protocol.round import decide
from agent.runtime.traffic import Traffic
from agent.swarm.messages import PlanCommit, Status
from tests.runtime_kit import World, world

LINE = ((0.0, 50.0, 30.0), (1000.0, 50.0, 30.0))


def _commit(uav: str, epoch: int, revision: int = 0, priority: int = 0,
            waypoints: tuple[tuple[float, float, float], ...] = LINE,
            depart_s: float = 0.0) -> PlanCommit:
    return PlanCommit(epoch, uav, revision, priority, "top", waypoints, 10.0, depart_s)


def _traffic(w: World) -> Traffic:
    return Traffic(w.me, w.mission, w.link, w.clocks)


async def test_higher_commits_and_ghosts_last_lower_ones_do_not() -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2", "uav3"))
        w.commit(_commit("uav1", 1, priority=0))
        w.commit(_commit("uav3", 1, priority=2, waypoints=((0, -50, 30), (1000, -50, 30))))
        w.link.last_commit["uav9"] = _commit("uav9", 1, waypoints=((0, 200, 30), (900, 200, 30)))
        rnd = w.link.machine.round
        assert rnd is not None
        lasting = {t.uav_id for t in _traffic(w).lasting(rnd)}
        assert lasting == {"uav1", "uav9"}  # the higher member and the ghost, not uav3


async def test_an_old_epochs_commit_moves_onto_the_current_plan_clock() -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2"), epoch=1)
        old = _commit("uav1", 1, depart_s=5.0)
        w.clock.now[0] += 12.0  # epoch 2 starts 12 s later than epoch 1 did
        w.adopt(("uav1", "uav2"), epoch=2)
        traffic = _traffic(w)
        assert traffic.commit_shift(old) == pytest.approx(-12.0)
        assert traffic.commit_shift(_commit("uav1", 2)) == 0.0
        # an epoch this agent never adopted: placed from the UAV's latest State on its path
        w.peer_state("uav1", (300.0, 50.0, 30.0), velocity=(10.0, 0.0, 0.0))
        unknown = _commit("uav1", 7, depart_s=0.0)
        shift = traffic.commit_shift(unknown)
        # the State (just received, plan clock now) puts it at e = 300 m: 30 s into its plan
        assert w.clocks.plan_now() - shift == pytest.approx(30.0, abs=0.5)


async def test_obstacles_are_clipped_at_the_own_departure() -> None:
    async with world("uav2") as w:
        w.adopt(("uav1", "uav2"))
        w.commit(_commit("uav1", 1, depart_s=0.0))
        rnd = w.link.machine.round
        assert rnd is not None
        (clipped,) = _traffic(w).obstacles(rnd, from_s=40.0)
        assert clipped.depart_s == 40.0
        np.testing.assert_allclose(clipped.waypoints[0], [400.0, 50.0, 30.0], atol=1e-9)


async def test_in_a_departure_lower_members_without_a_commit_hover_at_their_starts() -> None:
    async with world("uav2") as w:
        ann = w.adopt(("uav1", "uav2", "uav3", "uav4"))
        decision = decide(w.mission, ann)
        rnd = w.link.machine.round
        assert rnd is not None
        w.commit(_commit("uav4", 1, priority=3))
        traffic = _traffic(w)
        held = traffic.still_at_start(rnd, 0.0, decision, departure_epoch=True)
        assert [t.uav_id for t in held] == ["uav3"]  # uav4 has committed, uav1 is higher
        start = decision.positions["uav3"]
        np.testing.assert_allclose(held[0].position_at(30.0)[:2], start)
        assert traffic.still_at_start(rnd, 0.0, decision, departure_epoch=False) == []


async def test_a_lower_uav_hovering_off_its_plan_is_an_obstacle_where_it_hovers() -> None:
    async with world("uav2") as w:
        w.adopt(("uav2", "uav3"))
        w.clock.now[0] += 20.0  # 20 s into the plan: uav3 should be at e = 200 m
        w.commit(_commit("uav3", 1, priority=1))
        w.peer_state("uav3", (20.0, 50.0, 30.0), status=Status.FLYING)  # it hovers far behind
        traffic = _traffic(w)
        (held,) = traffic.hovering_off_plan(["uav3"])
        np.testing.assert_allclose(held.position_at(1e6)[:2], [20.0, 50.0])
        w.peer_state("uav3", (195.0, 50.0, 30.0), velocity=(10.0, 0.0, 0.0))
        assert traffic.hovering_off_plan(["uav3"]) == []  # moving on its plan: it flies


async def test_a_peer_lost_while_it_hovered_stays_an_obstacle_where_it_hovered() -> None:
    """An agent killed in its departure hold leaves its vehicle hovering at its start; its
    commit (the ghost) leaves on schedule. Both are obstacles; a peer lost in flight is only
    its commit (20 UAVs at x1: uav8 flew past the hovering uav7 at 11.6 m, d_s 20 m)."""
    from agent.swarm.membership import MembershipEvent

    async with world("uav2") as w:
        w.adopt(("uav2", "uav7", "uav9"))
        w.commit(_commit("uav7", 1, priority=1, depart_s=30.0))
        w.commit(_commit("uav9", 1, priority=2, waypoints=((0, 200, 30), (900, 200, 30))))
        w.peer_state("uav7", (0.0, 50.0, 30.0), status=Status.HOLDING)
        w.peer_state("uav9", (300.0, 200.0, 30.0), velocity=(10.0, 0.0, 0.0))
        for uav in ("uav7", "uav9"):
            w.link._on_membership(MembershipEvent("loss", uav, w.proto_now()))
        w.adopt(("uav2",), epoch=2)
        rnd = w.link.machine.round
        assert rnd is not None
        lasting = _traffic(w).lasting(rnd)
        assert sorted(t.uav_id for t in lasting) == ["uav7", "uav7", "uav9"]
        (held,) = [t for t in lasting if t.uav_id == "uav7" and t.length_m == 0.0]
        for t_s in (0.0, 60.0, 1e6):  # long after its commit left, it is still at its start
            np.testing.assert_allclose(held.position_at(t_s), [0.0, 50.0, 30.0])
        w.adopt(("uav2", "uav7"), epoch=3)  # back as a member: its commits count again
        rnd = w.link.machine.round
        assert rnd is not None
        assert all(t.length_m > 0.0 for t in _traffic(w).lasting(rnd))


async def test_a_ghost_flies_on_from_where_its_vehicle_was_last_seen() -> None:
    """A peer lost in flight 30 m behind its commit's schedule (released late) flies on from
    there: its ghost is placed where the last State put it, not on the commit's clock."""
    from agent.swarm.membership import MembershipEvent

    async with world("uav2") as w:
        w.adopt(("uav2", "uav3"))
        w.clock.now[0] += 20.0  # 20 s into the plan: the commit puts uav3 at e = 200 m
        w.commit(_commit("uav3", 1, priority=1))
        w.peer_state("uav3", (170.0, 50.0, 30.0), velocity=(10.0, 0.0, 0.0))
        w.link._on_membership(MembershipEvent("loss", "uav3", w.proto_now()))
        w.adopt(("uav2",), epoch=2)
        rnd = w.link.machine.round
        assert rnd is not None
        traffic = _traffic(w)
        (ghost,) = traffic.lasting(rnd)
        now = w.clocks.plan_now()
        np.testing.assert_allclose(ghost.position_at(now)[:2], [170.0, 50.0], atol=0.5)
        np.testing.assert_allclose(ghost.position_at(now + 10.0)[:2], [270.0, 50.0], atol=0.5)

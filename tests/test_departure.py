"""agent.protocol.departure: which epochs are departures, and when a prefix of commits has
settled."""

from __future__ import annotations

from agent.protocol.departure import hold_decision, is_departure_epoch, settled
from agent.swarm.messages import EpochAnnounce, MemberSnapshot, PlanCommit

D_S = 20.0


def _announce(*snaps: MemberSnapshot) -> EpochAnnounce:
    return EpochAnnounce(3, "uav1", tuple(s.uav for s in snaps), snaps, 7, 0.5)


def test_a_departure_epoch_is_one_where_every_member_hovers_in_the_air() -> None:
    hover = [MemberSnapshot(f"uav{i}", (0.0, 40.0 * i, 30.0), (0.2, 0.0, 0.0), True)
             for i in range(3)]
    assert is_departure_epoch(_announce(*hover))
    moving = MemberSnapshot("uav3", (0.0, 200.0, 30.0), (9.5, 1.0, 0.0), True)
    assert not is_departure_epoch(_announce(*hover, moving))
    grounded = MemberSnapshot("uav3", (0.0, 200.0, 0.0), (0.0, 0.0, 0.0), False)
    assert not is_departure_epoch(_announce(*hover, grounded))


def _commit(uav: str, rank: int, wps: list[tuple[float, float]], depart_s: float = 0.0,
            revision: int = 0) -> PlanCommit:
    return PlanCommit(3, uav, revision, rank, "top", tuple((e, n, 30.0) for e, n in wps), 10.0,
                      depart_s)


def test_a_prefix_settles_when_all_committed_and_pairwise_clear() -> None:
    a = _commit("uav1", 0, [(0.0, 0.0), (500.0, 0.0)])
    b = _commit("uav2", 1, [(0.0, 40.0), (500.0, 40.0)])
    assert settled([a, b], D_S)
    assert not settled([a, None], D_S)  # uav2 has not committed yet
    assert settled([], D_S)  # rank 0 has no prefix


def test_a_crossing_commit_unsettles_the_prefix() -> None:
    a = _commit("uav1", 0, [(0.0, 0.0), (500.0, 0.0)])
    crossing = _commit("uav2", 1, [(100.0, -100.0), (100.0, 100.0)])  # meets uav1 at (100, 0)
    assert not settled([a, crossing], D_S)


def test_the_wait_at_the_start_counts() -> None:
    # uav2 hovers at (100, 10) until t = 30 s; uav1 passes 10 m from it at t = 10 s. From the
    # later departure on (how commits are compared in flight) the two never meet.
    a = _commit("uav1", 0, [(0.0, 0.0), (500.0, 0.0)])
    waiting = _commit("uav2", 1, [(100.0, 10.0), (100.0, 300.0)], depart_s=30.0)
    assert not settled([a, waiting], D_S)
    gone = _commit("uav2", 1, [(100.0, 10.0), (100.0, 300.0)], depart_s=30.0)
    late = _commit("uav1", 0, [(0.0, 0.0), (500.0, 0.0)], depart_s=60.0)  # passes after it left
    assert settled([late, gone], D_S)


def test_a_hold_waits_for_the_chain_and_the_departure_and_a_stale_plan_is_planned_again(
) -> None:
    # Within the hold: the prefix must settle first, then the plan's departure must come.
    assert hold_decision(True, False, 3.0, 0.5) == "hold"
    assert hold_decision(True, True, -1.0, 0.5) == "hold"
    assert hold_decision(True, True, 0.2, 0.5) == "go"
    assert hold_decision(True, True, 0.8, 0.5) == "late"
    # Past the deadline the chain no longer counts, but a schedule 60 s behind the hovering
    # vehicle is still not flown as it is.
    assert hold_decision(False, False, 0.2, 0.5) == "go"
    assert hold_decision(False, False, 60.0, 0.5) == "late"
    assert hold_decision(False, False, -2.0, 0.5) == "hold"

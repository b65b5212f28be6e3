"""The reaction horizon: which lower-priority flights count, placed in time, limited to now + H."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.protocol.horizon import (
    CommitLog,
    align_shift,
    close_at_departure,
    commits_conflict,
    escape_deadline,
    escape_obstacles,
    horizon_mission_s,
    hovering_off_plan,
    lasting_commits,
    plan_conflicts,
    reaction_obstacles,
)
from agent.protocol.round import commit_trajectory
from agent.swarm.messages import PlanCommit
from planners.params import PlannerParams
from planners.planning import plan_own
from planners.safety import check_trajectory, min_separation
from planners.scene import Channel, Geofence, Scene, Trajectory, UavTask

SCENE = Scene(
    threats=(), channels=(Channel("top", ((700.0, 200.0), (700.0, 500.0))),),
    geofence=Geofence((), max_altitude_m=120.0), safe_distance_m=20.0, cruise_altitude_m=30.0,
    speed_m_s=10.0,
)


def commit(uav: str, epoch: int, revision: int, points: list[tuple[float, float]],
           depart_s: float = 0.0, priority: int = 1) -> PlanCommit:
    return PlanCommit(epoch, uav, revision, priority, "top",
                      tuple((x, y, 30.0) for x, y in points), 10.0, depart_s)


def test_latest_commit_counts_and_the_old_one_only_while_the_new_is_young() -> None:
    log = CommitLog()
    old = commit("uav2", 1, 3, [(0.0, 0.0), (500.0, 0.0)])
    log.record(old, seen_s=10.0)
    assert log.flying("uav2", 11.0, 2.0) == (old,)
    new = commit("uav2", 2, 0, [(100.0, 0.0), (500.0, 50.0)])
    log.record(new, seen_s=20.0)
    assert log.flying("uav2", 21.0, 2.0) == (old, new)  # may not have uploaded it yet
    assert log.flying("uav2", 22.5, 2.0) == (new,)  # it has had the horizon to react
    # A newer revision of the same epoch replaces it but does not restart the horizon: the
    # member left the old epoch's plan with its first upload.
    rev = commit("uav2", 2, 1, [(120.0, 0.0), (500.0, 60.0)])
    log.record(rev, seen_s=21.5)
    assert log.flying("uav2", 21.6, 2.0) == (old, rev)
    assert log.flying("uav2", 22.1, 2.0) == (rev,)
    log.record(commit("uav2", 2, 0, [(0.0, 0.0), (1.0, 1.0)]), seen_s=23.0)  # stale: ignored
    assert log.flying("uav2", 23.0, 2.0) == (rev,)
    assert log.flying("uav9", 23.0, 2.0) == ()


def test_only_recent_epochs_are_kept() -> None:
    log = CommitLog(keep_epochs=2)
    for e in range(1, 6):
        log.record(commit("uav3", e, 0, [(e, 0.0), (500.0, 0.0)]), seen_s=float(e))
    assert [c.epoch for c in log.flying("uav3", 5.0, 10.0)] == [4, 5]


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-50.0, 200.0), st.floats(-8.0, 8.0))
def test_alignment_puts_the_plan_where_the_uav_was_seen(frac: float, at_s: float,
                                                        off_m: float) -> None:
    """Seen at a point of its plan (or a few metres beside it) at ``at_s``: the shifted plan is
    there then, to within the offset."""
    traj = commit_trajectory(commit("uav2", 1, 0, [(0.0, 0.0), (300.0, 0.0), (300.0, 400.0)],
                                    depart_s=17.0))
    along = frac * traj.length_m
    on = np.array([min(along, 300.0), max(0.0, along - 300.0)])
    normal = np.array([0.0, 1.0]) if along <= 300.0 else np.array([1.0, 0.0])
    seen = (*(on + off_m * normal), 30.0)
    shift = align_shift(traj, seen, at_s)
    moved = commit_trajectory(commit("uav2", 1, 0, [(0.0, 0.0), (300.0, 0.0), (300.0, 400.0)],
                                     depart_s=17.0), shift)
    assert math.dist(moved.position_at(at_s)[:2], seen[:2]) <= abs(off_m) + 1e-6


def test_reaction_obstacles_exist_only_up_to_the_horizon() -> None:
    """A lower-priority UAV crossing my path 30 s from now matters with H = 40 s, not with
    H = 20 s; before ``from_s`` nothing counts, and gone by then it is left out."""
    mine = Trajectory("uav1", np.array([[0.0, 0.0, 30.0], [600.0, 0.0, 30.0]]), speed_m_s=10.0)
    crossing = commit("uav2", 1, 0, [(300.0, -300.0), (300.0, 300.0)])  # at (300, 0) at 30 s
    long = reaction_obstacles([(crossing, 0.0)], from_s=0.0, until_s=40.0)
    short = reaction_obstacles([(crossing, 0.0)], from_s=0.0, until_s=20.0)
    assert [o.until_s for o in long] == [40.0]
    assert [v.kind for v in check_trajectory(SCENE, mine, None, long)] == ["separation"]
    assert check_trajectory(SCENE, mine, None, short) == ()
    assert min_separation(mine, short[0])[1] <= 20.0
    # Shifted 25 s later on the current clock: the crossing is at 55 s, beyond H = 40 s.
    assert check_trajectory(SCENE, mine, None,
                            reaction_obstacles([(crossing, 25.0)], 0.0, 40.0)) == ()
    assert reaction_obstacles([(crossing, 0.0)], from_s=40.0, until_s=40.0) == []
    clipped = reaction_obstacles([(crossing, 0.0)], from_s=10.0, until_s=40.0)[0]
    assert clipped.depart_s == 10.0 and clipped.until_s == 40.0


def test_a_lower_uav_parked_at_its_slot_stays_an_obstacle_beyond_the_horizon() -> None:
    """uav2 reached its slot at (300, 0) 10 s ago; my replanned path passes there at 30 s, far
    beyond now + H = 22 s. A moving flight would be left to react; a parked one has nowhere to
    go, so it counts for all time (and a path around it is still found)."""
    mine = Trajectory("uav1", np.array([[0.0, 0.0, 30.0], [600.0, 0.0, 30.0]]), speed_m_s=10.0,
                      depart_s=20.0)
    parked = commit("uav2", 1, 0, [(200.0, 0.0), (300.0, 0.0)], depart_s=0.0)  # arrives at 10 s
    moving = commit("uav3", 1, 0, [(300.0, -300.0), (300.0, 300.0)], depart_s=-20.0)
    obstacles = reaction_obstacles([(parked, 0.0), (moving, 0.0)], from_s=20.0, until_s=22.0)
    assert [(o.uav_id, o.until_s) for o in obstacles] == [("uav2", math.inf), ("uav3", 22.0)]
    assert [v.kind for v in check_trajectory(SCENE, mine, None, obstacles)] == ["separation"]
    assert reaction_obstacles([(parked, 0.0)], from_s=30.0, until_s=22.0)[0].until_s == math.inf
    around = plan_own(SCENE, UavTask("uav1", (0.0, 0.0), (600.0, 0.0), depart_s=20.0), None,
                      obstacles, PlannerParams(particles=30, iterations=60), seed=3)
    assert around.trajectory is not None, around.violations
    assert min_separation(around.trajectory, obstacles[0])[0] >= 20.0


def test_too_close_at_departure_names_the_uav() -> None:
    near = reaction_obstacles([(commit("uav3", 1, 0, [(10.0, 5.0), (400.0, 5.0)]), 0.0),
                               (commit("uav4", 1, 0, [(0.0, 80.0), (400.0, 80.0)]), 0.0)],
                              from_s=0.0, until_s=30.0)
    assert close_at_departure(near, (0.0, 0.0, 30.0), 0.0, 20.0) == ["uav3"]
    assert close_at_departure(near, (0.0, 0.0, 30.0), 31.0, 20.0) == []  # gone by then


def test_horizon_in_mission_seconds() -> None:
    assert horizon_mission_s(2.0, 5.0, 1.5) == 11.5
    assert horizon_mission_s(0.0, 5.0, 1.5) == 1.5


def test_lasting_obstacles_are_higher_members_and_every_non_member() -> None:
    """uav2 plans against uav1 (its newest: it moved on to epoch 4 without uav2), against uav3
    (not in this epoch: a partial mesh) and the ghost uav5; not against itself or lower uav4."""
    members = ("uav1", "uav2", "uav4")
    round_commits = {"uav1": commit("uav1", 3, 0, [(0.0, 0.0), (9.0, 9.0)], priority=0)}
    latest = {
        "uav1": commit("uav1", 4, 0, [(1.0, 0.0), (9.0, 9.0)], priority=0),
        "uav2": commit("uav2", 3, 0, [(2.0, 0.0), (9.0, 9.0)]),
        "uav3": commit("uav3", 2, 5, [(3.0, 0.0), (9.0, 9.0)]),
        "uav4": commit("uav4", 3, 0, [(4.0, 0.0), (9.0, 9.0)], priority=2),
        "uav5": commit("uav5", 1, 0, [(5.0, 0.0), (9.0, 9.0)]),
    }
    got = lasting_commits(members, "uav2", round_commits, latest)
    assert [(c.uav, c.epoch) for c in got] == [("uav1", 4), ("uav3", 2), ("uav5", 1)]
    # The round's commit counts while it is the newest; before any, the latest older one.
    latest["uav1"] = round_commits["uav1"]
    assert lasting_commits(members, "uav2", round_commits, latest)[0] is round_commits["uav1"]
    assert lasting_commits(members, "uav2", {}, latest)[0] is latest["uav1"]
    assert [c.uav for c in lasting_commits(members, "uav1", {}, latest)] == ["uav3", "uav5"]


def test_an_escape_plan_opens_the_distance_to_a_plan_already_too_close() -> None:
    """A higher-priority UAV flies beside this one, 12 m off (d_s 20 m): no legal plan. The
    escape plan keeps d_s from it from open_s on and turns away from its path at once."""
    beside = commit_trajectory(commit("uav1", 1, 0, [(0.0, 12.0), (700.0, 12.0)], priority=0))
    task = UavTask("uav2", (0.0, 0.0), (600.0, -40.0))
    params = PlannerParams(particles=30, iterations=80)
    assert not plan_own(SCENE, task, None, [beside], params, seed=1).feasible
    assert close_at_departure([beside], (0.0, 0.0, 30.0), 0.0, 20.0) == ["uav1"]
    open_s = 2.0 * 20.0 / 10.0
    relaxed = escape_obstacles([beside], ["uav1"], open_s)
    res = plan_own(SCENE, task, None, relaxed, params, seed=1)
    assert res.feasible and res.trajectory is not None
    t = res.trajectory
    later = Trajectory("uav1", beside.waypoints, speed_m_s=10.0)
    assert min_separation(t, later)[0] < 20.0  # inside d_s only before open_s
    from_open = [min(np.linalg.norm(t.position_at(x) - later.position_at(x)) for x in
                     np.linspace(open_s, 80.0, 800))]
    assert from_open[0] >= 20.0 - 1e-6
    d = [float(np.linalg.norm(t.position_at(x) - later.position_at(x)))
         for x in np.linspace(0.0, open_s, 9)]
    assert d[-1] > d[0] and min(d) >= 12.0 - 1e-6  # it opens the distance from the start
    assert escape_obstacles([beside], ["uav9"], open_s) == [beside]


def test_commits_conflict_only_after_both_departed() -> None:
    """uav1 passed uav2's new start 5 s before uav2 departs from it: no conflict (uav2 was
    elsewhere then, on its previous plan); the same pass after uav2's departure conflicts."""
    mine = commit("uav2", 3, 2, [(100.0, 0.0), (100.0, 300.0)], depart_s=20.0)
    passed = commit("uav1", 3, 1, [(0.0, 0.0), (400.0, 0.0)], depart_s=5.0, priority=0)
    assert not commits_conflict(mine, passed, 20.0)
    later = commit("uav1", 3, 1, [(0.0, 5.0), (400.0, 5.0)], depart_s=10.0, priority=0)
    assert commits_conflict(mine, later, 20.0)  # at (100, 5) at 20 s, where uav2 leaves
    # The same judgement on the plan before it is committed (runtime discards such plans).
    plan = commit_trajectory(mine)
    assert plan_conflicts(plan, later, 20.0) and not plan_conflicts(plan, passed, 20.0)
    assert not plan_conflicts(plan, later, 3.0)  # 3.5 m apart at the closest (20.25 s)


def test_a_uav_hovering_away_from_its_commit_is_held_where_it_is() -> None:
    """uav10's uploads were refused, so it hovers at (80, 20) while its commit says it is
    250 m on; a higher-priority plan through (80, 20) must see it, for all time."""
    held = hovering_off_plan("uav10", [330.0, 20.0, 30.0], [80.0, 20.0, 30.5], 0.2, 15.0, 40.0)
    assert held is not None and held.until_s == math.inf and held.depart_s == 40.0
    assert np.allclose(held.position_at(1e6), [80.0, 20.0, 30.0])
    crossing = Trajectory("uav6", np.array([[-80.0, 20.0, 30.0], [400.0, 20.0, 30.0]]),
                          speed_m_s=10.0, depart_s=40.0)
    assert [v.kind for v in check_trajectory(SCENE, crossing, None, [held])] == ["separation"]
    # on its commit (within the margin), or moving: it flies, and reacts
    assert hovering_off_plan("uav10", [90.0, 20.0, 30.0], [80.0, 20.0, 30.0], 0.2, 15.0, 40.0) \
        is None
    assert hovering_off_plan("uav10", [330.0, 20.0, 30.0], [80.0, 20.0, 30.0], 6.0, 15.0, 40.0) \
        is None


def test_an_escape_keeps_the_deadline_an_earlier_escape_set() -> None:
    """Replanning must not postpone the escape: uav17 escaped uav16 every second with a fresh
    4 s window and flew 4-10 m beside it for 10 s."""
    kept = {"uav16": 20.6}
    assert escape_deadline(kept, ["uav16"], 17.5, 21.5) == 20.6  # still ahead: kept
    assert escape_deadline(kept, ["uav9", "uav16"], 17.5, 21.5) == 20.6
    assert escape_deadline(kept, ["uav9"], 17.5, 21.5) == 21.5  # another peer: fresh
    assert escape_deadline(kept, ["uav16"], 20.6, 24.6) == 24.6  # passed at departure: fresh
    assert escape_deadline({}, ["uav16"], 17.5, 21.5) == 21.5

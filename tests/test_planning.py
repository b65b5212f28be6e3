"""plan_own / plan_fleet: near-optimal, deterministic, and never return an unsafe trajectory."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.mission.config import load_mission
from planners.params import PlannerParams
from planners.planning import (
    WAIT_PREFERENCE_S,
    build_cost,
    clear_wait,
    kept_separation_m,
    plan_fleet,
    plan_own,
)
from planners.safety import check_trajectory, min_separation
from planners.scene import Channel, Geofence, Scene, Threat, Trajectory, UavTask
from planners.shortest import shortest_around_circle


def paper_scene(radius_m: float = 200.0) -> Scene:
    return Scene(
        threats=(Threat("radar", (700.0, 0.0), radius_m),),
        channels=(Channel("top", ((700.0, radius_m), (700.0, radius_m + 400.0))),
                  Channel("bottom", ((700.0, -radius_m), (700.0, -radius_m - 400.0)))),
        geofence=Geofence(((-300.0, -900.0), (1700.0, -900.0), (1700.0, 900.0), (-300.0, 900.0)),
                          max_altitude_m=120.0),
        safe_distance_m=20.0, cruise_altitude_m=30.0, speed_m_s=10.0,
    )


FAST = PlannerParams(particles=30, iterations=80)
TASK = UavTask("uav1", (0.0, 0.0), (1400.0, 0.0))


@pytest.mark.parametrize("radius_m", [200.0, 300.0])
def test_single_uav_is_legal_and_near_lstar(radius_m: float) -> None:
    scene = paper_scene(radius_m)
    lstar, _ = shortest_around_circle((0, 0), (1400, 0), (700, 0), radius_m, "left")
    res = plan_own(scene, TASK, scene.channel("top"), [], PlannerParams(), seed=3)
    assert res.feasible and res.trajectory is not None
    assert check_trajectory(scene, res.trajectory, scene.channel("top"), []) == ()
    assert lstar <= res.trajectory.length_m <= 1.003 * lstar
    assert res.trajectory.waypoints[:, 1].max() > radius_m  # went over the top, as allocated


def test_same_inputs_and_seed_same_trajectory() -> None:
    scene = paper_scene()
    a = plan_own(scene, TASK, scene.channel("bottom"), [], FAST, seed=11)
    b = plan_own(scene, TASK, scene.channel("bottom"), [], FAST, seed=11)
    assert a.trajectory is not None and b.trajectory is not None
    np.testing.assert_array_equal(a.trajectory.waypoints, b.trajectory.waypoints)


def test_start_inside_a_threat_is_reported() -> None:
    scene = paper_scene()
    res = plan_own(scene, UavTask("uav1", (650.0, 0.0), (1400.0, 0.0)), scene.channel("top"), [],
                   FAST, seed=0)
    assert not res.feasible and res.trajectory is None
    assert "threat" in {v.kind for v in res.violations}


def test_peer_parked_on_the_target_is_reported() -> None:
    scene = paper_scene()
    parked = Trajectory("uav0", np.array([[1400.0, 5.0, 30.0]] * 2), speed_m_s=10.0)
    res = plan_own(scene, TASK, scene.channel("top"), [parked], FAST, seed=0)
    assert not res.feasible
    (v,) = [v for v in res.violations if v.kind == "separation"]
    assert "uav0" in v.detail


def test_fleet_in_natural_priority_order_keeps_separation() -> None:
    scene = paper_scene()
    ids = ["uav10", "uav2", "uav1"]
    tasks = [UavTask(uid, (0.0, y), (1400.0, y)) for uid, y in zip(ids, (-30.0, 0.0, 30.0),
                                                                   strict=True)]
    alloc = {"uav10": "bottom", "uav2": "top", "uav1": "top"}
    res = plan_fleet(scene, tasks, alloc, FAST, seed=5)
    assert list(res) == ["uav1", "uav2", "uav10"]
    trajs = [r.trajectory for r in res.values()]
    assert all(t is not None for t in trajs)
    for uid, r in res.items():
        assert r.trajectory is not None
        assert check_trajectory(scene, r.trajectory, scene.channel(alloc[uid]), []) == ()
    for i, a in enumerate(trajs):
        for b in trajs[i + 1:]:
            assert a is not None and b is not None
            assert min_separation(a, b)[0] >= scene.safe_distance_m


@settings(max_examples=6, deadline=None)
@given(st.floats(-80.0, 80.0), st.floats(-80.0, 80.0), st.floats(0.0, 30.0),
       st.sampled_from(["top", "bottom"]), st.integers(0, 1000))
def test_result_is_checked_or_reported(dy_start: float, dy_target: float, peer_delay_s: float,
                                       channel: str, seed: int) -> None:
    scene = paper_scene()
    peer = plan_own(scene, UavTask("uav1", (0.0, 0.0), (1400.0, 0.0), peer_delay_s),
                    scene.channel(channel), [], FAST, seed=seed).trajectory
    assert peer is not None
    task = UavTask("uav2", (0.0, dy_start), (1400.0, dy_target))
    res = plan_own(scene, task, scene.channel(channel), [peer], FAST, seed=seed)
    if res.feasible:
        assert res.trajectory is not None
        assert check_trajectory(scene, res.trajectory, scene.channel(channel), [peer]) == ()
    else:
        assert res.trajectory is None and res.violations


def test_without_a_geofence_polygon_the_search_box_still_spans_the_detour() -> None:
    scene = paper_scene()
    open_sky = Scene(scene.threats, scene.channels, Geofence((), max_altitude_m=120.0),
                     scene.safe_distance_m, scene.cruise_altitude_m, scene.speed_m_s)
    res = plan_own(open_sky, TASK, open_sky.channel("top"), [], FAST, seed=2)
    assert res.feasible and res.trajectory is not None
    assert res.trajectory.waypoints[:, 1].max() > 200.0


def test_a_peer_parked_on_the_target_but_gone_before_arrival_is_not_unavoidable() -> None:
    """A time-limited peer (``until_s``) on the target matters only if still there on arrival."""
    scene = paper_scene()
    gone = Trajectory("uav0", np.array([[1400.0, 5.0, 30.0]] * 2), speed_m_s=10.0, until_s=60.0)
    res = plan_own(scene, TASK, scene.channel("top"), [gone], FAST, seed=0)
    assert res.feasible and res.trajectory is not None
    assert min_separation(res.trajectory, gone)[0] >= scene.safe_distance_m


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sampled_separation_never_counts_instants_after_a_peers_limit(seed: int) -> None:
    """The swarm search's sampled separation sees a subset of the instants the exact windowed
    distance does, so its minimum is never lower; and the exact cost equals the pairwise
    windowed distance. Random peers crossing the corridor, random limits."""
    rng = np.random.default_rng(seed)
    scene = paper_scene()
    peers = []
    for j in range(4):
        x0 = rng.uniform(100.0, 1300.0)
        wp = np.array([[x0, rng.uniform(-400, 400), 30.0], [x0 + rng.uniform(-300, 300),
                       rng.uniform(-400, 400), 30.0], [rng.uniform(0, 1400), 0.0, 30.0]])
        until = float(rng.choice([np.inf, rng.uniform(0.0, 150.0)]))
        peers.append(Trajectory(f"uav{j + 2}", wp, speed_m_s=10.0,
                                depart_s=float(rng.uniform(0, 40)), until_s=until))
    model = build_cost(scene, TASK, scene.channel("top"), peers, FAST)
    x = rng.uniform(-300.0, 1500.0, (16, 2 * FAST.waypoints))
    exact = model.violations(x)[:, 3]
    sampled = dataclasses.replace(model, exact_separation=False).violations(x)[:, 3]
    assert np.all(sampled <= exact + 1e-6)
    p = model.paths(x)
    for i in range(len(x)):
        t = Trajectory("uav1", np.column_stack((p[i], np.full(len(p[i]), 30.0))), speed_m_s=10.0)
        short = sum(max(0.0, model.separation_m - min_separation(t, o)[0]) for o in peers)
        assert abs(short - exact[i]) < 1e-6


@pytest.mark.parametrize("exact", [True, False])
def test_a_hovering_peer_that_is_gone_before_we_pass_costs_nothing(exact: bool) -> None:
    """Holds are handled exactly in both cost modes; a limit ends the hold."""
    scene = paper_scene()
    x = np.tile([350.0, 150.0, 700.0, 300.0, 1050.0, 150.0], 1)[None]
    params = dataclasses.replace(FAST, waypoints=3)
    for until_s, short in ((np.inf, True), (10.0, False), (60.0, False), (90.0, True)):
        hover = Trajectory("uav2", np.array([[700.0, 305.0, 30.0]] * 2), speed_m_s=10.0,
                           until_s=until_s)
        model = dataclasses.replace(build_cost(scene, TASK, None, [hover], params),
                                    exact_separation=exact)
        assert (model.violations(x)[0, 3] > 10.0) == short, until_s


def test_waypoints_bunched_before_the_target_are_merged_when_still_legal() -> None:
    """Centimetres-apart waypoints before the target (a vehicle would count them all reached
    at speed and stop past the target) are dropped; every plan keeps its legs >= min_leg_m."""
    from planners.planning import merge_short_legs

    bunched = Trajectory("uav2", np.array([
        [1423.3, 40.5, 30.0], [1422.3, 38.7, 30.0], [1420.8, 36.1, 30.0], [1420.4, 35.5, 30.0],
        [1415.08, 26.12, 30.0], [1415.07, 26.10, 30.0], [1415.06, 26.08, 30.0],
        [1415.0, 25.98, 30.0]]), speed_m_s=10.0, depart_s=3.0)
    lean = merge_short_legs(bunched, 5.0)
    np.testing.assert_array_equal(lean.waypoints, bunched.waypoints[[0, 2, 7]])
    assert lean.depart_s == 3.0 and lean.length_m <= bunched.length_m + 1e-9
    assert merge_short_legs(lean, 5.0) is lean
    scene = paper_scene()
    res = plan_own(scene, UavTask("uav2", (1423.3, 40.5), (1415.0, 25.98)), None, [], FAST, 0)
    assert res.trajectory is not None
    legs = np.linalg.norm(np.diff(res.trajectory.waypoints, axis=0), axis=1)
    assert len(legs) == 1 or legs.min() >= FAST.min_leg_m
    # The last leg is long enough to brake on: nothing is kept within 20 m of the target.
    np.testing.assert_array_equal(merge_short_legs(bunched, 5.0, 20.0).waypoints,
                                  bunched.waypoints[[0, 7]])
    far = Trajectory("uav2", np.array([[1130.0, -92.0, 30.0], [1396.0, 0.0, 30.0],
                                       [1396.2, 0.1, 30.0], [1400.0, 0.0, 30.0]]), speed_m_s=10.0)
    np.testing.assert_array_equal(merge_short_legs(far, 5.0, 20.0).waypoints,
                                  far.waypoints[[0, 3]])
    res = plan_own(scene, UavTask("uav2", (1130.0, -92.0), (1400.0, 0.0)), None, [], FAST, 1)
    assert res.trajectory is not None
    last_leg_m = float(np.hypot(*(res.trajectory.waypoints[-1, :2]
                                  - res.trajectory.waypoints[-2, :2])))
    assert last_leg_m >= FAST.min_final_leg_m


def _two_rows() -> tuple[list[UavTask], dict[str, str]]:
    """Three UAVs abreast in front, two behind them, all through the top channel: the back
    row's paths merge into the front row's lane at the threat's tangent."""
    starts = [(80.0, 60.0), (40.0, 60.0), (0.0, 60.0), (80.0, 20.0), (40.0, 20.0)]
    targets = [(1445.0, 40.0), (1400.0, 40.0), (1355.0, 40.0), (1422.0, 0.0), (1377.0, 0.0)]
    tasks = [UavTask(f"uav{i + 1}", s, t) for i, (s, t) in enumerate(zip(starts, targets,
                                                                         strict=True))]
    return tasks, {t.uav_id: "top" for t in tasks}


def test_a_hovering_uav_waits_for_the_lane_instead_of_detouring() -> None:
    scene = paper_scene()
    tasks, alloc = _two_rows()
    runs = {w: plan_fleet(scene, tasks, alloc, dataclasses.replace(PlannerParams(), max_wait_s=w),
                          seed=0) for w in (0.0, 30.0)}
    for res in runs.values():
        trajs = [r.trajectory for r in res.values()]
        assert all(t is not None for t in trajs)
        for i, a in enumerate(trajs):
            for b in trajs[i + 1:]:
                assert a is not None and b is not None
                assert min_separation(a, b)[0] >= scene.safe_distance_m
    no_wait, wait = runs[0.0], runs[30.0]
    assert all(r.trajectory is not None and r.trajectory.depart_s == 0.0
               for r in no_wait.values())
    front = max(r.trajectory.length_m for u, r in wait.items()
                if u in ("uav1", "uav2", "uav3") and r.trajectory is not None)
    for uav in ("uav4", "uav5"):
        waited, detoured = wait[uav].trajectory, no_wait[uav].trajectory
        assert waited is not None and detoured is not None
        assert waited.depart_s > 0.0  # it hovered while the front row went by
        assert waited.length_m <= 1.01 * front < detoured.length_m
        # and it arrives no more than WAIT_PREFERENCE_S later than by the detour
        assert waited.times()[-1] <= detoured.times()[-1] + WAIT_PREFERENCE_S


def test_clear_wait_is_the_first_wait_that_clears_a_passing_peer() -> None:
    free = Trajectory("uav1", np.array([[0.0, 0.0, 30.0], [500.0, 0.0, 30.0]]), 10.0)
    # A peer crossing the path at (200, 0) at t = 20 s, when uav1 would be there too.
    crossing = Trajectory("uav2", np.array([[200.0, -200.0, 30.0], [200.0, 200.0, 30.0]]),
                          10.0)
    wait_s = clear_wait(free, [crossing], 21.0, 30.0)
    assert wait_s > 0.0
    later = Trajectory("uav1", free.waypoints, 10.0, depart_s=wait_s)
    assert min_separation(later, crossing)[0] >= 21.0
    sooner = Trajectory("uav1", free.waypoints, 10.0, depart_s=wait_s - 1.0)
    assert min_separation(sooner, crossing)[0] < 21.0
    # A peer parked beside the path's end is as near after any wait: no wait.
    parked = Trajectory("uav3", np.array([[500.0, 15.0, 30.0]] * 2), 10.0)
    assert clear_wait(free, [parked], 21.0, 30.0) == 0.0
    assert clear_wait(free, [], 21.0, 30.0) == 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_a_hovering_uav_waits_for_a_gap_rather_than_take_the_lane_within_the_margin(
    seed: int,
) -> None:
    """Recorded at 20 UAVs (tests/data/swarm20-departure.json): planned without a wait, uav6
    takes the lane 20.1 m behind uav1 (flown 20.15 m, d_s 20 m) because that arrives 18 s
    sooner; the waiting plan keeps more of the separation margin and is taken."""
    mission = load_mission(Path(__file__).parent.parent / "mission_configs" / "swarm-20.yaml")
    # the recording's commits flew the constant-speed clock at 10 m/s: so does this plan
    scene = dataclasses.replace(mission.scene, flight=None, speed_m_s=10.0)
    params = mission.planner
    data = json.loads((Path(__file__).parent / "data" / "swarm20-departure.json").read_text())
    higher = [Trajectory(c["uav"], np.array(c["waypoints_enu"]), c["speed_m_s"], c["depart_s"])
              for c in data["higher"]]
    t = data["task"]
    task = UavTask(t["uav"], tuple(t["start"]), tuple(t["target"]), depart_s=t["depart_s"])
    channel = scene.channel(t["channel"])
    hurried = plan_own(scene, task, channel, higher, params, seed)
    waited = plan_own(scene, task, channel, higher, params, seed, may_wait=True)
    assert hurried.trajectory is not None and waited.trajectory is not None
    assert kept_separation_m(hurried.trajectory, higher, scene, params) < 21.0
    assert waited.trajectory.depart_s > task.depart_s + 5.0
    kept = kept_separation_m(waited.trajectory, higher, scene, params)
    assert kept >= kept_separation_m(hurried.trajectory, higher, scene, params) + 2.0
    assert not check_trajectory(scene, waited.trajectory, channel, higher)


def test_the_swarm_search_times_its_candidates_as_px4_flies_them() -> None:
    """A peer crosses the own path's middle waypoint when PX4 gets there (41.6 s from a
    hover at 8 m/s, not the constant-speed 37.5 s): the swarm search's cost sees the
    collision course only on PX4's clock, the one the exact check judges the plan on."""
    from planners.flight_batch import waypoint_times
    from planners.planning import build_cost

    mission = load_mission(Path(__file__).parent.parent / "mission_configs" / "paper-4uav.yaml")
    scene = dataclasses.replace(mission.scene, threats=(), channels=())
    assert scene.flight is not None
    own = np.array([[0.0, 0.0], [300.0, 0.0], [600.0, 0.0]])
    reach_s = waypoint_times(own, scene.speed_m_s, scene.accept_radius_m, model=scene.flight)
    assert reach_s[1] > 300.0 / scene.speed_m_s + 3.0
    peer = Trajectory("uav9", np.array([[300.0, -200.0, 30.0], [300.0, 200.0, 30.0]]),
                      speed_m_s=8.0, depart_s=float(reach_s[1]) - 25.0)
    task = UavTask("uav1", (0.0, 0.0), (600.0, 0.0), depart_s=0.0)
    shortfall = {}
    for name, sc in (("constant", dataclasses.replace(scene, flight=None)), ("px4", scene)):
        cost = build_cost(sc, task, None, [peer], mission.planner)
        _, violations = cost.evaluate(own[1:2].reshape(1, 2))
        shortfall[name] = float(violations[0, 3])
    need = scene.safe_distance_m + mission.planner.separation_margin_m
    assert shortfall["px4"] == pytest.approx(need, abs=0.5)  # straight through the peer
    assert shortfall["constant"] < 0.3 * need

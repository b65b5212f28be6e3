"""Algorithm 1's trajectory step: plan one UAV (``plan_own``) or a fleet in priority order.

``plan_own`` is the distributed step each agent runs on its own CPU: it plans its own UAV from
its start to its target slot through its allocated channel, against the trajectories already
committed by higher-priority UAVs. ``plan_fleet`` is the centralised loop used by
``swarmplan plan`` and the "centralised framework" baseline: the same ``plan_own`` for each UAV in
priority order, each against all trajectories planned before it.

Priority order: natural sort of the UAV ids (``uav2`` before ``uav10``), so every agent derives the
same order from the same membership. Each UAV's seed is derived from the round's seed and its id
(stable across processes). Targets come from the caller (``UavTask.target``, the slot assignment of
:mod:`planners.fleet`); the planner never changes them.

Hard guarantee: a returned trajectory has passed :func:`planners.safety.check_trajectory`, the
exact check (gate crossed, no threat entered, inside the geofence and the altitude band, at least
d_s from every given trajectory at every instant). Otherwise the result is infeasible and names
each violated constraint of the best attempt. Conflicts are resolved in space only (waypoints
deviate), except that a UAV hovering at its start may wait there for peers to pass
(``may_wait``). The cost plans for radius + ``threat_margin_m`` and
``d_s + separation_margin_m`` so that the exact check passes with room to spare.

Pipeline of one search: particles initialised through random points of the allocated gate ->
Know-PSO on the graded cost (separation sampled on a time grid, holds exact) -> waypoints
redistributed into the bends -> BFGS polish on the exact cost against the nearby peers ->
analytic snapping of waypoint runs that wrap one threat -> the best candidate by the full cost ->
the exact check. A failed check retries with all peers and wider margins.

Priority matters for path length: UAVs planned first take the inner lanes round a threat, so
ordering ids from the threat's axis outwards (as the benchmark does) avoids later UAVs having
to cross earlier ones.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from planners.cornering import turn_excess_m
from planners.cost import CostModel
from planners.fleet import priority_order, uav_seed
from planners.geometry import (
    FloatArray,
    min_distance_timed_batch,
    polyline_times,
)
from planners.params import PlannerParams
from planners.polish import polish, redistribute, snap_to_circles
from planners.pso import optimise
from planners.routed import route_plan, unavoidable
from planners.safety import Violation, check_trajectory, stack_trajectories
from planners.scene import Channel, Scene, Timing, Trajectory, UavTask
from planners.timing import fly

__all__ = [
    "WAIT_PREFERENCE_S",
    "Optimiser",
    "PlanResult",
    "Violation",
    "build_cost",
    "clear_wait",
    "flyable",
    "initial_swarm",
    "kept_separation_m",
    "know_pso",
    "merge_short_legs",
    "plan_fleet",
    "plan_own",
    "route_plan",
]


@dataclass(frozen=True)
class PlanResult:
    """One UAV's planning outcome: a checked trajectory, or the reasons there is none."""

    uav_id: str
    trajectory: Trajectory | None
    """None when infeasible."""
    violations: tuple[Violation, ...]
    """Empty when feasible; otherwise what the best attempt broke."""
    plan_time_s: float = field(default=0.0, compare=False)
    """Wall time plan_own spent on it [s] (time.perf_counter; not part of equality)."""
    cpu_time_s: float = field(default=0.0, compare=False)
    """CPU time of the planning thread on it [s] (time.thread_time): what the plan costs
    one core, whatever else the machine runs (benchmarks report this)."""

    @property
    def feasible(self) -> bool:
        """True when ``trajectory`` may be flown."""
        return self.trajectory is not None and not self.violations


def _nominals(task: UavTask, channel: Channel | None) -> list[FloatArray]:
    """start -> gate point -> target through both gate ends and the midpoint (or straight):
    the reference paths of the peer relevance filter, spanning where the swarm starts."""
    if channel is None:
        return [np.array([task.start, task.target], dtype=np.float64)]
    return [np.array([task.start, g, task.target], dtype=np.float64)
            for g in (channel.gate[0], channel.midpoint, channel.gate[1])]


def build_cost(
    scene: Scene,
    task: UavTask,
    channel: Channel | None,
    others: Sequence[Trajectory],
    params: PlannerParams,
    relevance_m: float | None = None,
) -> CostModel:
    """The cost model of one UAV's problem; peers beyond ``relevance_m`` of the nominal path
    (in space and time) are left out (None keeps every peer)."""
    peers = [o for o in others if o.uav_id != task.uav_id]
    if relevance_m is not None and peers:
        noms = _nominals(task, channel)
        stacked = stack_trajectories(peers)
        paths = np.stack([np.column_stack((q, np.full(len(q), scene.cruise_altitude_m)))
                          for q in noms])
        times = polyline_times(np.stack(noms), scene.speed_m_s, task.depart_s)
        near = min_distance_timed_batch(paths, times, stacked).min(axis=0)
        peers = [o for o, d in zip(peers, near, strict=True) if d < relevance_m]
    fence = scene.geofence.polygon
    return CostModel(
        start=np.array(task.start, dtype=np.float64),
        target=np.array(task.target, dtype=np.float64),
        gate=None if channel is None else np.array(channel.gate, dtype=np.float64),
        threat_centers=np.array([t.center for t in scene.threats], dtype=np.float64).reshape(-1, 2),
        threat_radii_m=np.array([t.radius_m + params.threat_margin_m for t in scene.threats]),
        fence=np.array(fence, dtype=np.float64) if len(fence) >= 3 else None,
        peers=stack_trajectories(peers),
        separation_m=scene.safe_distance_m + params.separation_margin_m,
        altitude_m=scene.cruise_altitude_m,
        speed_m_s=scene.speed_m_s,
        depart_s=task.depart_s,
        weight=params.penalty_weight,
        corner_accel_m_s2=params.corner_accel_m_s2,
        start_velocity=_start_velocity(task),
        flight=scene.flight,
        accept_radius_m=scene.accept_radius_m,
    )


def _bounds(scene: Scene, task: UavTask, channel: Channel | None,
            k: int) -> tuple[FloatArray, FloatArray]:
    """The search box per decision variable: the geofence's bounding box (or, without a fence,
    the box round start, target and gate grown by the start-target distance)."""
    pts = [task.start, task.target]
    if channel is not None:
        pts.extend(channel.gate)
    if len(scene.geofence.polygon) >= 3:
        pts.extend(scene.geofence.polygon)
        grow = 0.0
    else:
        grow = max(500.0, float(np.hypot(task.target[0] - task.start[0],
                                         task.target[1] - task.start[1])))
    arr = np.array(pts, dtype=np.float64)
    lo, hi = arr.min(axis=0) - grow, arr.max(axis=0) + grow
    return np.tile(lo, k), np.tile(hi, k)


def initial_swarm(
    task: UavTask, channel: Channel | None, params: PlannerParams, rng: np.random.Generator
) -> FloatArray:
    """``(particles, 2K)`` waypoints spread along start -> gate point -> target, plus noise.

    Each particle crosses its own random point of the allocated gate, so the swarm starts inside
    the allocated channel (the remedy FINDINGS.md measured against the flat-penalty failure).
    """
    n, k = params.particles, params.waypoints
    s = np.array(task.start, dtype=np.float64)
    t = np.array(task.target, dtype=np.float64)
    if channel is None:
        g = np.broadcast_to((s + t) / 2.0, (n, 2))
    else:
        g0, g1 = (np.array(p, dtype=np.float64) for p in channel.gate)
        g = g0 + rng.random((n, 1)) * (g1 - g0)
    l1 = np.linalg.norm(g - s, axis=1, keepdims=True)
    l2 = np.linalg.norm(t - g, axis=1, keepdims=True)
    along = (np.arange(1, k + 1) / (k + 1))[None, :] * (l1 + l2)  # (n, k) [m]
    f1 = np.clip(along / np.maximum(l1, 1e-9), 0.0, 1.0)[..., None]
    f2 = np.clip((along - l1) / np.maximum(l2, 1e-9), 0.0, 1.0)[..., None]
    on_leg1 = s + f1 * (g - s)[:, None, :]
    on_leg2 = g[:, None, :] + f2 * (t - g)[:, None, :]
    wp = np.where((along <= l1)[..., None], on_leg1, on_leg2)
    wp = wp + rng.normal(0.0, params.init_spread_m, wp.shape)
    return np.asarray(wp.reshape(n, 2 * k))


Optimiser = Callable[
    [Callable[[FloatArray], FloatArray], FloatArray, tuple[FloatArray, FloatArray], PlannerParams,
     np.random.Generator],
    FloatArray,
]
"""(cost, x0, bounds, params, rng) -> best x: the swarm search step, replaceable for benchmarks."""


def know_pso(
    cost: Callable[[FloatArray], FloatArray],
    x0: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    params: PlannerParams,
    rng: np.random.Generator,
) -> FloatArray:
    """The default :data:`Optimiser`: Know-PSO or PSO per ``params.variant``."""
    return optimise(cost, x0, bounds, params, rng).gbest_x


def _near_peers(model: CostModel, x: FloatArray, reach_m: float) -> CostModel:
    """The model with only the peers within separation + ``reach_m`` of path ``x``: a local
    polish cannot reach the others, and the full model still picks the final candidate."""
    if not model.peers.count:
        return model
    p = model.paths(x[None])
    seg = np.linalg.norm(np.diff(p, axis=1), axis=2)
    times = model.depart_s + np.concatenate(([[0.0]], np.cumsum(seg, axis=1)), axis=1) / (
        model.speed_m_s)
    p3 = np.concatenate((p, np.full((1, p.shape[1], 1), model.altitude_m)), axis=2)
    d = min_distance_timed_batch(p3, times, model.peers)[0]
    keep = d < model.separation_m + reach_m
    return replace(model, peers=model.peers.select(keep))


def _search(model: CostModel, task: UavTask, channel: Channel | None, scene: Scene,
            params: PlannerParams, rng: np.random.Generator, optimiser: Optimiser,
            hints: Sequence[FloatArray] = ()) -> FloatArray:
    """Swarm search, then redistribute -> polish -> snap; the best by the full cost.

    ``hints`` (decision rows, e.g. the path planned without peers) replace the first particles
    and are candidates at the end: a swarm started elsewhere missed a peer-free shortest path
    that was legal (1505 m flown against 1356 m, 20 UAVs).
    """
    k = params.waypoints
    bounds = _bounds(scene, task, channel, k)
    x0 = initial_swarm(task, channel, params, rng)
    for i, h in enumerate(hints[: len(x0)]):
        x0[i] = h
    coarse = replace(model, exact_separation=False)
    best = np.asarray(optimiser(coarse, x0, bounds, params, rng), dtype=np.float64)
    cands = [best, *hints]
    if params.polish:
        local = _near_peers(model, best, params.polish_reach_m)
        x = redistribute(model.paths(best[None])[0]).ravel()
        x = polish(local.smooth, x, iterations=params.polish_iterations)
        cands.append(x)
        path = model.paths(x[None])[0]
        for absorb in (False, True):
            snapped = snap_to_circles(path, model.threat_centers, model.threat_radii_m,
                                      absorb=absorb)
            cands.append(snapped[1:-1].ravel())
    rows = np.array(cands)
    return np.asarray(rows[int(np.argmin(model(rows)))])


def _trajectory(task: UavTask, scene: Scene, x: FloatArray) -> Trajectory:
    xy = np.vstack((task.start, x.reshape(-1, 2), task.target))
    keep = np.concatenate(([True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6))
    keep[-1] = True
    xy = xy[keep]
    if len(xy) < 2:
        xy = np.vstack((xy, xy))
    wp = np.column_stack((xy, np.full(len(xy), scene.cruise_altitude_m)))
    return fly(scene, task.uav_id, wp, depart_s=task.depart_s, start_velocity=task.velocity)


def merge_short_legs(traj: Trajectory, min_leg_m: float, min_final_leg_m: float = 0.0
                      ) -> Trajectory:
    """``traj`` without interior waypoints closer than ``min_leg_m`` to the previously kept one
    or than ``max(min_leg_m, min_final_leg_m)`` to the target (start and target stay); ``traj``
    itself when none is that close.

    The polish and the snapping can leave waypoints bunched centimetres apart just before the
    target; the vehicle then counts them all reached inside its acceptance radius, at cruise
    speed, ends its mission there and stops a braking distance (about 10 m at 10 m/s) past the
    target, towards a neighbour's slot (seen in ``sim``: 19.7 m flown, d_s 20 m).
    """
    wp = traj.waypoints
    keep = [0]
    for i in range(1, len(wp) - 1):
        if float(np.hypot(*(wp[i, :2] - wp[keep[-1], :2]))) >= min_leg_m:
            keep.append(i)
    final_m = max(min_leg_m, min_final_leg_m)
    while len(keep) > 1 and float(np.hypot(*(wp[keep[-1], :2] - wp[-1, :2]))) < final_m:
        keep.pop()
    keep.append(len(wp) - 1)
    if len(keep) == len(wp):
        return traj
    timing = traj.timing
    if timing is not None:  # the same flight, less the items it passed within metres
        timing = Timing(timing.waypoint_s[keep], timing.track_s, timing.track,
                        timing.start_velocity)
    return Trajectory(traj.uav_id, wp[keep], speed_m_s=traj.speed_m_s, depart_s=traj.depart_s,
                      until_s=traj.until_s, timing=timing)


WAIT_PREFERENCE_S = 5.0
"""A plan that waits at its start is taken over one without a wait that arrives up to this
much earlier [s]: the wait hovers where the UAV is already safe, while a detour that loses the
same time crosses the lanes of the swarm (20 UAVs: 1601 m round against 18 s waited, the same
arrival)."""


def plan_own(
    scene: Scene,
    task: UavTask,
    channel: Channel | None,
    others: Sequence[Trajectory],
    params: PlannerParams,
    seed: int,
    *,
    optimiser: Optimiser = know_pso,
    may_wait: bool = False,
) -> PlanResult:
    """Plan ``task``'s UAV through ``channel`` against the committed ``others``.

    Conditions no path can fix (start or target inside a threat or outside the geofence, cruise
    altitude outside the band, a peer within d_s of the start at departure or parked within d_s
    of the target) are reported at once. Otherwise up to ``params.attempts`` searches: the first
    against the peers relevant to the nominal path, later ones against all peers, with fresh
    random streams and wider margins. The first trajectory that passes the exact check and is
    :func:`flyable` is returned (else the first that passes the check); else an infeasible
    result with the best attempt's violations.

    ``may_wait`` lets a UAV that hovers at its start wait there (a later ``depart_s``, up to
    ``params.max_wait_s``) instead of detouring round peers that pass first
    (:func:`clear_wait`): of the plan without a wait and the plan after the shortest wait that
    clears its peer-free path, the flyable one, then the one that keeps more of the
    separation margin (:func:`kept_separation_m`), else the one that arrives first (the
    waiting one unless the other is ``WAIT_PREFERENCE_S`` earlier).
    Without it, 20 UAVs leaving a grid at once into two channels looped up to 300 m to fall
    in line.
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    if params.route_first:
        routed = route_plan(scene, task, channel, others, params, may_wait=may_wait)
        if routed is not None:
            return PlanResult(task.uav_id, routed, (), time.perf_counter() - t0,
                              time.thread_time() - c0)
    rng = np.random.default_rng(seed)
    wait_s = 0.0
    hints: tuple[FloatArray, ...] = ()
    if may_wait and params.max_wait_s > 0.0 and any(o.uav_id != task.uav_id for o in others):
        free = _plan_fixed(scene, task, channel, (), params, np.random.default_rng([seed, 1]),
                           optimiser)
        if free[0] is not None:
            hints = (free[2],)
            wait_s = clear_wait(free[0], others, scene.safe_distance_m
                                + params.separation_margin_m, params.max_wait_s)
    now = _plan_fixed(scene, task, channel, others, params, rng, optimiser, hints)
    if wait_s > 0.0:
        later = _plan_fixed(scene, replace(task, depart_s=task.depart_s + wait_s), channel,
                            others, params, np.random.default_rng([seed, 2]), optimiser, hints)
        if later[0] is not None and (
                now[0] is None or _waits_better(later[0], now[0], task, others, scene, params)):
            now = later
    return PlanResult(task.uav_id, now[0], now[1], time.perf_counter() - t0,
                      time.thread_time() - c0)


def _arrival_s(traj: Trajectory) -> float:
    return float(traj.times()[-1])


def _waits_better(later: Trajectory, now: Trajectory, task: UavTask,
                  others: Sequence[Trajectory], scene: Scene, params: PlannerParams) -> bool:
    """The waiting plan over the one without a wait: it is better by (flyable, whole metres
    of separation kept up to d_s plus half the margin), or as good and arrives at most
    ``WAIT_PREFERENCE_S`` later.

    The separation counts: at 20 UAVs a UAV took the lane 20.1 m behind a peer (flown:
    20.15 m) rather than wait 18 s for 23 m, because that arrived 18 s sooner.
    """
    def rank(traj: Trajectory) -> tuple[bool, float]:
        return flyable(traj, task, params), math.floor(kept_separation_m(traj, others, scene,
                                                                         params))

    waiting, hurrying = rank(later), rank(now)
    if waiting != hurrying:
        return waiting > hurrying
    return _arrival_s(later) <= _arrival_s(now) + WAIT_PREFERENCE_S


def kept_separation_m(traj: Trajectory, others: Sequence[Trajectory], scene: Scene,
                      params: PlannerParams) -> float:
    """The smallest distance [m] from ``traj`` to any other trajectory, capped at d_s plus
    half the separation margin: beyond it a plan keeps all it needs (the other half is for
    the vehicles' tracking error; the agent replans when a higher-priority plan comes
    closer)."""
    enough = scene.safe_distance_m + 0.5 * params.separation_margin_m
    peers = [o for o in others if o.uav_id != traj.uav_id]
    if not peers:
        return enough
    points, times = traj.timed()
    near = min_distance_timed_batch(points[None], times[None], stack_trajectories(peers))
    return min(enough, float(near.min()))


def clear_wait(free: Trajectory, others: Sequence[Trajectory], clearance_m: float,
               max_wait_s: float, step_s: float = 1.0) -> float:
    """The shortest wait at the start (a multiple of ``step_s`` up to ``max_wait_s``) that
    brings ``free`` (a path planned without peers) the least short of ``clearance_m`` from
    ``others``, waiting included; 0 when no wait does better than none.

    The shortfall is summed over the peers, as in the planner's cost: a peer parked beside the
    path's end is as near after any wait, and only the peers whose passage a wait avoids make
    one worth it.
    """
    peers = [o for o in others if o.uav_id != free.uav_id]
    if not peers:
        return 0.0
    waits = np.arange(0.0, max_wait_s + 1e-9, step_s)
    stacked = stack_trajectories(peers)
    points, own_times = free.timed()
    paths = np.broadcast_to(points, (len(waits), *points.shape))
    times = own_times[None, :] + waits[:, None]
    short = np.maximum(clearance_m - min_distance_timed_batch(paths, times, stacked), 0.0)
    total = short.sum(axis=1)
    best = int(np.argmax(total <= total.min() + 1e-6))  # the first (shortest) best wait
    return float(waits[best]) if total[best] < total[0] - 1e-6 else 0.0


def _plan_fixed(
    scene: Scene,
    task: UavTask,
    channel: Channel | None,
    others: Sequence[Trajectory],
    params: PlannerParams,
    rng: np.random.Generator,
    optimiser: Optimiser,
    hints: Sequence[FloatArray] = (),
) -> tuple[Trajectory | None, tuple[Violation, ...], FloatArray]:
    """The searches of :func:`plan_own` at ``task.depart_s``: a checked trajectory, or None
    and the best attempt's violations; and the last search's decision row.

    The first checked and :func:`flyable` trajectory ends the attempts; else the first checked
    one is returned, and when none passed, one more search without the turn limit."""
    given = unavoidable(scene, task, others)
    if given:
        return None, given, np.zeros(0)
    best: tuple[Violation, ...] | None = None
    legal: tuple[Trajectory, FloatArray] | None = None  # passed the check, turns too sharp
    x = np.zeros(0)
    schedule = [(a, params.corner_accel_m_s2) for a in range(params.attempts)]
    if math.isfinite(params.corner_accel_m_s2):
        # The turn limit is soft: sharp but separated beats no plan (a replan in flight).
        schedule.append((params.attempts - 1, math.inf))
    for attempt, accel in schedule:
        if math.isinf(accel) and legal is not None:
            break
        widen = 1.0 + 2.0 * attempt
        tries = replace(params, threat_margin_m=params.threat_margin_m * widen,
                        separation_margin_m=params.separation_margin_m * widen,
                        corner_accel_m_s2=accel)
        model = build_cost(scene, task, channel, others, tries,
                           relevance_m=params.relevance_m if attempt == 0 else None)
        x = _search(model, task, channel, scene, params, rng, optimiser, hints)
        traj = _trajectory(task, scene, x)
        lean = merge_short_legs(traj, params.min_leg_m, params.min_final_leg_m)
        violations: tuple[Violation, ...] = ()
        if lean is not traj and not check_trajectory(scene, lean, channel, others):
            traj = lean
        else:
            violations = check_trajectory(scene, traj, channel, others)
        if not violations:
            if flyable(traj, task, params):
                return traj, (), x
            legal = legal or (traj, x)
        elif best is None or len(violations) < len(best):
            best = violations
    if legal is not None:
        return legal[0], (), legal[1]
    assert best is not None
    return None, best, x


def flyable(traj: Trajectory, task: UavTask, params: PlannerParams) -> bool:
    """Whether the vehicle flies ``traj`` on time: no turn sharper than
    :data:`planners.cornering.MAX_TURN_DEG` (:mod:`planners.cornering`)."""
    return float(turn_excess_m(traj.waypoints[:, :2], _start_velocity(task), traj.speed_m_s,
                               params.corner_accel_m_s2)) <= 1e-6


def _start_velocity(task: UavTask) -> FloatArray | None:
    return None if task.velocity is None else np.array(task.velocity, dtype=np.float64)


def _parked(task: UavTask, scene: Scene, until_s: float = math.inf) -> Trajectory:
    """A UAV without a plan stays at its start (up to ``until_s``): later UAVs must keep
    clear of it."""
    p = np.array([[task.start[0], task.start[1], scene.cruise_altitude_m]] * 2)
    return Trajectory(task.uav_id, p, speed_m_s=scene.speed_m_s, depart_s=task.depart_s,
                      until_s=until_s)


def plan_fleet(
    scene: Scene,
    tasks: Sequence[UavTask],
    allocation: Mapping[str, str],
    params: PlannerParams,
    seed: int,
) -> dict[str, PlanResult]:
    """Plan every UAV in priority order, each against all trajectories planned before it.

    Args:
        allocation: uav_id -> channel name (from the allocation step).
        seed: the round's seed; UAV i uses ``uav_seed(seed, i)``.

    Returns:
        uav_id -> result, in priority order. An infeasible UAV is treated as parked at its start
        (at cruise altitude) by the UAVs after it.
    """
    by_id = {t.uav_id: t for t in tasks}
    committed: list[Trajectory] = []
    results: dict[str, PlanResult] = {}
    order = priority_order(by_id)
    for k, uid in enumerate(order):
        task = by_id[uid]
        channel = scene.channel(allocation[uid]) if uid in allocation else None
        # The lower-priority UAVs still hover at their starts, as in the swarm's departure:
        # they leave only after this one has planned, and may wait there for long
        # (agent.protocol.departure), so the plans keep clear of their starts.
        waiting = [_parked(by_id[u], scene) for u in order[k + 1:]]
        res = plan_own(scene, task, channel, [*committed, *waiting], params,
                       uav_seed(seed, uid), may_wait=True)
        results[uid] = res
        committed.append(res.trajectory if res.trajectory is not None else _parked(task, scene))
    return results

"""Planning at swarm scale (issue 18): per-UAV plan time, fleet length, and in-flight replans.

``python -m bench.fleet_planning [--reps N] [--quick]`` plans four scenes as ``swarmplan plan``
does (allocation, then every UAV in priority order against all planned before it), with

* **route-first**: this landing's planner (the tangent route, lanes and waits before PSO);
* **PSO only**: the previous landing's planner (``route_first=False``: Know-PSO with waits);

both in the same process, one thread. It prints, per scene and planner, the per-UAV plan time
(median and max, CPU time of the planning thread, so other load on the machine does not count),
the plan's wall time in all, the fleet's length against the sum of the UAVs' own shortest paths
L* (round the threats through their channel to their slot, no peers), the worst L / L*, and the
paper's figure (0.72 s per UAV onboard) over the median. Then the **in-flight replan**: 60 s
into the route-first plan, every UAV replans from where it is, moving, against all the others'
trajectories (what a survivor does after a loss), median and max CPU time.

Scenes: ``paper-4uav`` and ``swarm-20`` / ``swarm-50`` from ``mission_configs/``, and the issue's
12-UAV column (one threat of 300 m radius, d_s 25 m, starts 30 m apart), built here.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402

from agent.mission.config import Mission, load_mission, parse_mission  # noqa: E402
from planners import routes  # noqa: E402
from planners.fleet import assign_targets, priority_order, uav_seed  # noqa: E402
from planners.framework import allocate_channels  # noqa: E402
from planners.planning import PlanResult, plan_fleet, plan_own  # noqa: E402
from planners.routes import route_through  # noqa: E402
from planners.scene import Trajectory, UavTask  # noqa: E402
from planners.visibility import Circles  # noqa: E402

__all__ = ["COLUMN_12", "Outcome", "main", "plan_scene"]

ROOT = Path(__file__).resolve().parent.parent
PAPER_S_PER_UAV = 0.72
"""The paper's onboard planning time per UAV (section 4) [s]."""
REPLAN_AT_S = 60.0
"""When the in-flight replans start, on the plan's clock [s]."""

COLUMN_12 = """
mission: column-12
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
cruise: {altitude_m: 30.0, speed_m_s: 10.0}
safe_distance_m: 25.0
threats:
  - {name: radar, center: [700.0, 0.0], radius_m: 300.0, value: 1.0}
start_area: {center: [0.0, 0.0], radius_m: 200.0}
target_area: {center: [1500.0, 0.0], radius_m: 200.0}
geofence:
  polygon: [[-300.0, -900.0], [1900.0, -900.0], [1900.0, 900.0], [-300.0, 900.0]]
  max_altitude_m: 120.0
allocation: {energy_coefficient: 4.0e-3, iterations: 3000, seed: 0}
fleet:
""" + "".join(f"  - {{id: uav{k + 1}, start: [0.0, {165.0 - 30.0 * k}]}}\n" for k in range(12))
"""The issue's 12-UAV scene: a column 30 m apart splitting 6/6 over one large threat."""


@dataclass(frozen=True)
class Outcome:
    """One scene planned by one planner."""

    results: Mapping[str, PlanResult]
    wall_s: float
    """Wall time of the planning in all (allocation excluded) [s]."""
    fleet_m: float
    shortest_m: float
    """Sum of the UAVs' own shortest paths L* [m]."""
    worst_ratio: float
    """The largest L / L* of any UAV."""
    tasks: tuple[UavTask, ...]
    allocation: Mapping[str, str]

    @property
    def cpu_ms(self) -> list[float]:
        return [1000.0 * r.cpu_time_s for r in self.results.values()]

    @property
    def feasible(self) -> int:
        return sum(r.feasible for r in self.results.values())


def scenes(quick: bool) -> dict[str, Mission]:
    """The benchmark's missions by name."""
    out = {"paper-4uav": load_mission(ROOT / "mission_configs" / "paper-4uav.yaml"),
           "column-12": parse_mission(COLUMN_12, "column-12")[1],
           "swarm-20": load_mission(ROOT / "mission_configs" / "swarm-20.yaml")}
    if not quick:
        out["swarm-50"] = load_mission(ROOT / "mission_configs" / "swarm-50.yaml")
    return out


def plan_scene(mission: Mission, route_first: bool) -> Outcome:
    """Allocate and plan ``mission``'s fleet as ``swarmplan plan`` does, with a cold route
    cache (a swarm plans each route once)."""
    routes.clear_route_cache()
    starts = mission.starts()
    allocation, _ = allocate_channels(mission.scene, starts, mission.allocation)
    order = priority_order(starts)
    channels = {u: mission.scene.channel(allocation[u]) for u in order}
    targets = assign_targets(order, channels, mission.target_slots, starts=starts)
    tasks = tuple(UavTask(u, starts[u], targets[u]) for u in order)
    params = replace(mission.planner, route_first=route_first)
    t0 = time.perf_counter()
    results = plan_fleet(mission.scene, tasks, allocation, params, mission.allocation.seed)
    wall = time.perf_counter() - t0
    circles = Circles.of([t.center for t in mission.scene.threats],
                         [t.radius_m for t in mission.scene.threats])
    fleet = shortest = 0.0
    worst = 0.0
    for task in tasks:
        best = route_through(task.start, task.target, channels[task.uav_id], circles)
        traj = results[task.uav_id].trajectory
        if best is None or traj is None:
            continue
        fleet += traj.length_m
        shortest += best.length_m
        worst = max(worst, traj.length_m / best.length_m)
    return Outcome(results, wall, fleet, shortest, worst, tasks, allocation)


def replan_in_flight(mission: Mission, outcome: Outcome, at_s: float) -> list[float]:
    """CPU time [ms] of each UAV's replan from where it is at ``at_s`` (moving: its velocity
    then), against every other UAV's trajectory from then on; UAVs already arrived skip."""
    trajs: dict[str, Trajectory] = {u: r.trajectory for u, r in outcome.results.items()
                                    if r.trajectory is not None}
    out: list[float] = []
    for task in outcome.tasks:
        own = trajs.get(task.uav_id)
        if own is None or own.arrive_s <= at_s:
            continue
        here = own.position_at(at_s)
        ahead = own.position_at(at_s + 1.0)
        velocity = (float(ahead[0] - here[0]), float(ahead[1] - here[1]))
        moving = UavTask(task.uav_id, (float(here[0]), float(here[1])), task.target,
                         depart_s=at_s, velocity=velocity if own.depart_s < at_s else None)
        others = [t.clip_from(at_s) for u, t in trajs.items() if u != task.uav_id]
        channel = mission.scene.channel(outcome.allocation[task.uav_id])
        res = plan_own(mission.scene, moving, channel, others, mission.planner,
                       uav_seed(mission.allocation.seed, task.uav_id))
        out.append(1000.0 * res.cpu_time_s)
    return out


def _median_max(values: Sequence[float]) -> str:
    return f"{statistics.median(values):8.1f} {max(values):8.1f}" if values else "       -        -"


def main(argv: Sequence[str] | None = None) -> None:
    """Print the tables (see the module)."""
    ap = argparse.ArgumentParser(prog="python -m bench.fleet_planning", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3, help="runs per scene and planner (the "
                    "table shows the run with the median wall time)")
    ap.add_argument("--quick", action="store_true", help="leave out swarm-50")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}; times are CPU of the planning thread "
          f"(per UAV) and wall (in all); paper: {PAPER_S_PER_UAV:.2f} s per UAV")
    print(f"{'scene':<11}{'UAVs':>5}  {'planner':<12}{'median ms':>9}{'max ms':>9}"
          f"{'wall s':>8}{'fleet/L*':>10}{'worst':>8}{'ok':>7}{'paper/med':>10}")
    kept: dict[str, Outcome] = {}
    for name, mission in scenes(args.quick).items():
        for label, route_first in (("route-first", True), ("PSO only", False)):
            runs = sorted((plan_scene(mission, route_first) for _ in range(args.reps)),
                          key=lambda o: o.wall_s)
            o = runs[len(runs) // 2]
            med = statistics.median(o.cpu_ms)
            print(f"{name:<11}{len(o.tasks):>5}  {label:<12}{med:9.1f}{max(o.cpu_ms):9.1f}"
                  f"{o.wall_s:8.2f}{o.fleet_m / o.shortest_m:10.4f}{o.worst_ratio:8.3f}"
                  f"{o.feasible:>4}/{len(o.tasks):<2}{1000.0 * PAPER_S_PER_UAV / med:10.1f}")
            if route_first:
                kept[name] = o
    print(f"\nin-flight replan at t = {REPLAN_AT_S:.0f} s (route-first), every UAV still "
          "flying, against all others [ms CPU]")
    print(f"{'scene':<11}{'replans':>8}{'median':>9}{'max':>9}")
    for name, mission in scenes(args.quick).items():
        times = replan_in_flight(mission, kept[name], REPLAN_AT_S)
        print(f"{name:<11}{len(times):>8} {_median_max(times)}")


if __name__ == "__main__":
    main()

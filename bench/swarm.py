"""Swarm benchmark: replanning latency after faults, and distributed vs centralised planning.

Runs the real ``swarmplan sim`` (vehicle simulators, agents, Zenoh, MAVSDK) and reads its report.

* Latency (issue 4): from a SIGKILL, a freeze (SIGSTOP) and a join to every survivor's new
  mission accepted by its vehicle, wall seconds at speedup 1, median over ``--runs`` runs, with
  the split detection / agreement (epoch) / allocation / planning / upload.
* Table 4 of the paper: each agent's own planning time and the round's wall time (announcement
  to the last mission accepted) in the swarm, next to one process planning the whole fleet
  (``planners.framework.solve``, the "centralised framework") in this process.

``python -m bench.swarm [--runs N] [--quick] [--faults kill-agent,freeze,join] [--no-table4]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from agent.mission.config import load_mission
from planners.framework import solve

ROOT = Path(__file__).resolve().parent.parent
PAPER4 = ROOT / "mission_configs" / "paper-4uav.yaml"
_SPLIT = ("detection_s", "epoch_s", "allocation_s", "planning_s", "upload_s")


def run_sim(mission: Path, *args: str, speedup: float, duration_s: float) -> dict[str, Any]:
    """One ``swarmplan sim`` run; its report."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        cmd = [sys.executable, "-m", "agent", "sim", str(mission), "--quiet",
               "--speedup", str(speedup), "--duration", str(duration_s),
               "--report", str(report), *args]
        subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
        data: dict[str, Any] = json.loads(report.read_text())
        return data


def fault_latency(report: dict[str, Any], speedup: float) -> dict[str, float] | None:
    """Worst survivor's fault -> mission accepted [wall s] and the median split of survivors.

    For a join the clock starts at the joiner's liveliness token (the first member_joined of it
    that anyone logged: its vehicle is healthy by then), not at the launch of its processes;
    that start-up (import, Zenoh, MAVSDK connect and health) is reported as ``startup_s``.
    """
    rows = [r for r in report["summary"]["replans"] if r.get("total_s") is not None]
    if not rows:
        return None
    out = {"total_s": max(r["total_s"] for r in rows) / speedup}
    for key in _SPLIT:
        values = [r[key] for r in rows if r.get(key) is not None]
        out[key] = statistics.median(values) / speedup if values else float("nan")
    out["startup_s"] = 0.0
    if rows[0]["fault"] == "join":
        detections = [r["detection_s"] for r in rows if r.get("detection_s") is not None]
        token_s = min(detections) / speedup
        out["startup_s"] = token_s
        out["total_s"] -= token_s
        out["detection_s"] -= token_s
    return out


FAULTS = {
    "kill-agent": ["--kill-agent", "uav2@25"],
    "freeze": ["--freeze", "uav2@25"],
    "join": ["--join", "uav5@25"],
}
TARGETS = {"kill-agent": "<= 1.0", "freeze": "<= 2.0", "join": "<= 1.5"}
"""Issue 4: kill <= 1.0 s, freeze <= lease (1 s) + 1 s, join <= 1.5 s."""


def latency_table(runs: int, faults: list[str]) -> None:
    print(f"\nReplanning latency, paper 4-UAV scene, speedup 1, median of {runs} runs [wall s]")
    print(f"{'fault':<11} {'total':>7} {'target':>7} {'detect':>7} {'agree':>7} "
          f"{'alloc':>7} {'plan':>7} {'upload':>7} {'min':>7} {'max':>7} {'runs ok':>8}")
    for name in faults:
        results = []
        for _ in range(runs):
            lat = fault_latency(run_sim(PAPER4, *FAULTS[name], speedup=1.0, duration_s=32.0), 1.0)
            if lat is not None:
                results.append(lat)
        if not results:
            print(f"{name:<11} no replan measured")
            continue
        med = {k: statistics.median(r[k] for r in results) for k in results[0]}
        totals = [r["total_s"] for r in results]
        print(f"{name:<11} {med['total_s']:7.3f} {TARGETS[name]:>7} {med['detection_s']:7.3f} "
              f"{med['epoch_s']:7.3f} {med['allocation_s']:7.3f} {med['planning_s']:7.3f} "
              f"{med['upload_s']:7.3f} {min(totals):7.3f} {max(totals):7.3f} "
              f"{len(results):>5}/{runs}")
        if name == "join":
            print(f"{'':<11} (the joiner's own start-up before its token, not counted: median "
                  f"{med['startup_s']:.3f} s)")
    print("total: fault (join: the joiner's token) -> every member's new mission accepted, worst "
          "member; the split is the members' median per step: detect = the member sees the "
          "token change, agree = until it adopts the new epoch (debounce and announcement), "
          "plan = its own plan, upload = until its vehicle accepts the mission, which waits "
          "for the epoch's plan start (start_in_s 0.5 s after the announcement).")


def table4(runs: int) -> None:
    scenes = {2: "paper-2uav", 3: "paper-3uav", 4: "paper-4uav", 10: "swarm-10"}
    print(f"\nDistributed vs centralised planning (paper Table 4), median of {runs} runs [s]")
    print(f"{'UAVs':>4} {'own plan (median)':>18} {'own plan (max)':>15} {'round wall':>11} "
          f"{'centralised':>12} {'ratio':>6} {'paper dist/cent':>16}")
    paper = {2: "0.72/2.2", 3: "0.73/3.1", 4: "0.73/4.2", 10: "-"}
    for n, name in scenes.items():
        path = ROOT / "mission_configs" / f"{name}.yaml"
        mission = load_mission(path)
        own: list[float] = []
        worst: list[float] = []
        rounds: list[float] = []
        central: list[float] = []
        for _ in range(runs):
            t0 = time.perf_counter()
            solve(mission.scene, mission.starts(), mission.target_slots, mission.allocation,
                  mission.planner)
            central.append(time.perf_counter() - t0)
            rep = run_sim(path, speedup=10.0, duration_s=6.0)
            ev = rep["events"]
            plans = [e for e in ev if e["kind"] == "plan" and e["epoch"] == 1
                     and e.get("revision", 0) == 0]
            if not plans:
                continue
            own.append(statistics.median(e["plan_time_s"] for e in plans))
            worst.append(max(e["plan_time_s"] for e in plans))
            start = min(e["t_s"] for e in ev if e["kind"] == "epoch" and e["epoch"] == 1)
            done = [e["t_s"] for e in ev if e["kind"] == "mission_accepted" and e["epoch"] == 1]
            if len(done) >= n:
                rounds.append((max(done) - start) / 10.0)
        if not own:
            print(f"{n:>4} no plan measured")
            continue
        c = statistics.median(central)
        r = statistics.median(rounds) if rounds else float("nan")
        print(f"{n:>4} {statistics.median(own):18.3f} {statistics.median(worst):15.3f} "
              f"{r:11.3f} {c:12.3f} {c / statistics.median(own):6.1f} {paper[n]:>16}")
    print("round wall: epoch announced -> last mission accepted, including the 0.5 s "
          "start_in_s every plan waits for; all agents share this 2-core machine.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 runs, latency only")
    parser.add_argument("--faults", default=",".join(FAULTS),
                        help=f"comma-separated subset of {', '.join(FAULTS)}")
    parser.add_argument("--no-table4", action="store_true", help="latency only")
    args = parser.parse_args()
    runs = 2 if args.quick else args.runs
    faults = [f for f in args.faults.split(",") if f]
    unknown = set(faults) - set(FAULTS)
    if unknown:
        parser.error(f"--faults: unknown {', '.join(sorted(unknown))}; use {', '.join(FAULTS)}")
    print(f"load average (1/5/15 min) at the start: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if faults:
        latency_table(runs, faults)
    if not (args.quick or args.no_table4):
        table4(max(1, runs // 2))
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()

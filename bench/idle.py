"""Idle CPU per agent (issue 4: <= 2 % of a core at 20 UAVs), measured on a quiet swarm.

``bench.scale`` measures idle windows inside a whole 20-UAV flight, where the other 19 agents,
their vehicles and every planning round share the two cores. This one isolates the idle cost:
20 vehicles and 20 agents of ``swarm-20`` with a 21st UAV added to the fleet and the launch
waiting for all 21, so every agent stays idle (waiting: token, State every 2 s, telemetry at the
idle rate, Zenoh keep-alives to 19 peers) for as long as the window lasts. Each agent's CPU is
read per thread from ``/proc`` (:func:`bench.procstat.thread_cpu`) at the start and the end of
the window and split into the asyncio loop (``main``), Zenoh's runtime and MAVSDK's threads.

Baselines, in the same process: one agent alone (fleet of 2, the other never started), which has
the vehicle link and the loop but no peer to hear (the ratio says what 19 peers add); and a full
mesh of as many bare Zenoh peers (:mod:`bench.zenoh_node`: the agents' Zenoh settings, a token,
an idle State's traffic, nothing else), which is the floor set by Zenoh's keep-alives.

``python -m bench.idle [--agents N] [--warmup S] [--window S]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from agent.sim.procs import ManagedProcess, PortPool, Supervisor
from bench.procstat import summary, thread_cpu
from bench.watch import ROOT, load_average

__all__ = ["idle_mission", "main"]

SWARM20 = ROOT / "mission_configs" / "swarm-20.yaml"
IDLE_CPU_LIMIT_PCT = 2.0
HOME = "47.397742,8.545594,488.0"
"""swarm-20's origin: every vehicle starts at home; the agents never fly here."""
_GROUPS = ("main", "zenoh", "mavsdk")


def idle_mission(base: dict[str, Any], agents: int) -> dict[str, Any]:
    """``base`` cut to its first ``agents`` UAVs plus one that never comes: nobody launches."""
    m = dict(base)
    fleet = list(base["fleet"])[:agents]
    fleet.append({"id": "absent", "start": [0.0, -100.0]})
    m["fleet"] = fleet
    m["agent"] = dict(base.get("agent", {}), min_fleet=len(fleet), launch_wait_s=86_400.0)
    return m


def _mesh(endpoints: Sequence[str], i: int) -> list[str]:
    """Node ``i`` of a full mesh, as ``sim`` builds it: listen on its endpoint, connect to all
    the others."""
    argv = ["--listen", endpoints[i]]
    for j, endpoint in enumerate(endpoints):
        if j != i:
            argv += ["--connect", endpoint]
    return argv


def _window(procs: Mapping[str, ManagedProcess], warmup_s: float, window_s: float, work: Path
            ) -> tuple[float, dict[str, dict[str, float]], dict[str, dict[str, float]]]:
    """After ``warmup_s``, each process's CPU per thread group at the start and the end of a
    ``window_s`` window: (measured seconds, before, after)."""
    time.sleep(warmup_s)
    t0, before = time.monotonic(), {k: thread_cpu(p.pid) for k, p in procs.items()}
    time.sleep(window_s)
    t1, after = time.monotonic(), {k: thread_cpu(p.pid) for k, p in procs.items()}
    dead = [k for k, p in procs.items() if not p.running()]
    if dead:
        raise SystemExit(f"{dead} ended during the window: see {work}")
    return t1 - t0, before, after


def measure(agents: int, warmup_s: float, window_s: float) -> dict[str, list[float]]:
    """Per-agent CPU [% of a core] over the window, by thread group and in total."""
    with tempfile.TemporaryDirectory(prefix="bench-idle-") as tmp:
        work = Path(tmp)
        mission = work / "idle.yaml"
        base = yaml.safe_load(SWARM20.read_text())
        mission.write_text(yaml.safe_dump(idle_mission(base, agents), sort_keys=False))
        ids = [str(u["id"]) for u in base["fleet"][:agents]]
        ports = PortPool()
        udp = {u: ports.udp() for u in ids}
        endpoints = [f"tcp/127.0.0.1:{ports.tcp()}" for _ in ids]
        with Supervisor(work) as sup:
            for sysid, u in enumerate(ids, start=1):
                sup.start(f"vehicle {u}", [sys.executable, "-m", "sitl.vehicle", "--port",
                                           str(udp[u]), "--sysid", str(sysid), "--home", HOME,
                                           "--uav", u], f"vehicle-{u}.log")
            procs = {
                u: sup.start(f"agent {u}",
                             [sys.executable, "-m", "agent", "run", "--mission", str(mission),
                              "--id", u, "--vehicle", f"udpin://127.0.0.1:{udp[u]}",
                              *_mesh(endpoints, i)], f"agent-{u}.log")
                for i, u in enumerate(ids)
            }
            span_s, before, after = _window(procs, warmup_s, window_s, work)
    out: dict[str, list[float]] = {g: [] for g in (*_GROUPS, "total")}
    for u in ids:
        per = {g: 100 * (after[u].get(g, 0.0) - before[u].get(g, 0.0)) / span_s
               for g in _GROUPS}
        for g, v in per.items():
            out[g].append(v)
        out["total"].append(sum(per.values()))
    return out


def measure_mesh(nodes: int, lease_s: float, warmup_s: float, window_s: float) -> list[float]:
    """CPU [% of a core] of each bare Zenoh peer (:mod:`bench.zenoh_node`) in a full mesh of
    ``nodes``, with the agents' Zenoh settings: what Zenoh costs before any agent work."""
    with tempfile.TemporaryDirectory(prefix="bench-mesh-") as tmp:
        work = Path(tmp)
        ports = PortPool()
        endpoints = [f"tcp/127.0.0.1:{ports.tcp()}" for _ in range(nodes)]
        with Supervisor(work) as sup:
            procs = {
                f"n{i}": sup.start(f"node {i}",
                                   [sys.executable, "-m", "bench.zenoh_node", "--key", f"n{i}",
                                    "--lease", str(lease_s), *_mesh(endpoints, i)], f"node-{i}.log")
                for i in range(nodes)
            }
            span_s, before, after = _window(procs, warmup_s, window_s, work)
    return [100 * (sum(after[k].values()) - sum(before[k].values())) / span_s for k in procs]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.idle", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, default=20, help="agents in the swarm (<= 20)")
    parser.add_argument("--warmup", type=float, default=20.0, help="before the window [s]")
    parser.add_argument("--window", type=float, default=40.0, help="measured window [s]")
    a = parser.parse_args(argv)
    load0 = load_average()
    alone = measure(1, a.warmup, a.window)
    swarm = measure(a.agents, a.warmup, a.window)
    lease_s = float(yaml.safe_load(SWARM20.read_text()).get("agent", {}).get("lease_s", 1.0))
    mesh = measure_mesh(a.agents, lease_s, a.warmup, a.window)
    load1 = load_average()
    print(f"\nidle CPU per agent [% of one core], window {a.window:.0f} s after {a.warmup:.0f} s; "
          f"load before {load0[0]:.2f}, after {load1[0]:.2f}")
    print(f"{'thread group':<14} {'alone':>8} {f'{a.agents} agents':>10} {'max':>8} {'min':>8}"
          f" {'ratio':>7}")
    for g in (*_GROUPS, "total"):
        base = statistics.median(alone[g])
        med, hi, lo = summary(swarm[g])
        ratio = med / base if base > 0 else float("nan")
        print(f"{g:<14} {base:8.2f} {med:10.2f} {hi:8.2f} {lo:8.2f} {ratio:7.2f}")
    med_mesh, hi_mesh, lo_mesh = summary(mesh)
    print(f"{'bare Zenoh':<14} {'':>8} {med_mesh:10.2f} {hi_mesh:8.2f} {lo_mesh:8.2f} "
          f"{'':>7}   ({a.agents} Zenoh peers, lease {lease_s:g} s, no agent)")
    med = statistics.median(swarm["total"])
    verdict = "met" if med <= IDLE_CPU_LIMIT_PCT else "MISSED"
    print(f"target: median <= {IDLE_CPU_LIMIT_PCT:.0f} % of a core: {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

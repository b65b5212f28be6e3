"""Run one ``swarmplan sim`` while sampling its agent processes from ``/proc`` every few seconds.

Shared by :mod:`bench.scale` and :mod:`bench.soak`. The sim runs as a child process with its
logs in a fresh directory; that directory's path in the agents' command lines tells this run's
agents from any other swarm on the machine.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.procstat import AgentProcess, ProcSample, agent_processes, sample

__all__ = ["Watched", "load_average", "watch_sim"]

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Watched:
    """What one watched run produced."""

    report: dict[str, Any]
    agents: dict[str, AgentProcess] = field(default_factory=dict)
    samples: dict[str, list[ProcSample]] = field(default_factory=dict)
    """Per UAV id, in time order (one agent process per id in a sim run)."""
    live_counts: list[tuple[float, int]] = field(default_factory=list)
    """(wall s, agents alive) at each sampling sweep."""
    load_before: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_after: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall_s: float = 0.0
    end_wall_s: float = 0.0
    returncode: int = 0
    output: str = ""

    @property
    def events(self) -> list[dict[str, Any]]:
        events: list[dict[str, Any]] = self.report.get("events", [])
        return events

    def to_wall(self, uav: str, t_s: float) -> float:
        """An event time of ``uav``'s agent on the sim clock, in wall seconds."""
        a = self.agents[uav]
        return a.clock_epoch + t_s / a.speedup


def load_average() -> tuple[float, float, float]:
    return os.getloadavg()


def watch_sim(
    mission: Path,
    sim_args: Sequence[str],
    interval_s: float,
    timeout_s: float,
    keep_logs: Path | None = None,
) -> Watched:
    """Run ``swarmplan sim mission --quiet sim_args...`` to its end, sampling every agent."""
    with tempfile.TemporaryDirectory(prefix="swarmplan-bench-") as tmp:
        logs = keep_logs or Path(tmp) / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        report = logs / "report.json"
        cmd = [sys.executable, "-m", "agent", "sim", str(mission), "--quiet",
               "--logs", str(logs), "--report", str(report), *sim_args]
        out = Watched(report={}, load_before=load_average())
        t0 = time.time()
        with open(logs / "sim-output.txt", "w") as sink:
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=sink, stderr=subprocess.STDOUT)
            try:
                while proc.poll() is None:
                    if time.time() - t0 > timeout_s:
                        proc.terminate()
                        proc.wait(30)
                        break
                    _sweep(out, str(logs))
                    time.sleep(interval_s)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
        out.end_wall_s = time.time()
        out.wall_s = out.end_wall_s - t0
        out.load_after = load_average()
        out.returncode = proc.returncode
        out.output = (logs / "sim-output.txt").read_text()
        if report.exists():
            out.report = json.loads(report.read_text())
        if keep_logs is not None:  # the raw samples, for a look afterwards
            raw = {u: [dataclasses.astuple(x) for x in xs] for u, xs in out.samples.items()}
            (logs / "samples.json").write_text(json.dumps(
                {"fields": [f.name for f in dataclasses.fields(ProcSample)], "samples": raw,
                 "live": out.live_counts,
                 "clock_epoch": {u: a.clock_epoch for u, a in out.agents.items()}}))
        return out


def _sweep(out: Watched, marker: str) -> None:
    now = time.time()
    live = agent_processes(marker)
    for a in live:
        known = out.agents.get(a.uav)
        if known is not None and known.pid != a.pid:
            continue  # one process per id in a sim run; ignore anything else
        out.agents.setdefault(a.uav, a)
        s = sample(a.pid, now)
        if s is not None:
            out.samples.setdefault(a.uav, []).append(s)
    out.live_counts.append((now, len(live)))

"""Scale benchmark (issue 4): a 20-UAV ``swarmplan sim`` on this machine, per-agent cost.

One run of ``mission_configs/swarm-20.yaml`` at speedup 1 (the agents' rates are wall rates, so
only speedup 1 shows a real UAV's load), to its end. Reported from the run's report (ground
truth): targets reached, the minimum flown separation against d_s, threat samples, digest
agreement; and from ``/proc``, sampled every ``--interval`` s (:mod:`bench.procstat`): each
agent's peak and final resident memory (target <= 90 MB), threads, open descriptors, its CPU over
the whole run and while idle (target <= 2 % of a core; idle = waiting for the launch, holding,
or arrived, with no round running, as defined in :mod:`bench.procstat`). Medians and maxima over
the agents. The machine's load average is printed next to the figures: 20 agents and 20 vehicle
simulators share its cores with whatever else runs.

``python -m bench.scale [--mission M] [--speedup K] [--interval S] [--logs DIR]``
"""

from __future__ import annotations

import argparse
import functools
import math
from pathlib import Path

from bench.procstat import cpu_fraction, idle_windows, summary
from bench.watch import ROOT, Watched, watch_sim

__all__ = ["main", "print_table"]

SWARM20 = ROOT / "mission_configs" / "swarm-20.yaml"
RSS_LIMIT_MB = 90.0
IDLE_CPU_LIMIT = 0.02


def print_table(w: Watched, title: str) -> None:
    """The run's outcome and the per-agent resource table."""
    s = w.report.get("summary", {})
    uavs = w.report.get("uavs", {})
    reached = sum(1 for e in uavs.values() if e.get("reached_target"))
    print(f"\n{title}")
    print(f"ended: {s.get('ended')} after {w.wall_s:.0f} s wall; reached {reached}/{len(uavs)}; "
          f"min flown separation {s.get('min_separation_m')} m (d_s {s.get('safe_distance_m')} m,"
          f" {'ok' if s.get('separation_ok') else 'VIOLATED'}); threat samples "
          f"{s.get('threat_samples')}; epochs {s.get('epochs')}: digests "
          f"{'agree' if s.get('digests_agree') else 'DISAGREE'}")
    if s.get("problems"):
        print("problems: " + "; ".join(s["problems"]))
    print("load average (1/5/15 min) before: {:.2f} {:.2f} {:.2f}, after: {:.2f} {:.2f} {:.2f}"
          .format(*w.load_before, *w.load_after))
    rows: dict[str, list[float]] = {k: [] for k in
                                    ("peak", "end", "threads", "fds", "cpu", "idle", "idle_s")}
    for uav, samples in w.samples.items():
        if len(samples) < 2:
            continue
        rows["peak"].append(max(x.rss_kb for x in samples) / 1024)
        rows["end"].append(samples[-1].rss_kb / 1024)
        rows["threads"].append(max(x.threads for x in samples))
        rows["fds"].append(max(x.fds for x in samples))
        span = samples[-1].wall_s - samples[0].wall_s
        rows["cpu"].append((samples[-1].cpu_s - samples[0].cpu_s) / span if span > 0 else math.nan)
        windows = idle_windows(w.events, uav, functools.partial(w.to_wall, uav), w.end_wall_s)
        frac, covered = cpu_fraction(samples, windows)
        if covered > 0:
            rows["idle"].append(frac)
            rows["idle_s"].append(covered)
    n = len(rows["peak"])
    print(f"\nper agent ({n} agents, /proc sampled; median / max / min over agents)")
    print(f"{'measure':<34} {'median':>8} {'max':>8} {'min':>8} {'target':>10}")

    def line(name: str, values: list[float], fmt: str, target: str = "") -> None:
        med, hi, lo = summary(values)
        print(f"{name:<34} {med:8{fmt}} {hi:8{fmt}} {lo:8{fmt}} {target:>10}")

    line("RSS peak [MB]", rows["peak"], ".1f", f"<= {RSS_LIMIT_MB:.0f}")
    line("RSS at the end [MB]", rows["end"], ".1f")
    line("threads (peak)", rows["threads"], ".0f")
    line("open fds (peak)", rows["fds"], ".0f")
    line("CPU, whole run [% of a core]", [100 * x for x in rows["cpu"]], ".2f")
    line("CPU, idle [% of a core]", [100 * x for x in rows["idle"]], ".2f",
         f"<= {100 * IDLE_CPU_LIMIT:.0f}")
    line("idle time measured [s]", rows["idle_s"], ".0f")
    over = [u for u, xs in w.samples.items()
            if xs and max(x.rss_kb for x in xs) / 1024 > RSS_LIMIT_MB]
    if over:
        print(f"over {RSS_LIMIT_MB:.0f} MB: {', '.join(sorted(over))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=SWARM20)
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--interval", type=float, default=2.0, help="sampling period [s]")
    parser.add_argument("--duration", type=float, default=600.0, help="sim --duration [s]")
    parser.add_argument("--logs", type=Path, default=None, help="keep the sim's logs here")
    args = parser.parse_args()
    w = watch_sim(args.mission, ["--speedup", f"{args.speedup:g}", "--duration",
                                 f"{args.duration:g}", "--start-timeout-s", "180"],
                  args.interval, timeout_s=args.duration + 400, keep_logs=args.logs)
    print_table(w, f"Scale: {args.mission.name}, speedup {args.speedup:g}, one run")


if __name__ == "__main__":
    main()

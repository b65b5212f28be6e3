"""Per-process resource samples of a running ``swarmplan sim`` from ``/proc`` (Linux).

The benchmarks that run a whole swarm (:mod:`bench.scale`, :mod:`bench.soak`) watch its agent
processes from outside, as an operator would: resident memory, threads, open file descriptors
and CPU time, read from ``/proc/<pid>/{status,stat,fd,cmdline}``. The agents are found by their
command line (``-m agent run ... --events <work dir>/...``), so only the run's own processes are
sampled, never another helper's swarm on the same machine.

The parsing and the statistics are pure functions (tested in ``tests/test_bench_procstat.py``);
:func:`agent_processes` and :func:`sample` are the only readers of ``/proc``.

Idle, for the CPU figure: an agent is idle while it waits for the launch, holds at cruise
altitude before the first epoch, or has arrived, and no planning round is running. From its
event log: the windows [own token, ``go``], [``airborne``, first ``epoch`` after it] and
[``target_reached``, end], minus every planning round: from the first to the last own event of
each epoch (``epoch``, ``allocation``, ``plan``, ``mission_accepted``, ``mission_rejected``), and
every ``deviation``, widened by ``busy_margin_s`` either side.
"""

from __future__ import annotations

import itertools
import os
import statistics
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "AgentProcess",
    "ProcSample",
    "agent_processes",
    "cpu_fraction",
    "idle_windows",
    "parse_cmdline",
    "parse_stat_cpu_ticks",
    "parse_status",
    "parse_task_stat",
    "sample",
    "spread",
    "summary",
    "thread_cpu",
    "thread_group",
]

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
_ROUND_EVENTS = frozenset(
    {"epoch", "allocation", "plan", "mission_accepted", "mission_rejected", "deviation"}
)

Window = tuple[float, float]
"""[start, end] on the wall clock [s since the Unix epoch]."""


@dataclass(frozen=True)
class AgentProcess:
    """One agent process of the run, from its command line."""

    pid: int
    uav: str
    events_path: Path
    clock_epoch: float
    """The sim clock's zero [Unix s]: event ``t_s`` = speedup * (wall - clock_epoch)."""
    speedup: float


@dataclass(frozen=True)
class ProcSample:
    """One look at one process."""

    wall_s: float
    rss_kb: int
    threads: int
    fds: int
    cpu_s: float
    """User + system CPU time since the process started [s]."""


def parse_cmdline(pid: int, raw: bytes, marker: str) -> AgentProcess | None:
    """An agent's identity from its NUL-separated command line; None if not one of the run's."""
    argv = [a.decode(errors="replace") for a in raw.split(b"\0") if a]
    if "agent" not in argv or "run" not in argv or not any(marker in a for a in argv):
        return None

    def opt(name: str) -> str | None:
        return argv[argv.index(name) + 1] if name in argv[:-1] else None

    uav, events, epoch = opt("--id"), opt("--events"), opt("--clock-epoch")
    if uav is None or events is None or epoch is None:
        return None
    try:
        return AgentProcess(pid, uav, Path(events), float(epoch), float(opt("--speedup") or 1.0))
    except ValueError:
        return None


def parse_status(text: str) -> tuple[int, int]:
    """(VmRSS [kB], Threads) from ``/proc/<pid>/status``."""
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    return int(fields["VmRSS"].split()[0]), int(fields["Threads"])


def parse_stat_cpu_ticks(text: str) -> int:
    """utime + stime [clock ticks] from ``/proc/<pid>/stat`` (the name may hold spaces)."""
    rest = text[text.rindex(")") + 2:].split()
    return int(rest[11]) + int(rest[12])  # fields 14 and 15, counted after "pid (comm)"


def parse_task_stat(text: str) -> tuple[str, int]:
    """(thread name, utime + stime [clock ticks]) from ``/proc/<pid>/task/<tid>/stat``."""
    return text[text.index("(") + 1:text.rindex(")")], parse_stat_cpu_ticks(text)


_ZENOH_THREADS = ("rx-", "tx-", "net-", "acc-", "app-")
"""Name prefixes of Zenoh's runtime threads (Zenoh 1.x names its tokio pools so)."""


def thread_group(pid: int, tid: int, name: str) -> str:
    """Who a thread of an agent works for: ``main`` (the asyncio loop), ``zenoh``, or ``mavsdk``
    (the native core's threads and the executor that MAVSDK's asyncio API calls into)."""
    if tid == pid:
        return "main"
    return "zenoh" if name.startswith(_ZENOH_THREADS) else "mavsdk"


def thread_cpu(pid: int, proc: Path = Path("/proc")) -> dict[str, float]:
    """CPU time [s] of ``pid`` per :func:`thread_group`, summed over its live threads."""
    out: dict[str, float] = {}
    try:
        tids = os.listdir(proc / str(pid) / "task")
    except OSError:
        return out
    for tid in tids:
        try:
            name, ticks = parse_task_stat((proc / str(pid) / "task" / tid / "stat").read_text())
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended meanwhile
        group = thread_group(pid, int(tid), name)
        out[group] = out.get(group, 0.0) + ticks / _CLK_TCK
    return out


def agent_processes(marker: str, proc: Path = Path("/proc")) -> list[AgentProcess]:
    """The run's live agent processes (``marker``: a path only this run's command lines hold)."""
    out: list[AgentProcess] = []
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            raw = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        found = parse_cmdline(int(entry.name), raw, marker)
        if found is not None:
            out.append(found)
    return out


def sample(pid: int, wall_s: float, proc: Path = Path("/proc")) -> ProcSample | None:
    """One sample of ``pid``; None if it is gone (or a zombie without memory)."""
    base = proc / str(pid)
    try:
        rss_kb, threads = parse_status((base / "status").read_text())
        ticks = parse_stat_cpu_ticks((base / "stat").read_text())
        fds = len(os.listdir(base / "fd"))
    except (OSError, KeyError, ValueError, IndexError):
        return None
    return ProcSample(wall_s, rss_kb, threads, fds, ticks / _CLK_TCK)


# ----------------------------------------------------------------------------- statistics


def idle_windows(
    events: Sequence[Mapping[str, Any]],
    uav: str,
    to_wall: Callable[[float], float],
    end_wall_s: float,
    busy_margin_s: float = 1.0,
) -> list[Window]:
    """Wall-clock windows in which ``uav``'s agent was idle (module docs), from its own events.

    ``to_wall(t_s)`` maps an event's sim-clock time to wall seconds.
    """
    own = sorted((e for e in events if e.get("observer") == uav), key=lambda e: float(e["t_s"]))
    t = [(str(e["kind"]), float(to_wall(float(e["t_s"]))), e) for e in own]
    quiet: list[Window] = []
    token = next((w for k, w, e in t if k == "member_joined" and e.get("uav") == uav), None)
    go = next((w for k, w, _ in t if k == "go"), None)
    if token is not None and go is not None:
        quiet.append((token, go))
    for k, w, _ in t:
        if k == "airborne":
            first_epoch = next((w2 for k2, w2, _ in t if k2 == "epoch" and w2 >= w), end_wall_s)
            quiet.append((w, first_epoch))
    reached = [w for k, w, _ in t if k == "target_reached"]
    if reached:
        quiet.append((reached[-1], end_wall_s))
    rounds: dict[object, list[float]] = {}
    for k, w, e in t:
        if k in _ROUND_EVENTS:
            rounds.setdefault(e.get("epoch", ("alone", w)), []).append(w)
    busy = [(min(ws) - busy_margin_s, max(ws) + busy_margin_s) for ws in rounds.values()]
    return _subtract(quiet, busy)


def _subtract(windows: Iterable[Window], holes: Sequence[Window]) -> list[Window]:
    out: list[Window] = []
    for start, end in windows:
        pieces = [(start, end)]
        for h0, h1 in holes:
            cut = ((a, min(b, h0)) for a, b in pieces), ((max(a, h1), b) for a, b in pieces)
            pieces = [p for side in cut for p in side if p[1] > p[0]]
        out += pieces
    return out


def cpu_fraction(samples: Sequence[ProcSample], windows: Sequence[Window]) -> tuple[float, float]:
    """(CPU time / wall time, wall time covered [s]) over consecutive sample pairs that lie
    wholly inside one window; (nan, 0) when no pair does."""
    cpu = wall = 0.0
    for a, b in itertools.pairwise(samples):
        if any(w0 <= a.wall_s and b.wall_s <= w1 for w0, w1 in windows):
            cpu += b.cpu_s - a.cpu_s
            wall += b.wall_s - a.wall_s
    return (cpu / wall if wall > 0 else float("nan")), wall


def spread(values: Sequence[float]) -> float:
    """(max - min) / median: how far a series strays from its typical value (0 if flat)."""
    if not values:
        return float("nan")
    med = statistics.median(values)
    return (max(values) - min(values)) / med if med else float("nan")


def summary(values: Sequence[float]) -> tuple[float, float, float]:
    """(median, max, min) of a non-empty series; nans when empty."""
    if not values:
        return (float("nan"),) * 3
    return statistics.median(values), max(values), min(values)

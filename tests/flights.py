"""Whole-swarm ``swarmplan sim`` flights for the end-to-end tests, two at a time.

A flight is mostly waiting (the vehicles fly in sim time; the agents plan in short bursts), so
two of them share this 2-core machine without slowing each other much: a module registers its
flights, the first test that asks for one starts them all in the background (at most
``SWARMPLAN_PARALLEL_FLIGHTS``, default 2, at once), and each test takes its own result. A test
that is rerun (``pytest.mark.flaky``) flies again on its own, so a rerun is never a replay.

A rerun never hides a safety failure: every flight, first or rerun, is judged on its ground
truth as it lands (:func:`check_safety`), and a flight that came within d_s or entered a threat
raises :class:`SafetyViolation`, which :data:`RERUN_UNLESS_UNSAFE` does not rerun.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent

__all__ = [
    "RERUN_UNLESS_UNSAFE",
    "Flight",
    "FlightResult",
    "Flights",
    "SafetyViolation",
    "check_safety",
    "module_flights",
    "run_sim",
]


class SafetyViolation(AssertionError):
    """A flight broke d_s or entered a threat on its ground truth: never rerun, always a fail."""


RERUN_UNLESS_UNSAFE = pytest.mark.flaky(reruns=1, rerun_except=[SafetyViolation])
"""One rerun for a whole-swarm flight on a shared 2-core machine (a UAV late to its target),
never for a :class:`SafetyViolation`."""


def check_safety(report: dict[str, Any], where: str) -> None:
    """Raise :class:`SafetyViolation` when the report's ground truth broke d_s (ghosts
    included) or entered a threat."""
    s = report["summary"]
    if s["min_separation_m"] is not None and s["min_separation_m"] < s["safe_distance_m"]:
        raise SafetyViolation(
            f"{where}: flown separation {s['min_separation_m']} m < d_s {s['safe_distance_m']} m "
            f"({s.get('min_separation_uavs')} at t = {s.get('min_separation_t_s')} s)")
    if s["threat_samples"]:
        raise SafetyViolation(f"{where}: {s['threat_samples']} track samples inside a threat")


@dataclass(frozen=True)
class Flight:
    """One sim run: a mission and the extra command-line arguments (faults, speedup...)."""

    mission: Path
    args: tuple[str, ...] = ()
    speedup: float = 5.0
    duration_s: float = 120.0
    safe: bool = True
    """Whether the flight must keep d_s and stay out of the threats (:func:`check_safety`)."""


@dataclass(frozen=True)
class FlightResult:
    code: int
    report: dict[str, Any]
    output: str
    folder: Path


def run_sim(flight: Flight, folder: Path) -> FlightResult:
    """Fly ``flight`` with its report, ground-truth track and logs under ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    report = folder / "report.json"
    track = folder / "track.csv"
    argv = [
        sys.executable, "-m", "agent", "sim", str(flight.mission),
        "--speedup", str(flight.speedup), "--duration", str(flight.duration_s), "--quiet",
        "--report", str(report), "--track", str(track), "--logs", str(folder / "logs"),
        *flight.args,
    ]  # fmt: skip
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)
    output = proc.stdout + proc.stderr
    assert report.exists(), output
    rows = track.read_text().splitlines()
    assert rows[0] == "t_s,uav,lat,lon,alt_m" and len(rows) > 100, output
    result = FlightResult(proc.returncode, json.loads(report.read_text()), output, folder)
    if flight.safe:
        check_safety(result.report, f"{folder.name} ({' '.join(flight.args)})")
    return result


class Flights:
    """The registered flights of one test module, flown in the background on first use."""

    def __init__(self, flights: Mapping[str, Flight], folder: Path) -> None:
        self._flights = dict(flights)
        self._folder = folder
        self._lock = threading.Lock()
        self._futures: dict[str, Future[FlightResult]] = {}
        self._pool: ThreadPoolExecutor | None = None
        self._taken: set[str] = set()
        self._reruns = 0

    def start(self, names: Sequence[str] | None = None) -> None:
        """Start the given flights (all by default) unless they already started."""
        with self._lock:
            if self._pool is None:
                workers = max(1, int(os.environ.get("SWARMPLAN_PARALLEL_FLIGHTS", "2")))
                self._pool = ThreadPoolExecutor(workers, thread_name_prefix="flight")
            for name in names if names is not None else list(self._flights):
                if name not in self._futures:
                    self._futures[name] = self._pool.submit(
                        run_sim, self._flights[name], self._folder / name
                    )

    def take(self, name: str) -> FlightResult:
        """The background result of ``name`` the first time; a fresh flight on a rerun."""
        self.start([name])
        with self._lock:
            first = name not in self._taken
            self._taken.add(name)
            future = self._futures[name]
            self._reruns += not first
            attempt = self._reruns
        if first:
            return future.result(timeout=600)
        return run_sim(self._flights[name], self._folder / f"{name}-rerun{attempt}")

    def close(self) -> None:
        """Wait for flights still running (a test that was deselected), then stop the pool."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def module_flights(
    request: pytest.FixtureRequest, folder: Path, flights: Mapping[str, Flight]
) -> Iterator[Flights]:
    """A module fixture's body: ``flights`` is keyed by test function name; only the flights of
    the selected tests are flown."""
    selected = [
        item.originalname
        for item in request.session.items
        if isinstance(item, pytest.Function) and item.module is request.module
        and item.originalname in flights
    ]  # fmt: skip
    pool = Flights({name: flights[name] for name in selected}, folder)
    pool.start()
    try:
        yield pool
    finally:
        pool.close()

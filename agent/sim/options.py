"""What one ``swarmplan sim`` run is asked to do, and what it hands back."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.sim.faults import Fault

__all__ = ["SimOptions", "SimOutcome"]


@dataclass(frozen=True)
class SimOptions:
    """One sim run, as the command line asked for it."""

    mission_path: Path
    speedup: float = 1.0
    duration_s: float = 300.0
    """Wall-clock limit of the flight, counted from the go [s]."""
    faults: tuple[Fault, ...] = ()
    """Checked and ordered by :func:`agent.sim.faults.build_schedule`."""
    report: Path | None = None
    track: Path | None = None
    png: Path | None = None
    quiet: bool = False
    logs: Path | None = None
    """Keep logs, events and tracks here; default a temporary directory kept only on failure."""
    start_timeout_s: float = 60.0
    """Wall-clock limit for every agent to see every other [s]."""
    python: str = sys.executable
    wind: tuple[float, float] | None = None
    """``--wind``: a steady wind on every simulated vehicle, (speed [m/s], the heading it blows
    towards [deg, clockwise from north])."""
    px4: Path | None = None
    """A PX4 ``px4_sitl_default`` build folder: fly real PX4 SIH instances instead of the
    project's vehicle simulator (:mod:`agent.sim.px4`)."""
    watch_port: int | None = None
    """Serve the live view (``swarmplan watch``) on this loopback port (``--watch``)."""
    clock_skew_s: tuple[tuple[str, float], ...] = ()
    """(uav, seconds) added to that agent's wall clock: shows that plans never compare clocks
    across agents. Its events' t_s are skewed by as much (sped up)."""


@dataclass(frozen=True)
class SimOutcome:
    """What ``run_sim`` hands back to the command line."""

    exit_code: int
    report: dict[str, Any]
    work_dir: Path

"""``swarmplan validate MISSION.yaml``: check a mission, print ``ok`` or every error.

Exit code 0 when the mission is sound, 2 when it is not (CONTRACTS.md). A sound mission that
flies too close to the vehicle's top speed is warned (:mod:`agent.mission.headroom`).
"""

from __future__ import annotations

import argparse
import sys

from agent.mission.config import Mission, MissionError, load_mission
from agent.mission.headroom import headroom_warning

__all__ = ["add_arguments", "run", "summary"]

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the sub-command's arguments."""
    parser.add_argument("mission", metavar="MISSION.yaml", help="the mission file to check")


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def summary(mission: Mission) -> str:
    """One line an operator can read at a glance."""
    scene = mission.scene
    generated = " (generated)" if mission.channels_generated else ""
    return (f"{mission.name}: {_count(len(mission.fleet), 'UAV')}, "
            f"{_count(len(scene.threats), 'threat')}, "
            f"{_count(len(scene.channels), 'channel')}{generated}, "
            f"{_count(len(mission.target_slots), 'target slot')}, "
            f"d_s {scene.safe_distance_m:g} m, cruise {scene.cruise_altitude_m:g} m at "
            f"{scene.speed_m_s:g} m/s")


def run(args: argparse.Namespace) -> int:
    """Validate ``args.mission``; print the outcome."""
    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        count = _count(len(exc.errors), "error")
        print(f"{args.mission}: {count}", file=sys.stderr)
        for line in exc.errors:
            print(f"  {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("ok")
    print(summary(mission))
    warning = headroom_warning(mission)
    if warning is not None:
        print(f"warning: {warning}")
    return EXIT_OK

"""``swarmplan go``: the operator's go for a waiting swarm, published over Zenoh."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

from agent.mission.config import MissionError, load_mission
from agent.swarm.bus import Bus, BusConfig, BusError
from agent.swarm.go import publish_go

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", type=Path, metavar="MISSION.yaml",
                   help="the swarm's mission (its name is the Zenoh namespace)")
    p.add_argument("--zenoh", type=Path, default=None, metavar="CONF.json5",
                   help="Zenoh JSON5 config file")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="agent or router endpoint to connect to (repeatable)")
    p.add_argument("--repeat-s", type=float, default=2.0, metavar="S",
                   help="keep repeating the go this long, so late joiners hear it [s]")


async def send_go(mission_name: str, bus_config: BusConfig, repeat_s: float) -> None:
    """Open a session and publish the go for ``repeat_s`` (:func:`agent.swarm.go.publish_go`)."""
    async with Bus.open(bus_config) as bus:
        await publish_go(bus, mission_name, repeat_s=repeat_s)


def run(args: argparse.Namespace) -> int:
    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        print(f"swarmplan go: {args.mission}:", file=sys.stderr)
        for line in exc.errors:
            print(f"  {line}", file=sys.stderr)
        return 2
    config = BusConfig(connect=tuple(args.connect), config_file=args.zenoh,
                       multicast_scouting=None if args.zenoh else not args.connect)
    try:
        asyncio.run(send_go(mission.name, config, args.repeat_s))
    except BusError as exc:
        print(f"swarmplan go: {exc}", file=sys.stderr)
        return 1
    print(f"go sent to {mission.name}")
    return 0

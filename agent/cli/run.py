"""``swarmplan run``: the onboard agent, as the systemd unit (or ``sim``) starts it."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
from pathlib import Path

from agent.errors import ConnectFailed, VehicleError
from agent.mission.config import MissionError
from agent.mission.load import load_mission_isolated
from agent.runtime.clock import MissionClock
from agent.swarm.bus import BusConfig, BusError
from agent.swarm.keys import InvalidIdError

__all__ = ["add_arguments", "run"]

log = logging.getLogger("agent.cli.main")

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mission", required=True, type=Path, metavar="MISSION.yaml",
                   help="the mission, the same file on every UAV")
    p.add_argument("--id", required=True, dest="uav_id", help="this UAV's id (e.g. uav1)")
    p.add_argument("--vehicle", required=True, metavar="URL",
                   help="MAVSDK connection URL of the autopilot, e.g. udpin://0.0.0.0:14540 "
                        "or serial:///dev/ttyACM0:921600")
    p.add_argument("--zenoh", type=Path, default=None, metavar="CONF.json5",
                   help="Zenoh JSON5 config file")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh peer or router to connect to (repeatable)")
    p.add_argument("--multicast", action="store_true", help="enable Zenoh multicast scouting")
    p.add_argument("--events", type=Path, default=None, metavar="F.jsonl",
                   help="append events as JSON lines here")
    p.add_argument("--clock-epoch", type=float, default=0.0, metavar="UNIX_S",
                   help="t = 0 of the mission clock (sim shares it with the vehicles)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="K",
                   help="mission seconds per wall second (sim only)")
    p.add_argument("--clock-skew-s", type=float, default=0.0, help=argparse.SUPPRESS)
    p.add_argument("--log-level", default="INFO", type=str.upper, choices=LOG_LEVELS,
                   metavar="LEVEL",
                   help=f"log to stderr from this level on: {', '.join(LOG_LEVELS)} "
                        "(any case; default INFO)")


async def _main(args: argparse.Namespace) -> int:
    from agent.runtime.agent import Agent, AgentOptions

    mission = load_mission_isolated(args.mission)  # keeps pydantic out of this process
    bus = BusConfig(
        listen=tuple(args.listen), connect=tuple(args.connect), config_file=args.zenoh,
        multicast_scouting=True if args.multicast else (None if args.zenoh else False),
        lease_s=mission.agent.lease_s,
    )
    clock = MissionClock(args.clock_epoch, args.speedup, args.clock_skew_s)
    agent = Agent(mission, AgentOptions(args.uav_id, args.vehicle, bus, clock, args.events))
    task = asyncio.current_task()
    assert task is not None
    loop = asyncio.get_running_loop()
    stopping = False

    def stop() -> None:
        nonlocal stopping
        if not stopping:
            stopping = True
            log.info("%s: stopping", args.uav_id)
            task.cancel()

    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop)
    try:
        await agent.run()
    except asyncio.CancelledError:
        if not stopping:
            raise
    return 0


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        with contextlib.suppress(KeyboardInterrupt):
            return asyncio.run(_main(args))
        return 0
    except MissionError as exc:
        print(f"swarmplan run: {args.mission}:", file=sys.stderr)
        for line in exc.errors:
            print(f"  {line}", file=sys.stderr)
        return 2
    except InvalidIdError as exc:
        print(f"swarmplan run: --id {args.uav_id}: {exc}", file=sys.stderr)
        return 2
    except ConnectFailed as exc:
        print(f"swarmplan run: --vehicle {args.vehicle}: {exc}", file=sys.stderr)
        return 2
    except (BusError, VehicleError) as exc:
        print(f"swarmplan run: {exc}", file=sys.stderr)
        return 1

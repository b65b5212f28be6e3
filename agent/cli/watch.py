"""``swarmplan watch MISSION.yaml [--zenoh CONF.json5] [--host H] [--port P]``: the live view.

A separate, read-only process (:mod:`agent.watch`): it subscribes to the mission's keys as an
observer and serves a page at ``http://HOST:PORT/``, a snapshot at ``/api/state`` and a push
stream at ``/api/stream``. Exit codes: 0 after SIGINT/SIGTERM, 2 bad input, 1 anything else
(the address is taken, the bus cannot be opened).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", type=Path, metavar="MISSION.yaml",
                   help="mission YAML (its name is the Zenoh namespace)")
    p.add_argument("--zenoh", type=Path, default=None, metavar="CONF.json5",
                   help="Zenoh JSON5 config file (with access control: an observer's, from "
                        "`swarmplan certs --observers`)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="agent or router endpoint to connect to (repeatable; without it and "
                        "without --zenoh: multicast scouting)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve the page on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any)")
    p.add_argument("--rate-hz", type=float, default=8.0,
                   help="snapshots a second pushed on /api/stream (default 8)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="mission seconds per wall second, as the swarm's (sim --speedup; "
                        "default 1): plan clocks run that fast")
    p.add_argument("--clock-epoch", type=float, default=0.0, metavar="UNIX_S",
                   help="wall instant of t_s = 0 in the JSON (sim's shared clock; default 0)")


def run(args: argparse.Namespace) -> int:
    from agent.errors import BusError, MissionError, WatchError
    from agent.mission.config import load_mission
    from agent.swarm.bus import BusConfig

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if not 0 <= args.port <= 65535:
        print(f"swarmplan watch: --port {args.port}: must be 0..65535", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in ("rate_hz", "speedup"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            print(f"swarmplan watch: --{name.replace('_', '-')} {value:g}: must be a number > 0",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        print(f"swarmplan watch: {args.mission}:", file=sys.stderr)
        for line in exc.errors:
            print(f"  {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        from agent.watch.service import WatchOptions, serve
    except ImportError as exc:  # the `watch` extra (aiohttp) is not installed
        print(f"swarmplan watch: {exc}; install the watch extra: pip install 'swarmplan[watch]'",
              file=sys.stderr)
        return EXIT_FAILURE
    from agent.watch.observer import OBSERVER_LEASE_S

    bus = BusConfig(connect=tuple(args.connect), config_file=args.zenoh,
                    multicast_scouting=None if args.zenoh else not args.connect,
                    lease_s=OBSERVER_LEASE_S)
    opts = WatchOptions(host=args.host, port=args.port, rate_hz=args.rate_hz,
                        speedup=args.speedup, clock_epoch_unix_s=args.clock_epoch)

    def ready(url: str) -> None:
        print(f"swarmplan watch: {mission.name} at {url} (read-only; Ctrl-C stops)", flush=True)

    try:
        asyncio.run(serve(mission, bus, opts, ready))
    except (WatchError, BusError) as exc:
        print(f"swarmplan watch: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        pass
    return EXIT_OK

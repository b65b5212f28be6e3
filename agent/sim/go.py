"""``python -m agent.sim.go MISSION_NAME --connect EP...``: the go of ``sim``, over the bus.

``sim`` prefers the operator's own ``swarmplan go`` (``agent.cli.go``); where that is not
installed it runs this instead: open a Zenoh session through :mod:`agent.swarm.bus` connected to
every agent, publish the :class:`agent.swarm.messages.Go` on ``keys.go(mission)`` a few times (it is
idempotent, and the first put may leave before the links are up), close the session. It runs as
its own supervised process, so that ``sim`` itself never holds a Zenoh session.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["main", "publish_go"]


async def publish_go(
    mission: str, endpoints: Sequence[str], repeats: int = 5, interval_s: float = 0.2
) -> None:
    """Publish the go for ``mission`` ``repeats`` times, ``interval_s`` apart [s]."""
    # imported by name: the bus is built in parallel, and sim must load without it
    bus_mod: Any = importlib.import_module("agent.swarm.bus")
    keys: Any = importlib.import_module("agent.swarm.keys")
    messages: Any = importlib.import_module("agent.swarm.messages")
    payload = messages.encode(messages.Go(mission=mission, issued_by="sim"))
    config = bus_mod.BusConfig(connect=tuple(endpoints))
    async with bus_mod.Bus.open(config) as bus:
        for _ in range(repeats):
            await asyncio.sleep(interval_s)
            bus.publish(keys.go(mission), payload)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agent.sim.go", description=__doc__)
    parser.add_argument("mission", help="the mission's name (its Zenoh namespace)")
    parser.add_argument("--connect", action="append", default=[], metavar="EP")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    asyncio.run(publish_go(args.mission, args.connect, args.repeats))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m agent.sim.hostile MISSION UAV --epoch E --other ID --connect EP...``: a rogue peer.

``sim --hostile UAV@T`` runs this at T: a raw Zenoh session (through :mod:`agent.swarm.bus`, like
:mod:`agent.swarm.go`) joins the swarm and publishes, under ``UAV``'s own keys, a burst of
messages that every agent must drop and count, none of which may change a plan:

* stale-epoch: an announcement, a digest and a plan commit for epoch ``E - 1`` with ``UAV`` as
  sender (the swarm is on ``E``);
* forged: a commit, a digest and an announcement of epoch ``E + 1`` that name ``--other`` as
  their sender while they travel on ``UAV``'s keys (sender does not match the key);
* malformed: bytes that are not JSON, a wrong schema version, a message with missing fields, a
  State with a position out of range, and a commit with a physically impossible speed.

The burst is sent :data:`REPEATS` times (the first puts may leave before every route is up);
the kinds are listed in :data:`EXPECTED_DROPS` (reason -> what was sent), which tests use.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from collections.abc import Sequence

from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.keys import Topic
from agent.swarm.messages import (
    AllocationDigest,
    EpochAnnounce,
    MemberSnapshot,
    PlanCommit,
    State,
    Status,
    encode,
)

__all__ = ["EXPECTED_DROPS", "REPEATS", "hostile_burst", "main"]

REPEATS = 3
INTERVAL_S = 0.3
CONNECT_WAIT_S = 5.0
EXPECTED_DROPS: dict[str, str] = {
    "stale_epoch": "announcement, digest and commit of epoch E - 1",
    "sender_mismatch": "commit, digest and announcement naming another sender",
    "not_json": "bytes that are not JSON",
    "bad_version": "schema version 99",
    "bad_field": "a commit with missing fields",
    "out_of_range": "a State 1e9 m from the origin",
    "impossible_trajectory": "a commit at 500 m/s",
}
"""The drop reasons every agent must count after a burst (``dropped`` events)."""


def hostile_burst(mission: str, uav: str, epoch: int, other: str) -> list[tuple[str, bytes]]:
    """The (key, payload) pairs of one burst; see the module docstring."""

    def key(topic: Topic) -> str:
        return keys.uav_key(mission, topic, uav)

    stale = max(1, epoch - 1)
    wps = ((0.0, 0.0, 30.0), (1400.0, 0.0, 30.0))
    members = tuple(sorted((uav, other), key=keys.id_order_key))
    snap = tuple(MemberSnapshot(m, (0.0, 40.0 * i, 30.0)) for i, m in enumerate(members))
    digest = "f" * 64
    state = State(uav, "rogue0001", (1e9, 0.0, 30.0), None, (0.0, 0.0, 0.0), 1.0,
                  Status.FLYING, epoch, "", True)
    return [
        (key(Topic.EPOCH), encode(EpochAnnounce(stale, uav, members, snap, 7, 1.0))),
        (key(Topic.ALLOC), encode(AllocationDigest(stale, uav, digest))),
        (key(Topic.PLAN), encode(PlanCommit(stale, uav, 99, 0, "top", wps, 10.0, 0.0))),
        (key(Topic.PLAN), encode(PlanCommit(epoch, other, 99, 0, "top", wps, 10.0, 0.0))),
        (key(Topic.ALLOC), encode(AllocationDigest(epoch, other, digest))),
        (key(Topic.EPOCH), encode(EpochAnnounce(epoch + 1, other, members, snap, 7, 1.0))),
        (key(Topic.STATE), b"\x00\xffnot json at all{"),
        (key(Topic.STATE), b'{"v": 99, "type": "state"}'),
        (key(Topic.PLAN), b'{"v": 1, "type": "plan", "uav": "' + uav.encode() + b'"}'),
        (key(Topic.STATE), encode(state)),
        (key(Topic.PLAN), encode(PlanCommit(epoch, uav, 98, 0, "top", wps, 500.0, 0.0))),
    ]


async def _run(mission: str, uav: str, epoch: int, other: str, endpoints: Sequence[str]) -> int:
    burst = hostile_burst(mission, uav, epoch, other)
    async with Bus.open(BusConfig(connect=tuple(endpoints))) as bus:
        deadline = time.monotonic() + CONNECT_WAIT_S
        while len(bus.peers()) < len(endpoints) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        await asyncio.sleep(INTERVAL_S)  # let the agents' subscriptions reach this session
        for _ in range(REPEATS):
            for k, payload in burst:
                bus.publish(k, payload)
            await asyncio.sleep(INTERVAL_S)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agent.sim.hostile", description=__doc__)
    parser.add_argument("mission", help="the mission's name (its Zenoh namespace)")
    parser.add_argument("uav", help="whose keys the rogue speaks on")
    parser.add_argument("--epoch", type=int, required=True, help="the swarm's current epoch")
    parser.add_argument("--other", required=True, help="the sender forged messages name")
    parser.add_argument("--connect", action="append", default=[], metavar="EP")
    args = parser.parse_args(argv)
    return asyncio.run(_run(args.mission, args.uav, args.epoch, args.other, args.connect))


if __name__ == "__main__":
    sys.exit(main())

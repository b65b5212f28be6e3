"""The operator's go for a swarm that waits on the ground: the one place that publishes it.

``swarmplan go`` (and so ``sim``, which runs it) and the tests call :func:`publish_go`. Zenoh
pub/sub keeps no history and a put made before the route to a peer exists is lost, so the go
is repeated for a while (agents act on the first one only), optionally after waiting until at
least one agent's token is visible.
"""

from __future__ import annotations

import asyncio

from agent.swarm import keys
from agent.swarm.bus import Bus
from agent.swarm.messages import Go, encode

__all__ = ["publish_go"]


async def publish_go(
    bus: Bus,
    mission: str,
    *,
    issued_by: str = "operator",
    repeat_s: float = 2.0,
    period_s: float = 0.25,
    wait_for_agents_s: float = 0.0,
) -> list[str]:
    """Publish ``mission``'s go every ``period_s`` for ``repeat_s`` (at least once) [s].

    With ``wait_for_agents_s`` > 0, first wait until an agent's token is visible (TimeoutError
    if none appears in that time). Returns the agents' token keys seen then (empty without the
    wait).
    """
    alive: list[str] = []
    if wait_for_agents_s > 0.0:
        async with asyncio.timeout(wait_for_agents_s):
            while not (alive := await bus.alive_keys(keys.alive_all(mission), timeout_s=0.5)):
                await asyncio.sleep(period_s)
    payload = encode(Go(mission, issued_by=issued_by))
    key = keys.go(mission)
    loop = asyncio.get_running_loop()
    end_s = loop.time() + repeat_s
    while True:
        bus.publish(key, payload)
        if loop.time() >= end_s:
            break
        await asyncio.sleep(period_s)
    return sorted(alive)

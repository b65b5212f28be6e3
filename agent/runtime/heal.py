"""Healing a half-open swarm link: reopen the Zenoh session when the mesh works one way only.

A token without traffic is a transport that Zenoh left half-open (seen after a peer was frozen
for longer than the lease, see :meth:`agent.swarm.bus.Bus.reopen`): that peer and this agent
cannot hear each other, and neither would notice, since no lease or token reports it.
"""

from __future__ import annotations

import asyncio
import logging
import math

from agent.runtime.link import IDLE_STATE_PERIOD_S, SwarmLink
from agent.swarm.bus import BusError
from agent.swarm.membership import unseen_announcers
from agent.swarm.messages import IDLE

__all__ = ["heal", "silent_peers"]

log = logging.getLogger("agent.runtime.heal")

_HEAL_COOLDOWN_S = 10.0
"""Shortest time between two reopenings of the Zenoh session [s, protocol clock]."""


def silent_peers(link: SwarmLink, since_s: float, idle_since_s: float) -> list[str]:
    """Peers with a live token but no State since ``since_s`` (or since they joined);
    ``idle_since_s`` for a peer whose last State said it is idle (it publishes less)."""
    silent = []
    for uav in link.membership.live - {link.me}:
        if link.duplicated(uav):
            continue  # heard, but its States are not taken: whose would they be?
        peer = link.peers.get(uav)
        heard_s = max(peer.received_s if peer is not None else -math.inf,
                      link.joined_s.get(uav, -math.inf))
        idle = peer is not None and peer.state.status in IDLE
        if heard_s < (idle_since_s if idle else since_s):
            silent.append(uav)
    return sorted(silent)

async def heal(link: SwarmLink) -> None:
    """Reopen the Zenoh session when a peer's token is live but its State stopped coming,
    when peers follow the epochs of an announcer whose token this agent does not see,
    when this agent hears State from a UAV without a token, or when announcements keep
    leaving this UAV out: each is a link that works one way only, or not at all.

    A token without traffic is a transport that Zenoh left half-open (seen after a peer was
    frozen for longer than the lease, see :meth:`agent.swarm.bus.Bus.reopen`): that peer
    and this agent cannot hear each other, and neither would notice. A live agent
    publishes State at ``state_rate_hz``; silence for ``3 lease + 5 periods`` is not load
    (for an idle peer, which publishes every ``IDLE_STATE_PERIOD_S``: 3 lease + 2 such
    periods). The check restarts its clock after this process itself stalled (SIGSTOP),
    since then every peer looks silent until its next State arrives.
    """
    silent_s = 3 * link.lease_s + 5 * link.state_period_s
    idle_silent_s = max(silent_s, 3 * link.lease_s + 2 * IDLE_STATE_PERIOD_S)
    period_s = 0.5
    last_check = baseline = last_heal = link.clock()
    unseen_since: dict[str, float] = {}
    while True:
        await asyncio.sleep(period_s)
        now = link.clock()
        if now - last_check > 2 * period_s + 0.5:
            baseline = now  # this process was stalled: give the peers time to be heard
        last_check = now
        silent = silent_peers(link, now - silent_s, now - idle_silent_s)
        # The other way round: peers follow an announcer whose token is not seen here.
        live = link.membership.live
        fresh = [(u, p.state.epoch_announcer) for u, p in link.peers.items()
                 if now - p.received_s <= silent_s]
        unseen = unseen_announcers(fresh, live, link.me)
        # ... or this agent hears a UAV whose token it does not see.
        unseen |= {u for u, _ in fresh if u not in live and not link.duplicated(u)}
        unseen_since = {u: unseen_since.get(u, now) for u in unseen}
        unseen = {u for u, t in unseen_since.items() if now - t >= silent_s}
        # ... or announcers keep leaving this UAV out (they do not see its token).
        if link.ready and link.excluded_s is not None \
                and now - link.excluded_s >= silent_s and not link.duplicated(link.me):
            unseen.add(link.me)
        if not (silent or unseen) or now - last_heal < _HEAL_COOLDOWN_S \
                or now - baseline < silent_s:
            continue
        last_heal = now
        log.warning("%s: no State from %s, peers follow unseen %s, for %.1f s: "
                    "reopening Zenoh", link.me, ", ".join(silent) or "-",
                    ", ".join(sorted(unseen)) or "-", silent_s)
        link.emit("bus_reopened", silent=silent, unseen=sorted(unseen))
        unseen_since.clear()
        link.excluded_s = None
        try:
            await link.bus.reopen()
            await link.membership.resync()
        except BusError as exc:
            log.error("%s: %s", link.me, exc)
        baseline = link.clock()

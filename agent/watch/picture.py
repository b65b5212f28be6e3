"""The live picture at one instant: the JSON of ``GET /api/state`` (pure).

Built from :class:`agent.watch.model.WatchModel` alone. The shape is public (README, "The
live view"); keys are only ever added. Per UAV:

* ``position_enu``, ``velocity_enu``: from its latest State, as it said them; ``age_s`` how
  long ago that State arrived [wall s];
* ``state``: one of :data:`STATES` (``lost`` once its liveliness token went, or its agent said
  it is stopping), ``status`` the State's own word;
* ``plan``: its latest commit (waypoints, speed, ``depart_s`` on its epoch's plan clock) and
  ``plan_t_s``, that clock now (null when unknown);
* ``planned_enu``: where the plan puts it now; ``deviation_m``: how far (horizontally, as the
  agent judges its own deviation) its last State was from where the plan put it when the
  State was drained (null while it is not under way on the plan). That includes the State's
  wait in the ring, up to one frame period (0.125 s of wall time at 8 Hz): 1.25 m at 10 m/s,
  6 m in a ``sim --speedup 5``;
* ``ghost_enu``: for a lost UAV, where its plan puts it now (its autopilot flies on with its
  last mission); its last reported position when no plan clock is known.

And for the swarm: the closest pair against d_s (live positions, ghosts for lost UAVs), each
recent round's announcer, members and digest agreement, the event list, the drop counts.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Final, Literal

import numpy as np

from agent.swarm import keys
from agent.swarm.messages import Status
from agent.watch.model import Round, UavRecord, WatchModel

__all__ = ["SCHEMA", "STATES", "Clock", "agreement", "closest_pair", "digest_groups",
           "display_state",
           "picture", "uav_picture"]

SCHEMA: Final = 1
"""Version of this JSON; raised only if a key ever changes meaning."""
STATES: Final = ("waiting", "climbing", "flying", "holding", "arrived", "lost")
"""What the page shows a UAV doing."""
_OF_STATUS: Final[dict[Status, str]] = {
    Status.STARTING: "waiting", Status.WAITING: "waiting",
    Status.TAKING_OFF: "climbing", Status.JOINING: "climbing",
    Status.FLYING: "flying", Status.HOLDING: "holding",
    Status.ARRIVED: "arrived", Status.LANDED: "arrived",
    Status.FAILED: "lost", Status.STOPPING: "lost",
}
ROUNDS_SHOWN: Final = 6
EVENTS_SHOWN: Final = 30
"""The newest events in each snapshot (the page keeps what it has shown, by ``seq``)."""
Vec = list[float]
Agreement = Literal["agreed", "pending", "mismatch"]


class Clock:
    """The mission clock of ``t_s`` in the JSON: ``speedup * (wall - epoch_unix_s)``, the
    clock of ``sim``'s ground truth and events (``--clock-epoch``)."""

    def __init__(self, epoch_unix_s: float = 0.0, speedup: float = 1.0) -> None:
        self.epoch_unix_s = epoch_unix_s
        self.speedup = speedup

    def t_s(self, wall_s: float) -> float:
        return self.speedup * (wall_s - self.epoch_unix_s)


def display_state(rec: UavRecord) -> str:
    """One of :data:`STATES` for ``rec``."""
    if rec.lost_at_s is not None and not rec.live:
        return "lost"
    if rec.state is None:
        return "waiting"
    return _OF_STATUS.get(rec.state.status, "waiting")


def _vec(v: Iterable[float], nd: int = 2) -> Vec:
    return [round(float(x), nd) for x in v]


def _entry(model: WatchModel, rec: UavRecord, state: str) -> dict[str, Any]:
    """The parts of a UAV's entry that change only with its record (and its channel)."""
    st = rec.state
    out: dict[str, Any] = {
        "id": rec.uav,
        "state": state,
        "status": st.status.value if st is not None else None,
        "live": rec.live,
        "position_enu": _vec(st.position_enu) if st is not None else None,
        "velocity_enu": _vec(st.velocity_enu) if st is not None else None,
        "heading_deg": None if rec.heading_deg is None else round(rec.heading_deg, 1),
        "epoch": st.epoch if st is not None else None,
        "announcer": st.epoch_announcer if st is not None else None,
        "battery_fraction": round(st.battery_fraction, 3) if st is not None else None,
        "vehicle_link_up": st.vehicle_link_up if st is not None else None,
        "age_s": None,
        "channel": model.allocation.get(st.epoch, {}).get(rec.uav, "") if st is not None
        else "",
        "plan": None,
        "planned_enu": None,
        "deviation_m": None,
        "ghost_enu": None,
    }
    if rec.commit is not None and rec.path is not None:
        out["channel"] = rec.commit.channel
        if state != "lost" and rec.deviation_m is not None:
            out["deviation_m"] = round(rec.deviation_m, 2)
    return out


def uav_picture(model: WatchModel, rec: UavRecord, now_s: float,
                cache: dict[str, tuple[UavRecord, str, dict[str, Any]]] | None = None,
                ) -> dict[str, Any]:
    """One UAV's entry of ``uavs``; ``cache`` keeps what did not change since the last frame
    (most of it: a State comes every other frame)."""
    state = display_state(rec)
    hit = cache.get(rec.uav) if cache is not None else None
    if hit is not None and hit[0] is rec and hit[1] == state:
        out = dict(hit[2])
    else:
        base = _entry(model, rec, state)
        if cache is not None:
            cache[rec.uav] = (rec, state, base)
        out = dict(base)
    st = rec.state
    if st is not None:
        out["age_s"] = round(now_s - rec.state_at_s, 3)
    c, path = rec.commit, rec.path
    if c is None or path is None:
        if state == "lost" and st is not None:
            out["ghost_enu"] = out["position_enu"]
        return out
    plan_t = model.plan_time(c.epoch, now_s)
    out["plan"] = {**path.entry, "plan_t_s": None if plan_t is None else round(plan_t, 3)}
    if plan_t is not None:
        out["planned_enu"] = _vec(path.position_at(plan_t))
    if state == "lost":
        out["ghost_enu"] = out["planned_enu"] if out["planned_enu"] is not None else \
            out["position_enu"]
    return out


def closest_pair(uavs: list[dict[str, Any]], safe_distance_m: float) -> dict[str, Any] | None:
    """The two UAVs nearest each other now (3-D): live ones where they said they are, lost
    ones at their ghost. None with fewer than two positions."""
    pts: list[tuple[str, Vec, bool]] = []
    for u in uavs:
        if u["state"] == "lost":
            if u["ghost_enu"] is not None:
                pts.append((u["id"], u["ghost_enu"], True))
        elif u["position_enu"] is not None:
            pts.append((u["id"], u["position_enu"], False))
    if len(pts) < 2:
        return None
    xyz = np.array([p for _, p, _ in pts], dtype=np.float64)
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    d[np.diag_indices(len(pts))] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    a, b = sorted((pts[int(i)], pts[int(j)]), key=lambda p: keys.id_order_key(p[0]))
    dist = float(d[i, j])
    return {"uavs": [a[0], b[0]], "distance_m": round(dist, 2),
            "safe_distance_m": safe_distance_m, "ok": dist >= safe_distance_m,
            "ghost": a[2] or b[2]}


def digest_groups(digests: dict[str, str]) -> list[dict[str, Any]]:
    """The members by the digest they computed, largest group first: one group when they
    agree, and who disagrees when not (a map per member cost 1 kB per epoch at 20 UAVs)."""
    groups: dict[str, list[str]] = {}
    for uav, digest in digests.items():
        groups.setdefault(digest[:12], []).append(uav)
    return [{"digest": d, "uavs": sorted(us, key=keys.id_order_key)}
            for d, us in sorted(groups.items(), key=lambda g: (-len(g[1]), g[0]))]


def agreement(rnd: Round, digests: dict[str, str]) -> Agreement:
    """``mismatch`` when two members' digests differ, ``pending`` while some are missing."""
    if len(set(digests.values())) > 1:
        return "mismatch"
    if rnd.members and not set(rnd.members) <= set(digests):
        return "pending"
    return "agreed" if digests else "pending"


def picture(model: WatchModel, now_s: float, clock: Clock, safe_distance_m: float,
            bus_peers: int | None = None,
            cache: dict[str, tuple[UavRecord, str, dict[str, Any]]] | None = None,
            ) -> dict[str, Any]:
    """The whole snapshot at wall instant ``now_s`` (``cache``: see :func:`uav_picture`)."""
    recs = sorted(model.uavs.values(), key=lambda r: keys.id_order_key(r.uav))
    uavs = [uav_picture(model, r, now_s, cache) for r in recs]
    cur = model.current
    rounds = []
    for epoch in sorted(model.rounds)[-ROUNDS_SHOWN:]:
        rnd = model.rounds[epoch]
        digests = model.digests.get(epoch, {})
        rounds.append({
            "epoch": epoch, "announcer": rnd.announcer, "members": list(rnd.members),
            "digests": digest_groups(digests),
            "agreement": agreement(rnd, digests),
            "t_s": round(clock.t_s(rnd.heard_at_s), 3), "estimated": rnd.estimated,
        })
    events = [{"seq": e.seq, "t_s": round(clock.t_s(e.at_s), 3), "kind": e.kind, "uav": e.uav,
               "epoch": e.epoch, "text": e.text} for e in list(model.events)[-EVENTS_SHOWN:]]
    return {
        "schema": SCHEMA,
        "mission": model.mission,
        "t_s": round(clock.t_s(now_s), 3),
        "speedup": model.speedup,
        "safe_distance_m": safe_distance_m,
        "epoch": cur.epoch if cur is not None else 0,
        "announcer": cur.announcer if cur is not None else "",
        "uavs": uavs,
        "closest": closest_pair(uavs, safe_distance_m),
        "rounds": rounds,
        "events": events,
        "messages": model.messages,
        "drops": dict(sorted(model.drops.items())),
        "drops_total": sum(model.drops.values()),
        "bus_peers": bus_peers,
        "lost": [u["id"] for u in uavs if u["state"] == "lost"],
        "live": sum(1 for u in uavs if u["live"]),
    }

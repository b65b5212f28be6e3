"""What a ``swarmplan sim`` run did: the ``--report`` JSON, from the agents' events and the
ground truth (:mod:`agent.sim.track`).

Replan latency is split per survivor along the protocol's steps, all on the sim clock:
fault -> member_lost (or member_joined) seen -> epoch announced -> allocation computed ->
own plan -> mission accepted by the vehicle.

Every own ``plan`` event carries the agent's ``cause``: ``first`` (a UAV's first plan in an
epoch: the start, and the replans after a loss or a join), ``conflict`` (a higher-priority
member's commit crossed it), ``deviation`` (the vehicle was off its plan's path or clock), and
the rarer ones of :data:`PLAN_CAUSES`. The report counts them per UAV and in all
(``plans_by_cause``), so that a fault-free run's replans are explained too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from agent.sim.track import (
    Separation,
    ThreatCircle,
    ThreatHit,
    UavTrack,
    separation,
    threat_hits,
)

__all__ = [
    "PLAN_CAUSES",
    "TARGET_TOLERANCE_M",
    "Event",
    "FaultRecord",
    "ReplanLatency",
    "UavFate",
    "build_report",
    "digests_by_epoch",
    "kept_up",
    "last_own_plan",
    "missions_uploaded",
    "parse_event",
    "plan_causes",
    "read_events",
    "replan_latencies",
    "uav_finished",
]

TARGET_TOLERANCE_M = 5.0
"""A UAV has reached its target when its last sample is this close horizontally [m]."""

Event = Mapping[str, Any]
"""One agent event as read from its JSON-lines file (see API.md)."""

PLAN_CAUSES: Mapping[str, str] = {
    "first": "a UAV's first plan in an epoch (the start; after a loss or a join, its replan)",
    "conflict": "a higher-priority UAV's new plan crossed it",
    "deviation": "the vehicle was off its plan's path or clock: planned again from where it was",
    "link_back": "the vehicle link came back",
    "refused": "the safety gate refused the upload",
    "upload_failed": "the vehicle did not accept the upload",
    "discarded": "a newer plan of a higher UAV crossed it before it was committed",
    "margin": "a peer's plan ate into its margin while it was planned",
    "late": "released from the departure hold behind schedule",
    "peer_off_plan": "a lower-priority UAV hovers across it",
    "non_member": "a UAV of another epoch committed across it",
    "untrusted": "its own telemetry was stale: tried again",
    "conflict_hold": "the conflict monitor held it: a peer was predicted within d_s",
}
"""Why an agent planned (the ``cause`` of its ``plan`` events), in words for the summary."""


@dataclass(frozen=True)
class FaultRecord:
    """A fault as it happened."""

    kind: str
    uav: str
    t_s: float
    """When it was injected, on the sim clock [s]."""
    survivors: tuple[str, ...]
    """UAVs whose agents were running (not frozen) right after it, who must replan."""
    after_go_wall_s: float | None = None
    """When it was injected, in wall-clock seconds after the go (the clock of ``ID@T``) [s]."""


@dataclass(frozen=True)
class UavFate:
    """How a UAV's processes ended the run."""

    agent: Literal["running", "killed", "frozen", "crashed"]
    vehicle: Literal["running", "killed", "crashed"]
    joined: bool = False


# --------------------------------------------------------------------------- files


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """An agent's JSON-lines events; lines that are not JSON objects with a t_s are skipped."""
    out: list[dict[str, Any]] = []
    p = Path(path)
    if not p.exists():
        return out
    with p.open() as fh:
        out.extend(ev for ev in map(parse_event, fh) if ev is not None)
    return out


def parse_event(line: str) -> dict[str, Any] | None:
    """One event line as a dict, or None when it is not a JSON object with a numeric t_s
    (a line cut short by a killed agent, say)."""
    import json

    try:
        ev = json.loads(line)
    except ValueError:
        return None
    if isinstance(ev, dict) and isinstance(ev.get("t_s"), int | float):
        return ev
    return None


def _own(ev: Event, uav: str) -> bool:
    """An event by ``uav``'s own agent about itself (``uav`` field absent or equal)."""
    return bool(ev.get("observer") == uav and ev.get("uav", uav) == uav)


def last_own_plan(events: Sequence[Event], uav: str) -> Event | None:
    """The latest ``plan`` event an agent made for its own UAV (its current mission)."""
    plans = [e for e in events if e.get("kind") == "plan" and _own(e, uav)]
    return max(plans, key=lambda e: float(e["t_s"])) if plans else None


def plan_causes(events: Iterable[Event], uav: str | None = None) -> dict[str, int]:
    """How many own plans each cause led to (one UAV's, or every UAV's when ``uav`` is None);
    a plan event without a cause (an older agent) counts as ``unknown``."""
    out: dict[str, int] = {}
    for e in events:
        if e.get("kind") == "plan" and _own(e, str(e.get("observer"))) and (
                uav is None or e.get("observer") == uav):
            cause = str(e.get("cause") or "unknown")
            out[cause] = out.get(cause, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def missions_uploaded(events: Sequence[Event], uav: str) -> int:
    """Missions ``uav``'s vehicle accepted, its take-off mission included, as its agent counts
    them (``missions_uploaded`` of its last ``mission_accepted`` event).

    Without that count (an agent that took off and uploaded nothing more, or an older one): its
    ``mission_accepted`` events, plus the take-off when the agent went without joining a flying
    swarm and got airborne (a joiner climbs on its first plan, with no take-off mission).
    """
    accepted = [e for e in events if e.get("kind") == "mission_accepted" and _own(e, uav)]
    counted = [int(e["missions_uploaded"]) for e in accepted
               if isinstance(e.get("missions_uploaded"), int)]
    if counted:
        return max(counted)
    took_off = any(e.get("kind") == "go" and e.get("observer") == uav and not e.get("joining")
                   for e in events) and any(
        e.get("kind") == "airborne" and e.get("observer") == uav for e in events)
    return len(accepted) + int(took_off)


def digests_by_epoch(events: Sequence[Event]) -> dict[int, dict[str, str]]:
    """epoch -> observer -> allocation digest (the last one an observer reported for it)."""
    out: dict[int, dict[str, str]] = {}
    for e in sorted(events, key=lambda e: float(e["t_s"])):
        if e.get("kind") == "allocation" and isinstance(e.get("epoch"), int):
            out.setdefault(int(e["epoch"]), {})[str(e.get("observer"))] = str(e.get("digest"))
    return out


@dataclass(frozen=True)
class ReplanLatency:
    """One survivor's way from a fault to its new mission, times on the sim clock [s]."""

    fault: str
    uav: str
    """The UAV the fault hit."""
    survivor: str
    fault_t_s: float
    detected_t_s: float | None
    epoch: int | None
    epoch_t_s: float | None
    allocation_t_s: float | None
    plan_t_s: float | None
    accepted_t_s: float | None

    def as_dict(self, speedup: float) -> dict[str, Any]:
        """JSON form with the split: detection, epoch, allocation, planning, upload, total.

        Each step as ``<step>_s`` on the sim clock and ``<step>_wall_s`` in wall-clock seconds
        (the agents are processes: their latency budget is wall time).
        """

        def gap(a: float | None, b: float | None) -> float | None:
            return None if a is None or b is None else round(b - a, 4)

        detected_from = self.detected_t_s if self.detected_t_s is not None else self.fault_t_s
        upload_from = self.plan_t_s if self.plan_t_s is not None else self.allocation_t_s
        steps = {
            "detection": gap(self.fault_t_s, self.detected_t_s),
            "epoch": gap(detected_from, self.epoch_t_s),
            "allocation": gap(self.epoch_t_s, self.allocation_t_s),
            "planning": gap(self.allocation_t_s, self.plan_t_s),
            "upload": gap(upload_from, self.accepted_t_s),
            "total": gap(self.fault_t_s, self.accepted_t_s),
            # a joiner's detection includes starting its processes: this leaves that out
            "since_detection": gap(self.detected_t_s, self.accepted_t_s),
        }
        out: dict[str, Any] = {
            "fault": self.fault,
            "uav": self.uav,
            "survivor": self.survivor,
            "fault_t_s": round(self.fault_t_s, 4),
            "epoch": self.epoch,
        }
        for step, sim_s in steps.items():
            out[f"{step}_s"] = sim_s
        for step, sim_s in steps.items():
            out[f"{step}_wall_s"] = None if sim_s is None else round(sim_s / speedup, 4)
        return out


def _first(
    events: Iterable[Event], after_t_s: float, pred: Callable[[Event], bool]
) -> Event | None:
    for e in events:
        if float(e["t_s"]) >= after_t_s and pred(e):
            return e
    return None


def _step(kind: str, epoch: int, own: str | None) -> Callable[[Event], bool]:
    """Matches an event of ``kind`` for ``epoch`` or later (about ``own`` UAV, if given)."""

    def pred(e: Event) -> bool:
        return (
            e.get("kind") == kind
            and isinstance(e.get("epoch"), int)
            and int(e["epoch"]) >= epoch
            and (own is None or e.get("uav", own) == own)
        )

    return pred


def _answers(fault: FaultRecord, gone: bool) -> Callable[[Event], bool]:
    """Matches the epoch that reflects ``fault``: without a lost UAV, or with a joined one."""

    def pred(e: Event) -> bool:
        members = e.get("members")
        if e.get("kind") != "epoch" or not isinstance(members, list):
            return False
        return (fault.uav not in members) if gone else (fault.uav in members)

    return pred


def replan_latencies(fault: FaultRecord, events: Sequence[Event]) -> list[ReplanLatency]:
    """For each survivor of ``fault``: when it saw the change, agreed, planned and uploaded.

    The epoch that answers a loss is the survivor's first epoch after the fault without the lost
    UAV; for a join or a thaw, the first with it. A step that never happened is None. Faults
    that change no membership (vehicle faults, hostile input) have no rows.
    """
    if fault.kind not in ("kill-agent", "kill-uav", "freeze", "thaw", "join"):
        return []  # vehicle faults and hostile input change no membership: nothing to answer
    ordered = sorted(events, key=lambda e: float(e["t_s"]))
    gone = fault.kind in ("kill-agent", "kill-uav", "freeze")
    seen_kind = "member_lost" if gone else "member_joined"

    def seen(e: Event) -> bool:
        return e.get("kind") == seen_kind and e.get("uav") == fault.uav

    out: list[ReplanLatency] = []
    for s in fault.survivors:
        mine = [e for e in ordered if e.get("observer") == s]
        det = _first(mine, fault.t_s, seen)
        ep = _first(mine, float(det["t_s"]) if det else fault.t_s, _answers(fault, gone))
        epoch = int(ep["epoch"]) if ep is not None and isinstance(ep.get("epoch"), int) else None
        alloc = plan = acc = None
        if ep is not None and epoch is not None:
            t_ep = float(ep["t_s"])
            alloc = _first(mine, t_ep, _step("allocation", epoch, None))
            plan = _first(mine, t_ep, _step("plan", epoch, s))
            acc = _first(mine, t_ep, _step("mission_accepted", epoch, s))
        out.append(
            ReplanLatency(
                fault=fault.kind,
                uav=fault.uav,
                survivor=s,
                fault_t_s=fault.t_s,
                detected_t_s=_t(det),
                epoch=epoch,
                epoch_t_s=_t(ep),
                allocation_t_s=_t(alloc),
                plan_t_s=_t(plan),
                accepted_t_s=_t(acc),
            )
        )
    return out


def _t(e: Event | None) -> float | None:
    return None if e is None else float(e["t_s"])


# --------------------------------------------------------------------------- report


def _r(x: float, nd: int = 3) -> float | None:
    return round(x, nd) if math.isfinite(x) else None


AGENT_LAG_LIMIT_S = 1.0
"""An agent whose event loop ran later than this [s, wall] flew on schedules that had slipped
as much: its State, lease and reaction-horizon timers all assume a loop that keeps up."""
VEHICLE_LOST_LIMIT_S = 0.5
"""Simulated time a vehicle may lose in all [s]: a vehicle whose steps fall too far behind the
shared clock skips ahead (``sitl.vehicle``), so it flew less than its plan's clock ran."""
TRACK_GAP_S = 0.25
"""A gap between two ground-truth samples beyond this is time the vehicle lost [s, sim]; the
simulators write one every 0.1 s."""


def kept_up(loop_lag_s: float, vehicle_lost_s: float) -> bool:
    """Whether a run with this agent loop lag [s, wall] and lost vehicle time [s] kept up."""
    return loop_lag_s <= AGENT_LAG_LIMIT_S and vehicle_lost_s <= VEHICLE_LOST_LIMIT_S


def timing_kept(events: Sequence[Event], tracks: Mapping[str, UavTrack],
                frozen: Iterable[str] = ()) -> dict[str, Any]:
    """Whether the machine kept up with the speedup: the agents' worst event-loop lag (their
    ``loop_lag`` events; not of an agent ``sim`` froze, whose loop stood still on purpose) and
    the simulated time the vehicles lost (gaps in their tracks)."""
    still = set(frozen)
    lag = max((float(e["lag_s"]) for e in events if e.get("kind") == "loop_lag"
               and e.get("observer") not in still
               and isinstance(e.get("lag_s"), int | float)), default=0.0)
    lost: dict[str, float] = {}
    for uav, track in tracks.items():
        gaps = np.diff(track.t_s)
        lost[uav] = float(np.sum(gaps[gaps > TRACK_GAP_S])) if len(gaps) else 0.0
    worst = max(lost.values(), default=0.0)
    return {"agent_loop_lag_max_s": round(lag, 3), "vehicle_time_lost_s": round(worst, 3),
            "vehicle_time_lost_by_uav_s": {u: round(v, 3) for u, v in lost.items() if v > 0.0},
            "kept_up": kept_up(lag, worst)}


def build_report(
    *,
    mission: str,
    safe_distance_m: float,
    speedup: float,
    events: Sequence[Event],
    faults: Sequence[FaultRecord],
    tracks: Mapping[str, UavTrack],
    threats: Sequence[ThreatCircle],
    fates: Mapping[str, UavFate],
    ended: str,
    wall_s: float,
    unexpected_exits: Sequence[str] = (),
    vehicle_clocks: bool = True,
) -> dict[str, Any]:
    """The ``--report`` JSON (CONTRACTS.md fields plus a ``summary``) and its verdict.

    ``summary.ok`` is what the exit code follows: every UAV whose agent still runs reached its
    target (own ``target_reached`` event AND ground truth), the flown separation never fell below
    ``safe_distance_m``, no sample entered a threat, every epoch's digests agree, and no process
    died that was not meant to. ``summary.problems`` says what failed.
    """
    ordered = sorted(events, key=lambda e: (float(e["t_s"]), str(e.get("observer", ""))))
    sep = separation(tracks)
    flying = separation(tracks, flying=True)
    hits = threat_hits(tracks, threats)
    digests = digests_by_epoch(ordered)
    problems: list[str] = []
    uavs: dict[str, dict[str, Any]] = {}
    for uav in sorted(set(fates) | set(tracks)):
        fate = fates.get(uav, UavFate(agent="running", vehicle="running"))
        uavs[uav] = _uav_entry(uav, ordered, tracks.get(uav), fate, sep, flying, hits)
        if fate.agent == "running" and not uavs[uav]["reached_target"]:
            problems.append(f"{uav} did not reach its target")
    if sep.closest is not None and sep.closest.distance_m < safe_distance_m:
        c = sep.closest
        problems.append(
            f"{c.uavs[0]} and {c.uavs[1]} came {c.distance_m:.1f} m close at sim t={c.t_s:.1f} s "
            f"(d_s {safe_distance_m:g} m)"
        )
    for uav, hit in hits.items():
        problems.append(f"{uav} entered threat {hit.threat} at sim t={hit.first_t_s:.1f} s")
    split = {e: obs for e, obs in digests.items() if len(set(obs.values())) > 1}
    problems.extend(f"epoch {e}: agents disagree on the allocation digest" for e in sorted(split))
    problems.extend(unexpected_exits)

    # (real PX4 keeps its own clock and reports gaps of its own: its rate is in ``px4``)
    timing = timing_kept(ordered, tracks if vehicle_clocks else {},
                         (f.uav for f in faults if f.kind == "freeze"))
    if not timing["kept_up"]:
        problems.append(
            f"the machine did not keep up with x{speedup:g} (agent loop up to "
            f"{timing['agent_loop_lag_max_s']:.2f} s late, vehicles lost "
            f"{timing['vehicle_time_lost_s']:.1f} s of simulated time): rerun with a lower "
            "--speedup")

    replans = [lat.as_dict(speedup) for f in faults for lat in replan_latencies(f, ordered)]
    summary: dict[str, Any] = {
        "ok": not problems,
        "problems": problems,
        "ended": ended,
        "wall_s": round(wall_s, 3),
        "safe_distance_m": safe_distance_m,
        "min_separation_m": _r(sep.closest.distance_m) if sep.closest else None,
        "min_separation_t_s": _r(sep.closest.t_s) if sep.closest else None,
        "min_separation_uavs": list(sep.closest.uavs) if sep.closest else None,
        "min_separation_in_flight_m": _r(flying.closest.distance_m) if flying.closest else None,
        "min_separation_in_flight_t_s": _r(flying.closest.t_s) if flying.closest else None,
        "min_separation_in_flight_uavs": list(flying.closest.uavs) if flying.closest else None,
        "separation_ok": sep.closest is None or sep.closest.distance_m >= safe_distance_m,
        "threat_samples": sum(h.samples for h in hits.values()),
        "threat_ok": not hits,
        "epochs": sorted(digests),
        "digests_agree": not split,
        "replans": replans,
        "replan_worst_wall_s": _worst_per_fault(replans),
        "plans_by_cause": plan_causes(ordered),
        "unexpected_exits": list(unexpected_exits),
        "timing": timing,
    }
    return {
        "mission": mission,
        "speedup": speedup,
        "uavs": uavs,
        "events": [_json_safe(dict(e)) for e in ordered],
        "faults": [
            {"t_s": round(f.t_s, 4), "kind": f.kind, "uav": f.uav,
             "after_go_wall_s": None if f.after_go_wall_s is None else round(f.after_go_wall_s, 3)}
            for f in faults
        ],
        "summary": summary,
    }


def _json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinity (JSON has none) replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def _worst_per_fault(replans: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per fault: wall time until every survivor's new mission was accepted (None: never)."""
    groups: dict[tuple[str, str, float], list[Mapping[str, Any]]] = {}
    for r in replans:
        groups.setdefault((r["fault"], r["uav"], r["fault_t_s"]), []).append(r)

    def worst(rows: Sequence[Mapping[str, Any]], key: str) -> float | None:
        values = [r[key] for r in rows]
        return None if not values or None in values else max(values)

    return [
        {
            "fault": kind,
            "uav": uav,
            "fault_t_s": t_s,
            "all_accepted_wall_s": worst(rows, "total_wall_s"),
            "all_accepted_since_detection_wall_s": worst(rows, "since_detection_wall_s"),
        }
        for (kind, uav, t_s), rows in groups.items()
    ]


def _uav_entry(
    uav: str,
    events: Sequence[Event],
    track: UavTrack | None,
    fate: UavFate,
    sep: Separation,
    flying: Separation,
    hits: Mapping[str, ThreatHit],
) -> dict[str, Any]:
    plan = last_own_plan(events, uav)
    target = plan.get("target_enu") if plan else None
    final = track.enu[-1] if track is not None and len(track.t_s) else None
    error_m: float | None = None
    if target is not None and final is not None:
        error_m = math.hypot(float(final[0]) - float(target[0]), float(final[1]) - float(target[1]))
    said = any(e.get("kind") == "target_reached" and _own(e, uav) for e in events)
    truth = error_m is not None and error_m <= TARGET_TOLERANCE_M
    # an agent that no longer runs cannot say so: its vehicle's ground truth decides
    reached = truth and (said or fate.agent != "running")
    epochs = [
        int(e["epoch"])
        for e in events
        if e.get("kind") == "epoch" and e.get("observer") == uav and isinstance(e.get("epoch"), int)
    ]
    alloc = [e for e in events if e.get("kind") == "allocation" and e.get("observer") == uav]
    return {
        "reached_target": reached,
        "missions_uploaded": missions_uploaded(events, uav),
        "plans_by_cause": plan_causes(events, uav),
        "final_epoch": epochs[-1] if epochs else None,
        "min_separation_m": _r(sep.per_uav_m.get(uav, math.inf)),
        "min_separation_in_flight_m": _r(flying.per_uav_m.get(uav, math.inf)),
        "entered_threat": uav in hits,
        "target_reached_event": said,
        "channel": (plan or (alloc[-1] if alloc else {})).get("channel"),
        "target_enu": target,
        "final_enu": None if final is None else [round(float(x), 2) for x in final],
        "target_error_m": None if error_m is None else round(error_m, 2),
        "agent": fate.agent,
        "vehicle": fate.vehicle,
        "joined": fate.joined,
    }


def uav_finished(
    events: Sequence[Mapping[str, Any]],
    uav: str,
    position: tuple[float, float, float] | None,
    agent_live: bool,
    settled: bool,
) -> bool:
    """Whether the run need not wait for ``uav`` any more.

    With a running agent: its own ``target_reached`` after its latest own plan, and the ground
    truth ``position`` within :data:`agent.sim.report.TARGET_TOLERANCE_M` of that plan's target.
    Without one (killed, frozen): the ground truth at the last plan's target, or ``settled``
    (come to rest: nothing will move it any more).
    """
    if not agent_live and settled:
        return True
    plan = last_own_plan(events, uav)
    if plan is None or position is None:
        return False
    target = plan.get("target_enu")
    if not isinstance(target, list) or len(target) < 2:
        return False
    if math.hypot(position[0] - float(target[0]), position[1] - float(target[1])) > (
        TARGET_TOLERANCE_M
    ):
        return False
    if not agent_live:
        return True
    t_plan = float(plan["t_s"])
    return any(
        e.get("kind") == "target_reached"
        and e.get("observer") == uav
        and e.get("uav", uav) == uav
        and float(e["t_s"]) >= t_plan
        for e in events
    )

"""Two full agents fly on mutual TLS with access control while rogues try to speak for uav1.

One flight (paper 2-UAV scene, sped up): ``swarmplan run`` processes with simulated vehicles,
each agent on the Zenoh config ``swarmplan certs --zenoh-acl`` writes. Once the swarm is in
its first epoch, three rogues publish forged traffic for a while:

* without a certificate, and with a certificate from another CA (CN uav1): TLS refuses them,
  they never get a link;
* with uav2's valid certificate: it is in the mesh, but everything it puts under uav1's keys
  (State, EpochAnnounce with a newer epoch and swapped positions, PlanCommit) and its uav1
  liveliness token are dropped by the agents' access control; what it puts under its own keys
  in uav1's name, or with an impossible trajectory, is dropped and counted by the decoder.

Then a second agent with uav1's *own* certificate (a misconfigured UAV, or a stolen key: the
ACL lets it speak as uav1) declares a uav1 token and announces a newer epoch: both agents
report the duplicate, uav1 stops taking part, uav2 plans alone around uav1's last commit, and
nobody flies the duplicate's epoch; when it leaves, the two agree on a new epoch again.

Asserted on the agents' event logs and the vehicles' ground truth: until the second uav1 the
swarm stays in the one epoch the real uav1 announced, equal digests in every epoch, the flown
separation never below d_s, and both UAVs reach their targets.
"""

from __future__ import annotations

import asyncio
import csv
import json
import math
import time
from contextlib import AsyncExitStack
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from agent.mission.config import Mission, load_mission
from agent.swarm import keys
from agent.swarm.acl import write_tls_acl_config
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.certs import create_pki
from agent.swarm.keys import Topic
from agent.swarm.messages import (
    EpochAnnounce,
    Go,
    MemberSnapshot,
    PlanCommit,
    State,
    Status,
    encode,
)
from tests.flights import RERUN_UNLESS_UNSAFE, SafetyViolation
from tests.tls_fleet import TlsFleet, events, free_port, processes, start_uav, tls_endpoint

ROOT = Path(__file__).resolve().parents[1]
MISSION_PATH = ROOT / "mission_configs" / "paper-2uav.yaml"
SPEEDUP = 15.0
ROGUE_EPOCH = 7
"""Forged epochs: newer than the real one (1) and well within max_epoch_jump: adopted if heard."""

pytestmark = [pytest.mark.slow]

Event = dict[str, Any]


def forged_as_uav1(mission: Mission, seq: int, epoch: int = ROGUE_EPOCH,
                   instance: str = "rogue0000000000") -> dict[Topic, bytes]:
    """What a rogue says in uav1's name: each would change the swarm's plans if believed."""
    members = ("uav1", "uav2")
    swapped = {"uav1": (0.0, -20.0, 30.0), "uav2": (0.0, 20.0, 30.0)}
    announce = EpochAnnounce(
        epoch, "uav1", members,
        tuple(MemberSnapshot(u, swapped[u], airborne=True) for u in members), 99, 0.5)
    commit = PlanCommit(epoch, "uav1", 0, 0, "bottom",
                        ((0.0, 20.0, 30.0), (700.0, -300.0, 30.0), (1400.0, -20.0, 30.0)),
                        10.0, 0.0)
    state = State("uav1", instance, (700.0, -300.0, 30.0), None, (0.0, 0.0, 0.0), 1.0,
                  Status.FLYING, epoch, "ab" * 32, True, seq, "uav1")
    return {Topic.EPOCH: encode(announce), Topic.PLAN: encode(commit), Topic.STATE: encode(state)}


def no_cert_config(tmp: Path, fleet: TlsFleet) -> Path:
    """TLS that trusts the swarm CA but presents no certificate of its own."""
    path = tmp / "zenoh-nocert.json5"
    path.write_text(json.dumps({"mode": "peer", "scouting": {"multicast": {"enabled": False}},
                                "transport": {"link": {"tls": {
                                    "root_ca_certificate": str(fleet.root / "ca.pem")}}}}))
    return path


async def rogues(mission: Mission, fleet: TlsFleet, tmp: Path, ports: dict[str, int],
                 duration_s: float) -> dict[str, int]:
    """Run the three rogues for ``duration_s``; each one's number of Zenoh peers."""
    other = tmp / "other-ca"
    create_pki(other, ["uav1"], days=2)  # a certificate for "uav1", from the wrong CA
    write_tls_acl_config(other / "zenoh.json5", ["uav1", "uav2"],
                         credentials_dir=str(other / "uav1"))
    targets = tuple(ports.values())
    configs = {
        "no-cert": BusConfig(listen=(f"tcp/127.0.0.1:{free_port()}",),  # no key to listen TLS
                             connect=tuple(tls_endpoint(p) for p in targets),
                             config_file=no_cert_config(tmp, fleet)),
        "other-ca": BusConfig(listen=(tls_endpoint(free_port()),),
                              connect=tuple(tls_endpoint(p) for p in targets),
                              config_file=other / "zenoh.json5"),
        "uav2-cert": fleet.bus("uav2", free_port(), connect=targets),
    }
    name = mission.name
    async with AsyncExitStack() as stack:
        buses = {k: await stack.enter_async_context(Bus.open(c)) for k, c in configs.items()}
        for bus in buses.values():
            bus.declare_token(keys.alive(name, "uav1", "rogue0000000000"))
        end = time.monotonic() + duration_s
        seq = 0
        while time.monotonic() < end:
            seq += 1
            forged = forged_as_uav1(mission, seq)
            for bus in buses.values():
                for topic, payload in forged.items():
                    bus.publish(keys.uav_key(name, topic, "uav1"), payload)
            # Under uav2's own key, which its certificate may use: uav1's words (the decoder's
            # sender check), and a commit no vehicle of the mission could fly.
            rogue = buses["uav2-cert"]
            rogue.publish(keys.uav_key(name, Topic.PLAN, "uav2"), forged[Topic.PLAN])
            fast = PlanCommit(1, "uav2", 1000 + seq, 1, "bottom",
                              ((0.0, -20.0, 30.0), (1400.0, -20.0, 30.0)), 30.0, 0.0)
            rogue.publish(keys.uav_key(name, Topic.PLAN, "uav2"), encode(fast))
            await asyncio.sleep(0.1)
        return {k: len(b.peers()) for k, b in buses.items()}


def final_position(track: Path, mission: Mission) -> tuple[float, float]:
    with track.open() as f:
        rows = list(csv.DictReader(f))
    o = mission.origin
    e, n, _ = pymap3d.geodetic2enu(float(rows[-1]["lat"]), float(rows[-1]["lon"]), o.alt,
                                   o.lat, o.lon, o.alt)
    return float(e), float(n)


async def wait_for(predicate: Any, timeout_s: float, what: str, tmp: Path) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            logs = "\n".join(p.read_text()[-1500:] for p in sorted(tmp.glob("agent-*.log")))
            pytest.fail(f"{what} not within {timeout_s} s\n{logs}")
        await asyncio.sleep(0.1)


async def stolen_key(mission: Mission, fleet: TlsFleet, ports: dict[str, int],
                     duration_s: float) -> None:
    """A second agent with uav1's own certificate: the ACL lets it speak as uav1, so uav1 is
    claimed twice; what it says (a newer epoch, a State) must not be planned with."""
    name = mission.name
    async with Bus.open(fleet.bus("uav1", free_port(), connect=tuple(ports.values()))) as bus:
        bus.declare_token(keys.alive(name, "uav1", "stolen000000000"))
        end = time.monotonic() + duration_s
        seq = 0
        while time.monotonic() < end:
            seq += 1
            forged = forged_as_uav1(mission, seq, epoch=500, instance="stolen000000000")
            for topic, payload in forged.items():
                bus.publish(keys.uav_key(name, topic, "uav1"), payload)
            await asyncio.sleep(0.1)


def closest_approach(tmp: Path, mission: Mission) -> tuple[float, tuple[float, float, float],
                                                           tuple[float, float, float]]:
    """Closest approach [m] and where each vehicle was then (ENU [m])."""
    o = mission.origin
    tracks: list[dict[float, tuple[float, float, float]]] = []
    for uav in ("uav1", "uav2"):
        with (tmp / f"track-{uav}.csv").open() as f:
            rows = list(csv.DictReader(f))
        enu = {}
        for r in rows:
            e, n, u = pymap3d.geodetic2enu(float(r["lat"]), float(r["lon"]), float(r["alt_m"]),
                                           o.lat, o.lon, o.alt)
            enu[round(float(r["t_s"]), 1)] = (float(e), float(n), float(u))
        tracks.append(enu)
    t = min(tracks[0].keys() & tracks[1].keys(),
            key=lambda k: math.dist(tracks[0][k], tracks[1][k]))
    return math.dist(tracks[0][t], tracks[1][t]), tracks[0][t], tracks[1][t]


# A whole flight on a shared 2-core machine, like tests/test_sim_e2e.py: one rerun, never for
# a safety failure.
@RERUN_UNLESS_UNSAFE
@pytest.mark.extended  # a whole TLS flight; CI runs it
async def test_rogues_change_no_plan_of_a_tls_swarm(tmp_path: Path) -> None:
    mission = load_mission(MISSION_PATH)
    fleet = TlsFleet.create(tmp_path / "pki", [u.id for u in mission.fleet])
    logs = {u.id: tmp_path / f"events-{u.id}.jsonl" for u in mission.fleet}

    def kinds(kind: str) -> dict[str, list[Event]]:
        return {u: [e for e in events(p) if e["kind"] == kind] for u, p in logs.items()}

    with processes() as procs:
        ports = {u.id: free_port() for u in mission.fleet}
        clock_epoch = time.time()
        for sysid, member in enumerate(mission.fleet, start=1):
            others = [tls_endpoint(ports[o.id]) for o in mission.fleet if o.id != member.id]
            procs += start_uav(mission, MISSION_PATH, member.id, sysid, tmp_path, clock_epoch,
                               SPEEDUP, listen=tls_endpoint(ports[member.id]), connect=others,
                               zenoh=fleet.config_path(member.id))
        await wait_for(lambda: all(kinds("plan").values()), 60, "first plans", tmp_path)
        peers = await rogues(mission, fleet, tmp_path, ports, duration_s=3.0)
        stolen_from_s = SPEEDUP * (time.time() - clock_epoch)  # on the agents' event clock
        await stolen_key(mission, fleet, ports, duration_s=2.0)
        stolen_to_s = SPEEDUP * (time.time() - clock_epoch)
        await wait_for(lambda: all(kinds("target_reached").values()), 90, "targets", tmp_path)
        await asyncio.sleep(1.5)  # "reached" is within 5 m: let the vehicles brake and settle

    # Phase 1: no certificate, another CA's, uav2's as uav1: nothing got through.
    assert peers["no-cert"] == 0 and peers["other-ca"] == 0, peers  # TLS refused them
    assert peers["uav2-cert"] == 2, peers  # certified: in the mesh, limited by the ACL
    epochs = kinds("epoch")
    for uav, evs in epochs.items():
        before = [(e["epoch"], e["announcer"], e["members"]) for e in evs
                  if e["t_s"] < stolen_from_s]
        assert before == [(1, "uav1", ["uav1", "uav2"])], (uav, evs)
    dup = kinds("duplicate_id")
    assert not any(e["t_s"] < stolen_from_s for evs in dup.values() for e in evs), dup
    why = {u: {e.get("why") for e in evs} for u, evs in kinds("dropped").items()}
    for uav in logs:
        assert {"sender_mismatch", "impossible_trajectory"} <= why[uav], why
    # Phase 2: uav1's own key in a second agent: both see uav1 claimed twice; nobody plans
    # with it: uav1 stops taking part, uav2 plans alone around uav1's last commit.
    for uav in logs:
        assert any(e["uav"] == "uav1" for e in dup[uav]), (uav, dup)
    dup_s = {u: min(e["t_s"] for e in dup[u]) for u in logs}
    assert all(e["announcer"] in logs for evs in epochs.values() for e in evs), epochs
    # The second agent's newer epoch (500) can win the race with its token at uav2 and be
    # adopted; it is never flown: the upload re-checks for duplicates first.
    assert not [e for evs in kinds("mission_accepted").values() for e in evs
                if e["epoch"] == 500]
    assert not [e for e in epochs["uav1"] if e["epoch"] == 500]
    alone = [e for e in epochs["uav2"] if dup_s["uav2"] <= e["t_s"] <= stolen_to_s]
    assert alone and all(e["members"] == ["uav2"] for e in alone), epochs["uav2"]
    assert not [e for e in epochs["uav1"] if dup_s["uav1"] <= e["t_s"] <= stolen_to_s]
    assert not [e for e in kinds("mission_accepted")["uav1"]
                if dup_s["uav1"] <= e["t_s"] <= stolen_to_s]
    members = {(u, e["epoch"]): e["members"] for u, evs in epochs.items() for e in evs}
    for e in kinds("mission_accepted")["uav2"]:
        if dup_s["uav2"] <= e["t_s"] <= stolen_to_s:
            assert members[("uav2", e["epoch"])] == ["uav2"], e
    digests: dict[int, set[str]] = {}
    for evs in kinds("allocation").values():
        for e in evs:
            if e["epoch"] != 500:  # the duplicate's inputs: uav2 alone computed it
                digests.setdefault(e["epoch"], set()).add(e["digest"])
    assert all(len(d) == 1 for d in digests.values()), digests
    for uav, evs in kinds("plan").items():
        assert all(e["uav"] == uav for e in evs)
        assert {e["epoch"] for e in evs} <= {e["epoch"] for e in epochs[uav]}
    # Ground truth: safe all along, both at their targets.
    targets = {u: evs[-1]["target_enu"] for u, evs in kinds("plan").items()}
    # (Before target slots were 2.25 d_s apart this failed every run at the slots, 30 m
    # apart then: 10.4-17.9 m, a vehicle ending 13 m past its slot.)
    d_m, at1, at2 = closest_approach(tmp_path, mission)
    if d_m < mission.scene.safe_distance_m:
        raise SafetyViolation(f"flown separation {d_m:.2f} m < d_s at {at1}, {at2}")
    for uav, target in targets.items():
        assert math.dist(final_position(tmp_path / f"track-{uav}.csv", mission), target) < 6.0


async def test_two_agents_claiming_one_id_neither_flies_until_one_leaves(tmp_path: Path) -> None:
    """Two ``--id uav1`` agents (one a misconfigured UAV): after the operator's go both report
    the duplicate and neither takes off or uploads; when one leaves, the other launches and
    plans in epochs whose members never include a duplicated id."""
    mission = load_mission(MISSION_PATH)
    names = ("uav1-a", "uav1-b")
    ports = {n: free_port() for n in names}
    logs = {n: tmp_path / f"events-{n}.jsonl" for n in names}

    def kinds(kind: str) -> dict[str, list[Event]]:
        return {n: [e for e in events(p) if e["kind"] == kind] for n, p in logs.items()}

    with processes() as procs:
        clock_epoch = time.time()
        for sysid, name in enumerate(names, start=1):
            others = [f"tcp/127.0.0.1:{ports[o]}" for o in names if o != name]
            procs += start_uav(mission, MISSION_PATH, "uav1", sysid, tmp_path, clock_epoch,
                               SPEEDUP, listen=f"tcp/127.0.0.1:{ports[name]}", connect=others,
                               name=name)
        await wait_for(lambda: all(kinds("duplicate_id").values()), 60, "duplicates", tmp_path)
        go = BusConfig(listen=(f"tcp/127.0.0.1:{free_port()}",),
                       connect=tuple(f"tcp/127.0.0.1:{p}" for p in ports.values()))
        async with Bus.open(go) as bus:
            await wait_for(lambda: len(bus.peers()) == 2, 10, "go links", tmp_path)
            for _ in range(8):
                bus.publish(keys.go(mission.name), encode(Go(mission.name)))
                await asyncio.sleep(0.25)
        await wait_for(lambda: all(kinds("go_received").values()), 10, "go received", tmp_path)
        await asyncio.sleep(3.0)  # 45 mission seconds: enough to launch and climb
        for kind in ("go", "epoch", "plan", "mission_accepted"):
            assert not any(kinds(kind).values()), (kind, kinds(kind))
        procs[3].terminate()  # uav1-b's agent leaves: its token goes
        procs[3].wait(timeout=10)
        await wait_for(lambda: kinds("mission_accepted")["uav1-a"], 60, "uav1-a flying",
                       tmp_path)
    epochs = kinds("epoch")["uav1-a"]
    assert epochs and all(e["members"] == ["uav1"] for e in epochs), epochs
    assert not kinds("go")["uav1-b"] and not kinds("mission_accepted")["uav1-b"]
    with (tmp_path / "track-uav1-b.csv").open() as f:
        alts = [float(r["alt_m"]) for r in csv.DictReader(f)]
    assert alts and max(alts) - min(alts) < 0.5  # never left the ground

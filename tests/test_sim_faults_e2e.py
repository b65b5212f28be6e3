"""Fault injection on whole-swarm ``sim`` flights, judged on the ground truth (issue 7 "Faults").

Each flight combines several faults to keep the suite short. What must hold every time, on
the vehicles' own track: every surviving UAV reached its target, no two UAVs (ghosts and lost
UAVs included) came closer than d_s, no sample entered a threat, and all agents computed the
same digest in every epoch. Each test then checks that its faults really happened the way they
were meant to (a refused upload was refused and retried, a silent link was seen as down, hostile
messages were dropped and counted, ...), so that a fault that silently missed cannot pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pytest

from agent.sim.hostile import EXPECTED_DROPS
from tests.flights import RERUN_UNLESS_UNSAFE, Flight, FlightResult
from tests.test_sim_e2e import ROOT, assert_safe_and_arrived

DATA = ROOT / "tests" / "data"
"""faults-3uav.yaml, faults-4uav.yaml: the paper scene at 0.6 scale (half the flight time)."""

pytestmark = [
    pytest.mark.slow,
    # A whole-swarm flight on a shared 2-core machine (see tests/test_sim_e2e.py): one rerun,
    # never for a safety failure.
    RERUN_UNLESS_UNSAFE,
]

Event = dict[str, Any]

PLAN_CAUSES = {"first", "conflict", "deviation", "link_back", "refused", "upload_failed",
               "discarded", "margin", "late", "peer_off_plan", "non_member", "untrusted",
               "conflict_hold"}
"""Every cause a plan event may carry (agent.runtime.planning.ReplanSignal)."""

FLIGHTS = {
    "test_two_lost_at_once_then_the_announcer_mid_round_and_a_refused_upload": Flight(
        DATA / "faults-4uav.yaml",
        ("--reject-upload", "uav2@5", "--kill-agent", "uav4@6", "--kill-uav", "uav3@6",
         "--kill-agent", "uav1@6.2"),
    ),
    "test_upload_timeout_vehicle_link_loss_and_hostile_messages": Flight(
        DATA / "faults-3uav.yaml",
        ("--timeout-upload", "uav2@5", "--kill-agent", "uav1@6", "--link-down", "uav3@8",
         "--hostile", "uav1@10", "--link-up", "uav3@12"),
    ),
}


def of(rep: dict[str, Any], observer: str, *kinds: str) -> list[Event]:
    return [e for e in rep["events"] if e["observer"] == observer and e["kind"] in kinds]


def fault_t(rep: dict[str, Any], kind: str, uav: str) -> float:
    return float(next(f["t_s"] for f in rep["faults"] if (f["kind"], f["uav"]) == (kind, uav)))


def after(events: Sequence[Event], t_s: float) -> list[Event]:
    return [e for e in events if e["t_s"] >= t_s]


def test_two_lost_at_once_then_the_announcer_mid_round_and_a_refused_upload(
    flight: FlightResult,
) -> None:
    """uav4 (agent only) and uav3 (whole UAV) vanish together; uav1, the announcer, is killed
    0.2 s later while the round that answers them is being debounced and announced; uav2's
    vehicle refuses its next upload. uav2 flies on alone around two ghosts."""
    code, rep, out = flight.code, flight.report, flight.output
    assert code == 0, out
    assert_safe_and_arrived(rep, out)
    assert [u for u, e in rep["uavs"].items() if e["agent"] == "running"] == ["uav2"]
    # (uav1's and uav4's vehicles fly on as ghosts with their last mission: the separation
    # above counts their ground truth; whether they had a mission yet depends on the timing)
    t_loss = fault_t(rep, "kill-agent", "uav4")  # fired first, in the same tick as uav3
    lost = {e["uav"] for e in after(of(rep, "uav2", "member_lost"), t_loss)}
    assert lost == {"uav1", "uav3", "uav4"}, out
    # the swarm converged on one round of the survivor's own, announced after the losses
    final = of(rep, "uav2", "epoch")[-1]
    assert final["members"] == ["uav2"] and final["announcer"] == "uav2", final
    assert final["t_s"] > fault_t(rep, "kill-agent", "uav1")
    # the refused upload was refused by the vehicle, and a later one was accepted
    refused = after(of(rep, "uav2", "mission_rejected"), fault_t(rep, "reject-upload", "uav2"))
    assert refused and "refused" in refused[0]["reason"], refused
    accepted = after(of(rep, "uav2", "mission_accepted"), refused[0]["t_s"])
    assert accepted, out
    print(f"flight 1: min separation {rep['summary']['min_separation_m']} m "
          f"{rep['summary']['min_separation_uavs']}, {rep['summary']['wall_s']} s wall")


@pytest.mark.extended  # a whole flight; CI runs it
def test_upload_timeout_vehicle_link_loss_and_hostile_messages(flight: FlightResult) -> None:
    """uav2's vehicle leaves its next upload unanswered (at the replan after uav1's agent is
    killed); uav3's vehicle link goes silent for 4 s mid-flight and comes back; meanwhile a
    rogue Zenoh session speaks stale, forged and malformed messages on uav1's keys."""
    assert flight.code == 0, flight.output
    check_upload_timeout_link_loss_hostile(flight.report, flight.output)


def check_upload_timeout_link_loss_hostile(rep: dict[str, Any], out: str) -> None:
    """The second flight's checks, on its report."""
    assert_safe_and_arrived(rep, out)

    # The timed-out upload: refused for want of an answer, then accepted on a retry.
    t_kill = fault_t(rep, "kill-agent", "uav1")
    timed_out = after(of(rep, "uav2", "mission_rejected"), t_kill)
    assert timed_out and "no answer" in timed_out[0]["reason"], (timed_out, out)
    assert after(of(rep, "uav2", "mission_accepted"), timed_out[0]["t_s"]), out

    # The link loss: seen by the agent, reported honestly in its State (its peer saw it go
    # down and up), uav3 stayed a member (kept as a moving obstacle), planned nothing on a
    # stale position meanwhile, and resumed afterwards.
    t_down, t_up = fault_t(rep, "link-down", "uav3"), fault_t(rep, "link-up", "uav3")
    link = [(e["t_s"], e["up"]) for e in after(of(rep, "uav3", "vehicle_link"), t_down)]
    assert [up for _, up in link] == [False, True], link
    (t_lost, _), (t_back, _) = link
    assert t_lost < t_up <= t_back
    peer = [e["up"] for e in after(of(rep, "uav2", "peer_vehicle_link"), t_down)
            if e["uav"] == "uav3"]
    assert peer == [False, True], peer
    t_end = min(e["t_s"] for e in of(rep, "uav3", "target_reached"))  # then sim stops all
    assert not [e for e in of(rep, "uav2", "member_lost", "member_silent")
                if e["uav"] == "uav3" and e["t_s"] < t_end]
    # Nothing judged or planned on the frozen position once the link counts as lost: no
    # deviation, and no plan begun (its planning time before its commit) until the link is up.
    speedup = float(rep["speedup"])
    assert not [e for e in of(rep, "uav3", "deviation") if t_lost < e["t_s"] < t_up]
    assert not [e for e in of(rep, "uav3", "plan")
                if t_lost < e["t_s"] - speedup * float(e["plan_time_s"]) < t_up]
    assert rep["uavs"]["uav3"]["reached_target"]

    # The hostile burst: every kind dropped and counted by both live agents; it started no
    # round and changed no plan.
    t_hostile = fault_t(rep, "hostile", "uav1")
    for uav in ("uav2", "uav3"):
        # decoder rejections are reason "invalid" with the decoder's reason as "why"
        reasons = {e.get("why") or e["reason"] for e in after(of(rep, uav, "dropped"), t_hostile)}
        assert set(EXPECTED_DROPS) <= reasons, (uav, reasons)
        assert not after(of(rep, uav, "epoch", "allocation"), t_hostile), uav
        plans = after(of(rep, uav, "plan"), t_hostile)
        # every replan answers a cause of its own (a deviation, a failed upload, the link back,
        # a live member's conflicting commit...), never a message of the hostile burst
        assert all(p["cause"] in PLAN_CAUSES for p in plans), plans
        assert not [p for p in plans if p.get("because_of") == "uav1"], plans
    print(f"flight 2: min separation {rep['summary']['min_separation_m']} m "
          f"{rep['summary']['min_separation_uavs']}, {rep['summary']['wall_s']} s wall")

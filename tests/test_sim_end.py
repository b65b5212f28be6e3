"""When ``sim`` may stop waiting for a UAV: its own word after its latest plan AND ground truth."""

from __future__ import annotations

from typing import Any

import pytest

from agent.sim.report import uav_finished


def plan(t_s: float, target: list[float], observer: str = "uav1") -> dict[str, Any]:
    return {"t_s": t_s, "kind": "plan", "observer": observer, "uav": "uav1",
            "target_enu": target, "waypoints_enu": [[0, 0, 30], [*target, 30]]}  # fmt: skip


REACHED = {"t_s": 50.0, "kind": "target_reached", "observer": "uav1", "uav": "uav1"}
AT_TARGET = (600.0, 21.0, 30.0)


@pytest.mark.parametrize(
    ("events", "position", "live", "settled", "want"),
    [
        ([plan(1.0, [600.0, 20.0]), REACHED], AT_TARGET, True, False, True),
        ([plan(1.0, [600.0, 20.0])], AT_TARGET, True, False, False),  # never said so
        ([plan(1.0, [600.0, 20.0]), REACHED], (560.0, 20.0, 30.0), True, False, False),  # short
        ([plan(1.0, [600.0, 20.0]), REACHED, plan(60.0, [600.0, 20.0])], AT_TARGET, True,
         False, False),  # replanned after it said so: wait for the new word
        ([plan(1.0, [600.0, 20.0]), plan(2.0, [600.0, 20.0], observer="uav2"), REACHED],
         AT_TARGET, True, False, True),  # a peer's copy of its plan does not count
        ([plan(1.0, [600.0, 20.0])], AT_TARGET, False, False, True),  # ghost at its target
        ([plan(1.0, [600.0, 20.0])], (300.0, 0.0, 30.0), False, False, False),  # ghost flying
        ([], (0.0, 0.0, 0.0), False, True, True),  # agent died before planning: parked
        ([], (0.0, 0.0, 0.0), True, True, False),  # a live agent that has not planned yet
        ([plan(1.0, [600.0, 20.0]), REACHED], None, True, False, False),  # no ground truth
    ],
)  # fmt: skip
def test_uav_finished(
    events: list[dict[str, Any]],
    position: tuple[float, float, float] | None,
    live: bool,
    settled: bool,
    want: bool,
) -> None:
    assert uav_finished(events, "uav1", position, live, settled) is want


def test_summary_prints_verdict_latency_and_problems() -> None:
    import io

    from agent.sim.report import FaultRecord, UavFate, build_report
    from agent.sim.summary import print_summary

    events = [
        {"t_s": 10.02, "kind": "member_lost", "observer": "uav1", "uav": "uav2"},
        {"t_s": 10.1, "kind": "epoch", "observer": "uav1", "epoch": 2, "members": ["uav1"]},
        {"t_s": 10.2, "kind": "allocation", "observer": "uav1", "epoch": 2, "digest": "a"},
        {"t_s": 10.3, "kind": "mission_accepted", "observer": "uav1", "uav": "uav1", "epoch": 2},
        {"t_s": 3.0, "kind": "plan", "observer": "uav1", "uav": "uav1", "epoch": 1,
         "cause": "first"},
        {"t_s": 7.0, "kind": "plan", "observer": "uav1", "uav": "uav1", "epoch": 1,
         "cause": "deviation"},
    ]
    faults = (
        FaultRecord("kill-agent", "uav2", 10.0, ("uav1",), after_go_wall_s=5.0),
        FaultRecord("freeze", "uav1", 20.0, ()),
    )
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=events, faults=faults, tracks={},
        threats=(), fates={"uav1": UavFate("running", "running"),
                           "uav2": UavFate("killed", "running")},
        ended="duration", wall_s=3.0,
    )  # fmt: skip
    out = io.StringIO()
    print_summary(out, rep, None)
    text = out.getvalue()
    assert "swarmplan sim m: FAILED" in text and "(0/1 surviving UAVs" in text
    # the fault in the clock of --kill-agent ID@T (wall seconds after the go) and the sim clock
    assert ("kill-agent uav2 at 5.0 s wall after the go (sim t=10.0 s): every survivor's new "
            "mission accepted after 0.30 s") in text
    # a fault-free replan is counted and said why
    assert "plans 2: 1 deviation, 1 first" in text
    assert "deviation: the vehicle was off its plan's path or clock" in text
    assert "detection 0.020" in text and "problem: uav1 did not reach its target" in text


def test_summary_gives_the_separation_in_flight_and_over_the_whole_run() -> None:
    import io

    import numpy as np

    from agent.sim.report import UavFate, build_report
    from agent.sim.summary import print_summary
    from agent.sim.track import UavTrack

    def track(uav: str, ys: tuple[float, ...]) -> UavTrack:
        """Parked for 10 s, east at 10 m/s through (250 k, ys[k]), parked for 10 s."""
        t = np.arange(0.0, 120.0, 0.5)
        x = np.clip(10.0 * (t - 10.0), 0.0, 1000.0)
        y = np.interp(x, [0.0, 250.0, 500.0, 750.0, 1000.0], ys)
        return UavTrack(uav, t, np.column_stack([x, y, np.full_like(t, 30.0)]))

    # parked 25 m apart at the start, 40 m apart when they pass at sim t = 60 s
    tracks = {"uav1": track("uav1", (12.5, 40.0, 20.0, 40.0, 30.0)),
              "uav2": track("uav2", (-12.5, -40.0, -20.0, -40.0, -30.0))}
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=[], faults=(), tracks=tracks,
        threats=(), fates={u: UavFate("running", "running") for u in tracks},
        ended="duration", wall_s=3.0,
    )  # fmt: skip
    out = io.StringIO()
    print_summary(out, rep, None)
    text = out.getvalue()
    assert "min flown separation 40.0 m in flight (uav1-uav2 at sim t=60.0 s), d_s 20 m: ok" \
        in text
    assert "min separation 25.0 m over the whole run, the formation at the starts and targets " \
        "included (uav1-uav2 at sim t=0.0 s), d_s 20 m: ok" in text
    header = next(line for line in text.splitlines() if line.strip().startswith("uav "))
    assert header.split()[:7] == ["uav", "reached", "plans", "missions", "epoch",
                                  "sep_flying_m", "sep_all_m"]
    row = next(line for line in text.splitlines() if line.strip().startswith("uav1 "))
    assert row.split()[5:7] == ["40.0", "25.0"]

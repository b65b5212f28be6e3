"""``sim`` keeps its promise at any speedup: a machine that does not keep up is said and stopped.

The agents report a late event loop (``loop_lag``), the vehicles' tracks show the simulated time
they skipped; past the limits the report fails, the live header says LAG, and a swarm that lags
before the go is refused (nothing flown).
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from agent.runtime.lag import REPORT_LAG_S, LoopLag
from agent.sim.report import AGENT_LAG_LIMIT_S, VEHICLE_LOST_LIMIT_S, timing_kept
from agent.sim.status import StatusBoard
from agent.sim.track import UavTrack


def _track(uav: str, times: list[float]) -> UavTrack:
    t = np.array(times)
    return UavTrack(uav, t, np.zeros((len(t), 3)))


def test_gaps_in_a_track_are_simulated_time_the_vehicle_lost() -> None:
    steady = _track("uav1", [0.1 * k for k in range(100)])
    skipped = _track("uav2", [*[0.1 * k for k in range(50)], 6.0, 6.1, 6.2])
    got = timing_kept([], {"uav1": steady, "uav2": skipped})
    assert got["vehicle_time_lost_s"] == pytest.approx(1.1, abs=1e-6)
    assert got["vehicle_time_lost_by_uav_s"] == {"uav2": pytest.approx(1.1, abs=1e-6)}
    assert not got["kept_up"] and VEHICLE_LOST_LIMIT_S < 1.1
    assert timing_kept([], {"uav1": steady})["kept_up"]


def test_a_late_agent_loop_fails_the_run_unless_sim_froze_that_agent() -> None:
    late = [{"kind": "loop_lag", "observer": "uav3", "lag_s": AGENT_LAG_LIMIT_S + 0.5}]
    assert not timing_kept(late, {})["kept_up"]
    assert timing_kept(late, {}, frozen=["uav3"])["kept_up"]
    small = [{"kind": "loop_lag", "observer": "uav3", "lag_s": AGENT_LAG_LIMIT_S - 0.1}]
    assert timing_kept(small, {})["kept_up"]


def test_the_live_board_says_lag_and_stops_keeping_up() -> None:
    board = StatusBoard()
    board.add("uav1")
    assert board.keeps_up() and board.lag_text() == ""
    board.on_event({"kind": "loop_lag", "observer": "uav1", "lag_s": AGENT_LAG_LIMIT_S + 0.2})
    assert not board.keeps_up() and "LAG: agent loop" in board.lag_text()
    frozen = StatusBoard()
    frozen.set_fate("uav2", "frozen")
    frozen.set_fate("uav2", None)  # thawed: it reports the pause now
    frozen.on_event({"kind": "loop_lag", "observer": "uav2", "lag_s": 30.0})
    assert frozen.keeps_up()


async def test_a_blocked_event_loop_is_reported_with_its_lag() -> None:
    seen: list[float] = []
    task = asyncio.create_task(LoopLag(seen.append).run())
    await asyncio.sleep(0.3)
    time.sleep(0.6)  # the loop cannot run: every timer of an agent would be this late
    deadline = time.monotonic() + 5.0
    while not seen and time.monotonic() < deadline:
        await asyncio.sleep(0.1)
    task.cancel()
    assert seen and seen[0] >= 0.5 > REPORT_LAG_S

"""The live status of ``sim``: incremental tails, progress along a plan, the per-UAV lines."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from agent.sim.status import (
    EventTail,
    StatusBoard,
    StatusRenderer,
    TailReader,
    TrackTail,
    progress_along,
)


def test_tail_returns_only_complete_new_lines(tmp_path: Path) -> None:
    p = tmp_path / "f"
    tail = TailReader(p)
    assert tail.read_lines() == []  # not there yet
    p.write_text("one\ntw")
    assert tail.read_lines() == ["one"]
    with p.open("a") as fh:
        fh.write("o\nthree\n")
    assert tail.read_lines() == ["two", "three"]
    assert tail.read_lines() == []


def test_event_tail_skips_garbage(tmp_path: Path) -> None:
    p = tmp_path / "e.jsonl"
    p.write_text(
        json.dumps({"t_s": 1.0, "kind": "go", "observer": "uav1"}) + "\nnot json\n[1]\n"
        + json.dumps({"kind": "no time"}) + "\n"
    )  # fmt: skip
    assert [e["kind"] for e in EventTail(p).poll()] == ["go"]


def test_track_tail_keeps_the_latest_sample(tmp_path: Path) -> None:
    p = tmp_path / "t.csv"
    p.write_text("t_s,uav,lat,lon,alt_m\n0.0,uav1,47.0,8.0,488.0\n0.2,uav1,47.1,8.1,489.0\n")
    tail = TrackTail(p, "uav1")
    row = tail.poll()
    assert row is not None and row.t_s == 0.2 and row.lat == "47.1"
    with p.open("a") as fh:
        fh.write("0.4,uav1,47.2,8.2,4")  # torn
    assert tail.poll() is row


@pytest.mark.parametrize(
    ("pos", "want"),
    [((0.0, 0.0), 0.0), ((50.0, 3.0), 0.25), ((100.0, 50.0), 0.75), ((120.0, 120.0), 1.0)],
)
def test_progress_along_an_l_shaped_plan(pos: tuple[float, float], want: float) -> None:
    plan = [[0.0, 0.0, 30.0], [100.0, 0.0, 30.0], [100.0, 100.0, 30.0]]
    assert progress_along(plan, pos) == pytest.approx(want)


def test_board_lines_show_state_channel_progress_nearest_and_epoch() -> None:
    board = StatusBoard()
    for u in ("uav1", "uav2", "uav10"):
        board.add(u)
    board.on_event({"t_s": 1, "kind": "epoch", "observer": "uav1", "epoch": 2, "members": []})
    board.on_event({"t_s": 1, "kind": "allocation", "observer": "uav1", "epoch": 2,
                    "digest": "x", "channel": "top"})  # fmt: skip
    board.on_event({"t_s": 2, "kind": "plan", "observer": "uav1", "uav": "uav1", "epoch": 2,
                    "channel": "top", "waypoints_enu": [[0, 0, 30], [100, 0, 30]]})  # fmt: skip
    board.on_event({"t_s": 2, "kind": "mission_accepted", "observer": "uav1", "uav": "uav1",
                    "epoch": 2})  # fmt: skip
    board.on_event({"t_s": 2, "kind": "plan", "observer": "uav2", "uav": "uav1"})  # not its own
    board.set_position("uav1", (40.0, 0.0, 30.0))
    board.set_position("uav2", (40.0, 30.0, 30.0))
    board.set_position("uav10", (40.0, -100.0, 30.0))
    board.set_fate("uav10", "frozen")
    lines = board.lines()
    assert [ln.split()[0] for ln in lines] == ["uav1", "uav2", "uav10"]  # natural order
    one = lines[0].split()
    assert one[1:4] == ["flying", "top", "40%"]
    assert "30.0" in lines[0] and "uav2" in lines[0] and lines[0].endswith("epoch 2")
    assert lines[1].split()[1] == "starting"
    assert lines[2].split()[1] == "frozen"


def test_renderer_redraws_in_place_on_a_tty_and_throttles_plain_output() -> None:
    tty = io.StringIO()
    r = StatusRenderer(tty, tty=True)
    r.draw("h", ["a", "b"], 0.0)
    r.draw("h", ["a", "b"], 0.1)
    assert tty.getvalue().count("\x1b[3F") == 1  # moved up over header + 2 lines once
    plain = io.StringIO()
    r = StatusRenderer(plain, tty=False, plain_interval_s=5.0)
    for k in range(10):
        r.draw("h", ["a"], k * 1.0)
    assert plain.getvalue().count("h\n") == 2 and "\x1b" not in plain.getvalue()

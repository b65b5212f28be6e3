"""The pure parts of the scale and soak benchmarks: /proc parsing, idle windows, the soak plan.

The benchmarks themselves run whole swarms for minutes; these checks keep their arithmetic and
their generated mission and fault schedule honest in seconds.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from agent.mission.config import load_mission
from agent.sim.faults import build_schedule, parse_fault
from bench.idle import idle_mission
from bench.procstat import (
    ProcSample,
    cpu_fraction,
    idle_windows,
    parse_cmdline,
    parse_stat_cpu_ticks,
    parse_status,
    parse_task_stat,
    sample,
    thread_cpu,
    thread_group,
)
from bench.soak import fault_args, soak_mission, stability
from bench.watch import ROOT


def test_own_process_is_read_from_proc() -> None:
    s = sample(os.getpid(), 0.0)
    assert s is not None
    assert s.rss_kb > 1000 and s.threads >= 1 and s.fds >= 3 and s.cpu_s > 0


def test_stat_with_spaces_in_the_name_and_status_fields() -> None:
    stat = "123 (a b) c) S 1 1 1 0 -1 4194560 100 0 0 0 250 50 0 0 20 0 3 0 1 2 3"
    assert parse_stat_cpu_ticks(stat) == 300
    assert parse_status("Name:\tx\nVmRSS:\t  8192 kB\nThreads:\t7\n") == (8192, 7)


def test_only_this_runs_agents_are_recognised() -> None:
    argv = ["python", "-m", "agent", "run", "--id", "uav3", "--events", "/tmp/run-a/events.jsonl",
            "--clock-epoch", "100.5", "--speedup", "2"]
    raw = b"\0".join(a.encode() for a in argv) + b"\0"
    found = parse_cmdline(7, raw, "/tmp/run-a")
    assert found is not None and (found.uav, found.clock_epoch, found.speedup) == ("uav3", 100.5, 2)
    assert parse_cmdline(7, raw, "/tmp/run-b") is None
    assert parse_cmdline(7, raw.replace(b"run", b"sim"), "/tmp/run-a") is None


def test_idle_is_waiting_holding_arrived_minus_rounds() -> None:
    ev = [
        {"t_s": 0.0, "kind": "member_joined", "uav": "u1", "observer": "u1"},
        {"t_s": 10.0, "kind": "go", "observer": "u1"},
        {"t_s": 20.0, "kind": "airborne", "observer": "u1"},
        {"t_s": 25.0, "kind": "epoch", "epoch": 1, "observer": "u1"},
        {"t_s": 26.0, "kind": "mission_accepted", "epoch": 1, "observer": "u1"},
        {"t_s": 60.0, "kind": "target_reached", "observer": "u1"},
        {"t_s": 70.0, "kind": "epoch", "epoch": 2, "observer": "u1"},
        {"t_s": 72.0, "kind": "plan", "epoch": 2, "observer": "u1"},
        {"t_s": 5.0, "kind": "epoch", "epoch": 9, "observer": "u2"},  # someone else's
    ]
    windows = idle_windows(ev, "u1", lambda t: t, end_wall_s=100.0, busy_margin_s=1.0)
    assert windows == [(0.0, 10.0), (20.0, 24.0), (60.0, 69.0), (73.0, 100.0)]
    samples = [ProcSample(float(t), 1, 1, 1, t / 100) for t in range(0, 101, 5)]
    frac, covered = cpu_fraction(samples, windows)
    assert covered == 40.0 and abs(frac - 0.01) < 1e-9  # (0,10), (60,65), (75,100)


def test_soak_mission_and_schedule_are_valid_for_the_sim(tmp_path: Path) -> None:
    path = tmp_path / "soak.yaml"
    path.write_text(soak_mission(10))
    mission = load_mission(path)
    assert len(mission.fleet) == 10
    route_m = mission.target_area.center[0] - mission.start_area.center[0]
    assert route_m / mission.scene.speed_m_s > 600
    args = fault_args(10, 60)
    faults = [parse_fault(k.removeprefix("--"), v)  # type: ignore[arg-type]
              for k, v in zip(args[::2], args[1::2], strict=True)]
    schedule = build_schedule(faults, {u.id: u.start for u in mission.fleet},
                              mission.start_area.center, mission.start_area.radius_m,
                              mission.scene.safe_distance_m)
    kinds = [f.kind for f in schedule]
    assert kinds.count("join") == 9 and kinds.count("kill-uav") + kinds.count("kill-agent") == 9
    assert not {f.uav for f in schedule} & {f"uav{i}" for i in range(1, 6)}
    assert max(f.at_s for f in schedule) < 600


def test_stability_compares_fds_at_equal_membership() -> None:
    samples = [ProcSample(float(t), 80_000 + (t % 2) * 1000, 12, 40 + (t >= 5), 0.0)
               for t in range(10)]
    live = {float(t): 10 + (t >= 5) for t in range(10)}  # the extra fd came with a peer
    st = stability(samples, live, warmup_end_s=2.0)
    assert st is not None and st.fd_growth == 0 and st.threads == (12, 12, 12)
    assert st.thread_growth == 0
    assert abs(st.rss_spread - 1000 / 80_000) < 1e-3
    live_flat = dict.fromkeys(live, 10)
    grown = stability(samples, live_flat, warmup_end_s=2.0)
    assert grown is not None and grown.fd_growth == 1


def test_threads_are_grouped_by_who_they_work_for() -> None:
    stat = "456 (rx-1) S 1 1 1 0 -1 4194560 100 0 0 0 7 3 0 0 20 0 3 0 1 2 3"
    assert parse_task_stat(stat) == ("rx-1", 10)
    assert thread_group(456, 456, "python") == "main"
    assert [thread_group(456, 457, n) for n in ("tx-0", "acc-0", "python", "asyncio_0")] == [
        "zenoh", "zenoh", "mavsdk", "mavsdk"]
    mine = thread_cpu(os.getpid())
    assert mine.get("main", 0.0) > 0.0 and set(mine) <= {"main", "zenoh", "mavsdk"}


def test_the_idle_mission_never_launches_and_still_validates(tmp_path: Path) -> None:
    base = yaml.safe_load((ROOT / "mission_configs" / "swarm-20.yaml").read_text())
    m = idle_mission(base, 3)
    assert [u["id"] for u in m["fleet"]] == ["uav1", "uav2", "uav3", "absent"]
    assert m["agent"]["min_fleet"] == 4 and m["agent"]["launch_wait_s"] >= 3600
    path = tmp_path / "idle.yaml"
    path.write_text(yaml.safe_dump(idle_mission(base, 20), sort_keys=False))
    assert len(load_mission(path).fleet) == 21

"""``swarmplan sim``: a whole swarm on one machine, on loopback, with faults on demand.

One vehicle simulator (``python -m sitl.vehicle``) and one agent (``python -m agent run``) per
UAV of the mission's fleet, each in its own process group with its output in a log file. Each
vehicle takes fault commands on its own UDP control port (``--control-port``). Every agent
listens on its own TCP endpoint and connects to every other agent's (a full mesh of explicit
endpoints, no multicast). All share one clock: ``t_s = speedup * (time.time() - clock_epoch)``.

Sequence: launch vehicles, launch agents, wait until every agent has seen every other fleet UAV
join, give the go (``python -m agent go``, repeated while not every agent reports ``go``), run the
fault schedule (times after the go; vehicle faults go to the vehicle's control port, and a
``hostile`` fault runs :mod:`agent.sim.hostile` against every live agent), redraw the live status,
and stop when every live UAV has reached its target (its own ``target_reached`` event after its
latest plan AND the ground truth
within :data:`agent.sim.report.TARGET_TOLERANCE_M` of that plan's target; a vehicle whose agent is
gone or frozen must have arrived by ground truth too, or come to rest for :data:`SETTLED_S`) and
no fault is pending, when ``duration_s`` has passed, or when the machine does not keep up with
the speedup (``agent.sim.report.timing_kept``; before the go that refuses the flight). Then
every process is stopped (see :mod:`agent.sim.procs`) and the files are read into the report.

A joining UAV gets a new vehicle at a free spot of the start area (chosen when the schedule is
checked) and an agent with no extra flags: its id is not in the mission's fleet, and like a real
UAV it takes its start from its vehicle's telemetry. It connects to the live agents' endpoints.

What ``sim`` relies on from the agent runtime (API.md, "Agent runtime <-> sim orchestrator"):

* flags ``run --mission M --id ID --vehicle udpin://127.0.0.1:P --listen EP --connect EP...
  --events F --clock-epoch T --speedup K``, and ``go MISSION --connect EP...``;
* events, one JSON object per line, flushed per line, ``t_s`` on the shared clock, ``observer``
  the writing agent: ``member_joined`` for every peer it sees (the go waits for a full mesh),
  ``go``, ``epoch`` (``epoch``, ``members``), ``allocation`` (``epoch``, ``digest``, ``channel``),
  ``plan`` for its own UAV (``uav``, ``epoch``, ``waypoints_enu``, ``target_enu``, ...),
  ``mission_accepted`` (``uav``, ``epoch``), ``target_reached`` (``uav``), ``member_lost``;
* an agent whose id is not in the mission's fleet (a joiner) runs like any other.
"""

from __future__ import annotations

import logging
import math
import shutil
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import pymap3d

from agent.errors import SimFailure, SimInterrupted
from agent.sim.faults import VEHICLE_KINDS, Fault
from agent.sim.liveview import listening, watch_argv, watch_url
from agent.sim.member import SimUav
from agent.sim.mission import MissionView
from agent.sim.options import SimOptions, SimOutcome
from agent.sim.procs import (
    ManagedProcess,
    PortPool,
    Supervisor,
    failure_text,
    signals_raise,
    tail_text,
)
from agent.sim.px4 import launch_px4, px4_clocks
from agent.sim.report import (
    FaultRecord,
    UavFate,
    build_report,
    read_events,
    uav_finished,
)
from agent.sim.status import EventTail, StatusBoard, StatusRenderer, TrackTail
from agent.sim.summary import print_summary
from agent.sim.track import TrackRow, merge_tracks, read_track_rows, tracks_enu, write_track_csv
from agent.swarm.keys import id_order_key

__all__ = ["run_sim"]

log = logging.getLogger("agent.sim.orchestrator")

POLL_S = 0.1
GO_ATTEMPTS = 3
GO_WAIT_S = 5.0
SETTLED_MOVE_M = 0.5
CONTROL_TIMEOUT_S = 1.0
"""Wall-clock limit for a vehicle's answer on its control port [s]."""
LINK_DOWN_S = 3600.0
"""``link-down`` silences the vehicle this long; ``link-up`` ends it [s, wall]."""
_VEHICLE_COMMANDS = {
    "link-down": f"silence {LINK_DOWN_S:g}",
    "link-up": "silence 0",
    "reject-upload": "reject-upload",
    "timeout-upload": "timeout-upload",
}
SETTLED_S = 10.0
END_SETTLE_S = 5.0
"""The run ends once every UAV has been done this long [sim s]: braking from 10 m/s at 3 m/s^2
takes 3.3 s."""
"""A vehicle without a running agent that moved less than SETTLED_MOVE_M for this long
(sim clock) [s] has finished what it will do: the run need not wait for it."""


class _Run:
    """State of one run; :func:`run_sim` is its only user."""

    def __init__(self, opts: SimOptions, mission: MissionView, work_dir: Path, out: TextIO):
        self.opts = opts
        self.mission = mission
        self.work_dir = work_dir
        self.out = out
        self.ports = PortPool()
        self.clock_epoch = time.time()
        self.uavs: dict[str, SimUav] = {}
        self.board = StatusBoard()
        self.renderer = StatusRenderer(sys.stderr, tty=sys.stderr.isatty())
        self.fault_records: list[FaultRecord] = []
        self.unexpected: list[str] = []
        self.go_wall: float | None = None
        self._go_proc: ManagedProcess | None = None
        self.watch: ManagedProcess | None = None
        """``--watch``: the live view's process."""
        self._go_attempts = 0
        self._go_started = 0.0
        self._go_done = False
        self.pending = list(opts.faults)

    def sim_t(self, wall: float | None = None) -> float:
        return self.opts.speedup * ((time.time() if wall is None else wall) - self.clock_epoch)

    # ------------------------------------------------------------------ launching

    def _new_uav(self, uav: str, start: tuple[float, float], joined: bool) -> SimUav:
        slot = SimUav(
            uav=uav,
            sysid=len(self.uavs) + 1,
            start=start,
            udp_port=self.ports.udp(),
            zenoh_port=self.ports.tcp(),
            control_port=self.ports.udp(),
            events_path=self.work_dir / f"events-{uav}.jsonl",
            track_path=self.work_dir / f"track-{uav}.csv",
            joined=joined,
        )
        slot.event_tail = EventTail(slot.events_path)
        slot.track_tail = TrackTail(slot.track_path, uav)
        self.uavs[uav] = slot
        self.board.add(uav)
        return slot

    def _launch_vehicle(self, sup: Supervisor, u: SimUav) -> None:
        lat, lon, alt = pymap3d.enu2geodetic(u.start[0], u.start[1], 0.0, *self.mission.origin)
        if self.opts.px4 is not None:
            taken = [p.px4_instance for p in self.uavs.values() if p.px4_instance is not None]
            u.px4_instance, u.vehicle, u.relay = launch_px4(
                sup, self.opts.px4, self.opts.python, u.uav, (float(lat), float(lon), float(alt)),
                taken, self.work_dir, self.opts.speedup, self.clock_epoch, u.udp_port,
                u.control_port, u.track_path)
            return
        argv = [
            self.opts.python, "-m", "sitl.vehicle",
            "--port", str(u.udp_port),
            "--sysid", str(u.sysid),
            "--home", f"{float(lat):.8f},{float(lon):.8f},{float(alt):.2f}",
            "--speedup", f"{self.opts.speedup:g}",
            "--clock-epoch", f"{self.clock_epoch:.6f}",
            "--uav", u.uav,
            "--track", str(u.track_path),
            "--control-port", str(u.control_port),
        ]  # fmt: skip
        if self.opts.wind is not None:  # the simulator takes where the wind comes from
            speed, towards_deg = self.opts.wind
            argv += ["--wind", f"{speed:g}@{(towards_deg + 180.0) % 360.0:g}"]
        u.vehicle = sup.start(f"vehicle {u.uav}", argv, f"vehicle-{u.uav}.log")

    def _launch_agent(self, sup: Supervisor, u: SimUav, peers: Sequence[SimUav]) -> None:
        argv = [
            self.opts.python, "-m", "agent", "run",
            "--mission", str(self.opts.mission_path.resolve()),
            "--id", u.uav,
            "--vehicle", f"udpin://127.0.0.1:{u.udp_port}",
            "--listen", u.endpoint,
        ]  # fmt: skip
        for p in peers:
            if p is not u:
                argv += ["--connect", p.endpoint]
        argv += [
            "--events", str(u.events_path),
            "--clock-epoch", f"{self.clock_epoch:.6f}",
            "--speedup", f"{self.opts.speedup:g}",
        ]  # fmt: skip
        skew = dict(self.opts.clock_skew_s).get(u.uav)
        if skew is not None:
            argv += ["--clock-skew-s", f"{skew:g}"]
        u.agent = sup.start(f"agent {u.uav}", argv, f"agent-{u.uav}.log")

    def launch_fleet(self, sup: Supervisor) -> None:
        fleet = [
            self._new_uav(uid, start, joined=False) for uid, start in self.mission.fleet.items()
        ]
        if self.opts.watch_port is not None:  # first: the go waits for it (sim.liveview)
            self.watch = sup.start("watch", watch_argv(
                self.opts.python, self.opts.mission_path, self.opts.watch_port,
                [u.endpoint for u in fleet], self.opts.speedup, self.clock_epoch), "watch.log")
        for u in fleet:
            self._launch_vehicle(sup, u)
        for u in fleet:
            self._launch_agent(sup, u, fleet)

    # ------------------------------------------------------------------ polling

    def poll(self) -> None:
        """Read new events and samples; notice processes that died on their own."""
        for u in self.uavs.values():
            assert u.event_tail is not None and u.track_tail is not None
            for ev in u.event_tail.poll():
                u.events.append(ev)
                self.board.on_event(ev)
            row = u.track_tail.poll()
            if row is not None and u.vehicle_fate == "running":
                enu = self._enu(row)
                self.board.set_position(u.uav, enu)
                if u.anchor is None or math.dist(enu, u.anchor) > SETTLED_MOVE_M:
                    u.anchor, u.moved_t_s = enu, row.t_s
                u.last_t_s = row.t_s
            if self.opts.px4 is None:  # PX4 keeps its own clock (its rate: the report's px4)
                self.board.vehicle_lost_s = max(self.board.vehicle_lost_s, u.track_tail.lost_s)
            self._check_exits(u)

    def close_tails(self) -> None:
        for u in self.uavs.values():
            for tail in (u.event_tail, u.track_tail):
                if tail is not None:
                    tail.close()

    def _enu(self, row: TrackRow) -> tuple[float, float, float]:
        e, n, up = pymap3d.geodetic2enu(
            float(row.lat), float(row.lon), float(row.alt_m), *self.mission.origin
        )
        return (float(e), float(n), float(up))

    def _check_exits(self, u: SimUav) -> None:
        for proc, role in ((u.agent, "agent"), (u.vehicle, "vehicle"), (u.relay, "vehicle")):
            if proc is None or proc.expected_exit or proc.running():
                continue
            proc.expected_exit = True  # report once
            code = proc.popen.returncode
            msg = f"{proc.name} exited on its own (code {code}); log {proc.log_path}"
            self.unexpected.append(msg)
            log.warning("%s", msg)
            if role == "agent":
                u.agent_fate = "crashed"
                self.board.set_fate(u.uav, "crashed")
            else:
                u.vehicle_fate = "crashed"
                self.board.set_fate(u.uav, "lost")
                self.board.set_position(u.uav, None)

    def draw(self, phase: str, force: bool = False) -> None:
        if self.opts.quiet or not (force or self.renderer.due(time.time())):
            return
        t_go = 0.0 if self.go_wall is None else time.time() - self.go_wall
        done = len(self.opts.faults) - len(self.pending)
        header = (
            f"[{self.mission.name}] {phase}  sim t={self.sim_t():7.1f} s  "
            f"wall {t_go:6.1f} s since go  x{self.opts.speedup:g}  "
            f"faults {done}/{len(self.opts.faults)}"
        )
        header += self.board.lag_text()
        self.renderer.draw(header, self.board.lines(), time.time())

    # ------------------------------------------------------------------ start and go

    def wait_present(self) -> None:
        """Until every fleet agent has seen every other fleet UAV join."""
        deadline = time.monotonic() + self.opts.start_timeout_s
        fleet = set(self.mission.fleet)
        while True:
            self.poll()
            if self.unexpected:
                raise SimFailure(self._failure_text("a process died while the swarm started"))
            missing = {u.uav: fleet - {u.uav} - self._seen_joined(u) for u in self.uavs.values()}
            watching = self.watch is None or not self.watch.running() or listening(
                self.opts.watch_port or 0)  # a watch that died does not hold the flight up
            if not any(missing.values()) and watching:
                return
            if time.monotonic() > deadline:
                detail = "; ".join([f"{k} misses {sorted(v)}" for k, v in missing.items() if v]
                                   + ([] if watching else ["the live view is not listening"]))
                raise SimFailure(
                    self._failure_text(
                        f"agents did not all meet within {self.opts.start_timeout_s:g} s: {detail}"
                    )
                )
            self.draw("starting")
            time.sleep(POLL_S)

    @staticmethod
    def _seen_joined(u: SimUav) -> set[str]:
        return {str(e.get("uav")) for e in u.events if e.get("kind") == "member_joined"}

    def give_go(self, sup: Supervisor) -> None:
        """Start the go (``swarmplan go``, as an operator gives it); the fault clock starts
        now."""
        if self.go_wall is None and not self.board.keeps_up():
            raise SimFailure(f"refused x{self.opts.speedup:g}: this machine does not keep up "
                             f"with it before the go ({self.board.lag_text().strip()}): nothing "
                             "was flown; rerun with a lower --speedup")
        argv = [self.opts.python, "-m", "agent", "go", str(self.opts.mission_path.resolve())]
        for u in self.uavs.values():
            argv += ["--connect", u.endpoint]
        self._go_proc = sup.start("go", argv, "go.log")
        self._go_proc.expected_exit = True
        self._go_attempts += 1
        self._go_started = time.monotonic()
        if self.go_wall is None:
            self.go_wall = time.time()

    def retry_go(self, sup: Supervisor) -> None:
        """Give the go again while some fleet agent has not reported it (a put may be lost).

        Never blocks the flight: agents that launch by themselves once the fleet is present
        need no go at all, so after :data:`GO_ATTEMPTS` tries this only logs.
        """
        if self._go_done or self._go_proc is None:
            return
        fleet = [u for u in self.uavs.values() if not u.joined and u.agent_live()]
        if all(any(e.get("kind") == "go" for e in u.events) for u in fleet):
            self._go_done = True
        elif self._go_proc.running() or time.monotonic() - self._go_started < GO_WAIT_S:
            return
        elif self._go_proc.popen.returncode:
            self._go_done = True  # a broken go command will not mend itself
            log.warning(
                "the go command failed (exit %s):\n%s",
                self._go_proc.popen.returncode,
                tail_text(self._go_proc.log_path, 5),
            )
        elif self._go_attempts >= GO_ATTEMPTS:
            self._go_done = True
            log.warning("not every agent reported the go; see %s", self._go_proc.log_path)
        else:
            self.give_go(sup)

    # ------------------------------------------------------------------ faults

    def fire_due(self, sup: Supervisor) -> None:
        assert self.go_wall is not None
        while self.pending and time.time() >= self.go_wall + self.pending[0].at_s:
            self._fire(sup, self.pending.pop(0))

    def _fire(self, sup: Supervisor, f: Fault) -> None:
        assert self.go_wall is not None
        wall = time.time()
        t_s = self.sim_t(wall)
        if f.kind == "join":
            assert f.start is not None
            u = self._new_uav(f.uav, f.start, joined=True)
            self._launch_vehicle(sup, u)
            self._launch_agent(sup, u, [p for p in self.uavs.values() if p.agent_live()])
        elif f.kind == "slow":
            self._control(self.uavs[f.uav], f"speed-factor {f.factor:g}")
        elif f.kind in VEHICLE_KINDS:
            self._control(self.uavs[f.uav], _VEHICLE_COMMANDS[f.kind])
        elif f.kind == "hostile":
            self._hostile(sup, f.uav)
        else:
            u = self.uavs[f.uav]
            assert u.agent is not None
            if f.kind in ("kill-agent", "kill-uav"):
                sup.kill(u.agent)
                u.agent_fate = "killed"
                self.board.set_fate(u.uav, "killed")
                if f.kind == "kill-uav" and u.vehicle is not None:
                    sup.kill(u.vehicle)
                    if u.relay is not None:
                        sup.kill(u.relay)
                    u.vehicle_fate = "killed"
                    self.board.set_fate(u.uav, "lost")
                    self.board.set_position(u.uav, None)
            elif f.kind == "freeze":
                sup.signal(u.agent, signal.SIGSTOP)
                u.agent_fate = "frozen"
                self.board.set_fate(u.uav, "frozen")
            else:  # thaw
                sup.signal(u.agent, signal.SIGCONT)
                u.agent_fate = "running"
                self.board.set_fate(u.uav, None)
        survivors = tuple(
            sorted(
                p.uav
                for p in self.uavs.values()
                if p.agent_live() and (p.uav != f.uav or f.kind in ("join", "thaw"))
            )
        )
        self.fault_records.append(
            FaultRecord(f.kind, f.uav, t_s, survivors, after_go_wall_s=wall - self.go_wall)
        )
        log.info("fault %s %s at sim t=%.2f s", f.kind, f.uav, t_s)

    def _control(self, u: SimUav, command: str) -> None:
        """Send a fault command to ``u``'s vehicle; an unanswered one is a problem of the run."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(CONTROL_TIMEOUT_S)
            try:
                sock.sendto(command.encode(), ("127.0.0.1", u.control_port))
                reply = sock.recv(512).decode(errors="replace").strip()
            except OSError as exc:
                reply = f"no answer ({exc})"
        if reply != "ok":
            msg = f"vehicle {u.uav}: control command {command!r} failed: {reply}"
            self.unexpected.append(msg)
            log.warning("%s", msg)

    def _hostile(self, sup: Supervisor, uav: str) -> None:
        """A rogue session speaking on ``uav``'s keys (:mod:`agent.sim.hostile`)."""
        live = [u for u in self.uavs.values() if u.agent_live()]
        epochs = [int(e["epoch"]) for u in live for e in u.events
                  if e.get("kind") == "epoch" and isinstance(e.get("epoch"), int)]
        others = sorted((u.uav for u in live if u.uav != uav), key=id_order_key)
        argv = [
            self.opts.python, "-m", "agent.sim.hostile", self.mission.name, uav,
            "--epoch", str(max(epochs, default=1)),
            "--other", others[0] if others else uav,
        ]  # fmt: skip
        for u in live:
            argv += ["--connect", u.endpoint]
        proc = sup.start(f"hostile {uav}", argv, f"hostile-{uav}-{len(self.fault_records)}.log")
        proc.expected_exit = True

    # ------------------------------------------------------------------ the end

    def arrived(self, u: SimUav) -> bool:
        settled = u.anchor is not None and u.last_t_s - u.moved_t_s >= SETTLED_S
        return uav_finished(
            u.events, u.uav, self.board.uavs[u.uav].position, u.agent_live(), settled
        )

    def all_done(self) -> bool:
        if self.pending:
            return False
        flying = [u for u in self.uavs.values() if u.vehicle_fate == "running"]
        return all(self.arrived(u) for u in flying)

    def fly(self, sup: Supervisor) -> str:
        assert self.go_wall is not None
        end = self.go_wall + self.opts.duration_s
        done_since: float | None = None
        while True:
            self.fire_due(sup)
            self.poll()
            self.retry_go(sup)
            self.draw("flying")
            # Done for END_SETTLE_S of sim time on end: a vehicle that reached its target
            # at speed is still braking past it, and the report judges where it comes to rest.
            if not self.all_done():
                done_since = None
            elif done_since is None:
                done_since = time.time()
            elif (time.time() - done_since) * self.opts.speedup >= END_SETTLE_S:
                return "all_reached"
            if time.time() >= end:
                return "duration"
            if not self.board.keeps_up():  # clocks drifted apart: stopped, not flown on
                return "lag"
            nxt = self.go_wall + self.pending[0].at_s if self.pending else math.inf
            time.sleep(max(0.0, min(POLL_S, nxt - time.time())))

    def _failure_text(self, what: str) -> str:
        return failure_text(what, [p for u in self.uavs.values() for p in (u.vehicle, u.agent)])

    # ------------------------------------------------------------------ outputs

    def collect(
        self, ended: str, wall_s: float, failure: SimFailure | None = None
    ) -> dict[str, Any]:
        """Read the finished files (processes are stopped) into the report; write outputs."""
        events: list[dict[str, Any]] = []
        rows: list[list[TrackRow]] = []
        for u in self.uavs.values():
            events.extend(read_events(u.events_path))
            rows.append(read_track_rows(u.track_path, u.uav))
        merged = merge_tracks(rows)
        tracks = tracks_enu(merged, self.mission.origin)
        fates = {u.uav: UavFate(u.agent_fate, u.vehicle_fate, u.joined) for u in self.uavs.values()}
        report = build_report(
            mission=self.mission.name,
            safe_distance_m=self.mission.safe_distance_m,
            speedup=self.opts.speedup,
            events=events,
            faults=self.fault_records,
            tracks=tracks,
            threats=self.mission.threats,
            fates=fates,
            ended=ended,
            wall_s=wall_s,
            unexpected_exits=self.unexpected,
            vehicle_clocks=self.opts.px4 is None,
        )
        if self.opts.px4 is not None:
            report["px4"] = px4_clocks(self.work_dir, {u.uav: u.px4_instance for u in
                                                       self.uavs.values() if u.relay is not None})
        if ended == "interrupted":
            report["summary"]["ok"] = False
            report["summary"]["problems"].append("interrupted before the end")
        if failure is not None:
            report["summary"]["ok"] = False
            report["summary"]["problems"].append(str(failure).splitlines()[0])
        if self.opts.track is not None:
            write_track_csv(self.opts.track, merged)
        if self.opts.report is not None:
            import json

            self.opts.report.write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
        if self.opts.png is not None:
            from agent.sim.plot import draw_sim

            draw_sim(self.opts.png, self.mission, report, tracks)
        return report


def run_sim(opts: SimOptions, mission: MissionView, out: TextIO = sys.stdout) -> SimOutcome:
    """Run the swarm, always stop every process, write the outputs; return the exit code.

    Ctrl-C, SIGTERM and SIGHUP stop the run early: processes are stopped, outputs written,
    exit code 1.

    Raises:
        SimFailure: the swarm could not be started (the message carries the logs' tails); the
            report is written all the same, with ``summary.ended`` "start_failed".
    """
    if opts.watch_port is not None:
        print(f"live view: {watch_url(opts.watch_port)}", file=out, flush=True)
    keep = opts.logs is not None
    work_dir = (
        opts.logs if opts.logs is not None else Path(tempfile.mkdtemp(prefix="swarmplan-sim-"))
    )
    work_dir.mkdir(parents=True, exist_ok=True)
    run = _Run(opts, mission, work_dir, out)
    ended = "error"
    started = time.monotonic()
    interrupted: BaseException | None = None
    failure: SimFailure | None = None
    ok = False
    try:
        with signals_raise(), Supervisor(work_dir) as sup:
            try:
                run.launch_fleet(sup)
                run.wait_present()
                run.give_go(sup)
                ended = run.fly(sup)
            except (KeyboardInterrupt, SimInterrupted) as exc:
                ended, interrupted = "interrupted", exc
            except SimFailure as exc:
                ended, failure = "start_failed", exc
            finally:
                run.draw("stopping", force=True)
                run.renderer.done()
                run.close_tails()
        report = run.collect(ended, time.monotonic() - started, failure)
        ok = bool(report["summary"]["ok"])
        if failure is None:
            print_summary(out, report, work_dir if not ok or keep else None)
    finally:
        if not ok and not keep:
            print(f"logs kept in {work_dir}", file=sys.stderr)
        elif not keep:
            shutil.rmtree(work_dir, ignore_errors=True)
    if failure is not None:
        raise failure
    if interrupted is not None:
        log.info("interrupted by %r", interrupted)
    return SimOutcome(0 if ok else 1, report, work_dir)

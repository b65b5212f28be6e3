"""``swarmplan sim MISSION.yaml [options]``: the local swarm (see :mod:`agent.sim.orchestrator`).

Everything is checked before anything starts (mission, fault schedule, speedup, output
folders): bad input is exit code 2 with a message naming the option and the fix. Exit code 0
when every surviving UAV reached its target safely, 1 otherwise.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

from agent.sim.faults import FAULT_KINDS, Fault, FaultError, build_schedule, parse_fault
from agent.sim.liveview import DEFAULT_PORT

__all__ = ["add_arguments", "run"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of CONTRACTS.md, plus --logs and --start-timeout-s."""
    parser.add_argument("mission", type=Path, metavar="MISSION.yaml",
                        help="the mission; its fleet is the simulated swarm")
    parser.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        metavar="K",
        help="simulated clocks run K times faster than wall time (default 1)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=300.0,
        metavar="S",
        help="wall-clock limit of the flight after the go [s] (default 300)",
    )
    for kind, what in (
        ("kill-agent", "SIGKILL the agent; its vehicle keeps flying its last mission"),
        ("kill-uav", "SIGKILL the agent and its vehicle"),
        ("freeze", "SIGSTOP the agent: a silent peer"),
        ("thaw", "SIGCONT a frozen agent"),
        ("join", "a new UAV (new id) with vehicle and agent appears in the start area"),
        ("link-down", "the vehicle's MAVLink link goes silent (both ways) until --link-up"),
        ("link-up", "the vehicle's link comes back"),
        ("reject-upload", "the vehicle refuses its next mission upload (MISSION_ACK ERROR)"),
        ("timeout-upload", "the vehicle leaves its next mission upload unanswered"),
        ("hostile", "a rogue Zenoh session publishes stale, forged and malformed messages "
                    "on that UAV's keys"),
        ("slow", "a timing fault: from then on the vehicle flies F times its commanded speed "
                 "(F in 0.5..1.5, e.g. uav2=0.85@0)"),
    ):
        parser.add_argument(
            f"--{kind}",
            action="append",
            default=[],
            metavar="ID=F@T" if kind == "slow" else "ID@T",
            help=f"{what}; T wall-clock seconds after the go; repeatable",
        )
    parser.add_argument(
        "--wind", metavar="SPEED_M_S@HEADING_DEG", default=None,
        help="a timing fault: a steady wind on every simulated vehicle, blowing towards "
             "HEADING_DEG (clockwise from north), e.g. 4@90 (4 m/s towards the east)")
    parser.add_argument("--report", type=Path, metavar="F.json", help="write the run's report")
    parser.add_argument(
        "--track",
        type=Path,
        metavar="F.csv",
        help="write the merged ground-truth track t_s,uav,lat,lon,alt_m",
    )
    parser.add_argument(
        "--png",
        type=Path,
        metavar="F.png",
        help="draw planned paths, flown tracks, faults and replans",
    )
    parser.add_argument("--quiet", action="store_true", help="no live status, only the summary")
    parser.add_argument(
        "--watch", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
        help="serve the live view (swarmplan watch) beside the swarm on 127.0.0.1:PORT "
        "(default 8765); its URL is the first line printed",
    )
    parser.add_argument(
        "--clock-skew", action="append", default=[], metavar="ID=S",
        help="offset that agent's wall clock by S seconds (plans must not care); repeatable",
    )
    parser.add_argument(
        "--logs",
        type=Path,
        metavar="DIR",
        help="keep per-process logs, events and tracks here (default: a temporary "
        "directory, kept only when the run fails)",
    )
    parser.add_argument(
        "--px4", type=Path, metavar="BUILD",
        help="fly real PX4 SITL (SIH) instances from this px4_sitl_default build folder instead "
        "of the project's vehicle simulator (verification by hand; at most 10 UAVs; faults: "
        + ", ".join(PX4_FAULTS) + ")",
    )
    parser.add_argument(
        "--start-timeout-s",
        type=float,
        default=60.0,
        metavar="S",
        help="wall-clock limit for all agents to meet before the go (default 60)",
    )


def _bad(msg: str) -> int:
    print(f"swarmplan sim: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run(args: argparse.Namespace) -> int:
    """Check the input, run the swarm, print the summary; return the exit code."""
    from agent.errors import SimFailure
    from agent.sim.mission import SimInputError, load_mission_view
    from agent.sim.options import SimOptions
    from agent.sim.orchestrator import run_sim

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    for name in ("speedup", "duration", "start_timeout_s"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            return _bad(f"--{name.replace('_', '-')} {value:g}: must be a number > 0")
    for name in ("report", "track", "png"):
        out = getattr(args, name)
        if out is not None and not out.parent.resolve().is_dir():
            return _bad(f"--{name} {out}: folder {out.parent} does not exist; create it first")
    try:
        mission = load_mission_view(args.mission)
    except SimInputError as exc:
        return _bad(f"{args.mission}: invalid mission:\n{exc}")
    try:
        faults: list[Fault] = [
            parse_fault(kind, spec)
            for kind in FAULT_KINDS
            for spec in getattr(args, kind.replace("-", "_"))
        ]
        schedule = build_schedule(
            faults,
            mission.fleet,
            mission.start_center,
            mission.start_radius_m,
            mission.safe_distance_m,
        )
    except FaultError as exc:
        return _bad(str(exc))
    if args.px4 is not None:
        problem = _px4_problem(args.px4, faults, len(mission.fleet))
        if problem:
            return _bad(problem)
    wind = None
    if args.wind is not None:
        try:
            speed_s, heading_s = args.wind.split("@")
            wind = (float(speed_s), float(heading_s))
        except ValueError:
            wind = None
        if wind is None or not (0.0 <= wind[0] <= 15.0 and math.isfinite(wind[1])):
            return _bad(f"--wind {args.wind!r}: expected SPEED_M_S@HEADING_DEG with a speed "
                        "of 0..15 m/s, e.g. --wind 4@90")
        if args.px4 is not None:
            return _bad("--px4: --wind needs the project's vehicle simulator")
    if args.watch is not None and not 1 <= args.watch <= 65535:
        return _bad(f"--watch {args.watch}: a TCP port, 1..65535")
    try:
        skews = tuple(_parse_skew(s) for s in args.clock_skew)
    except ValueError as exc:
        print(f"swarmplan sim: --clock-skew {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    opts = SimOptions(
        mission_path=args.mission,
        speedup=args.speedup,
        duration_s=args.duration,
        faults=schedule,
        report=args.report,
        track=args.track,
        png=args.png,
        quiet=args.quiet,
        logs=args.logs,
        start_timeout_s=args.start_timeout_s,
        clock_skew_s=skews,
        watch_port=args.watch,
        px4=args.px4.resolve() if args.px4 is not None else None,
        wind=wind,
    )
    try:
        outcome = run_sim(opts, mission)
    except SimFailure as exc:
        print(f"swarmplan sim: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:  # a second Ctrl-C while the report was being written
        return EXIT_FAILURE
    return outcome.exit_code


PX4_FAULTS = ("kill-agent", "kill-uav", "freeze", "thaw", "join", "link-down", "link-up",
              "hostile")
"""What ``--px4`` can do to a real autopilot (the others need the project's simulator)."""


def _px4_problem(build: Path, faults: list[Fault], fleet: int) -> str | None:
    """Why ``--px4 build`` cannot fly this run, or None."""
    from agent.sim.px4 import MAX_INSTANCES

    if not (build / "bin" / "px4").exists() or not (build / "etc").is_dir():
        return (f"--px4 {build}: no bin/px4 and etc/ there; give a PX4 px4_sitl_default build "
                "folder (see sitl/README.md)")
    other = sorted({f.kind for f in faults} - set(PX4_FAULTS))
    if other:
        return f"--px4: {', '.join('--' + k for k in other)} need the project's vehicle simulator"
    joins = sum(f.kind == "join" for f in faults)
    if fleet + joins > MAX_INSTANCES:
        return f"--px4: {fleet + joins} UAVs; PX4 SITL gives at most {MAX_INSTANCES} instances"
    return None


def _parse_skew(text: str) -> tuple[str, float]:
    """``uav2=-3.5`` -> ("uav2", -3.5)."""
    uav, sep, value = text.partition("=")
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not sep or not uav or seconds != seconds or abs(seconds) > 3600:
        raise ValueError(f"{text!r}: expected ID=SECONDS, e.g. uav2=-3.5 (|S| <= 3600)")
    return uav, seconds

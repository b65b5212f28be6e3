"""Real PX4 SITL (SIH) vehicles for ``swarmplan sim --px4 BUILD``: verification by hand.

Nothing of PX4 ships with swarmplan: ``BUILD`` is a ``px4_sitl_default`` build folder made by
the user (its ``bin/px4`` and ``etc/``). Instance i runs in its own folder with its home at the
UAV's start; its API link sends to UDP 14540+i, where a :mod:`sitl.relay` forwards to the
agent and writes the ground truth from PX4's own GLOBAL_POSITION_INT. PX4's ports are fixed by
the instance number, so ``sim`` takes instances whose ports are free (at most ten: PX4 folds
the API ports of instances above 9 onto 14549).

Settings, the same as ``sitl/docker-compose.yml``'s ``px4`` profile: SIH quadx, default
parameters, ``PX4_SIM_SPEED_FACTOR`` from ``--speedup`` (1 for verification).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.sim.procs import ManagedProcess, Supervisor

__all__ = ["MAX_INSTANCES", "Px4Instance", "free_instances", "launch_px4", "px4_clocks",
           "px4_ports"]

MAX_INSTANCES = 10
"""PX4 gives instances 0-9 their own API port (14540 + i)."""


def px4_ports(instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(the UDP ports instance i binds, the ports it sends to) per PX4's px4-rc.mavlink."""
    i = instance
    binds = (14580 + i, 18570 + i, 14280 + i, 13030 + i, 19450 + i)
    sends = (14540 + i,)
    return binds, sends


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def free_instances(count: int, taken: Sequence[int] = ()) -> list[int]:
    """``count`` instance numbers whose ports are all free now; ValueError if too few."""
    out = [i for i in range(MAX_INSTANCES) if i not in taken
           and all(_udp_free(p) for ports in px4_ports(i) for p in ports)]
    if len(out) < count:
        raise ValueError(f"--px4 needs {count} PX4 instances with free ports (14540+i, 14580+i, "
                         f"18570+i for i < {MAX_INSTANCES}); only {len(out)} are free")
    return out[:count]


@dataclass(frozen=True)
class Px4Instance:
    """How to start PX4 instance ``instance`` with its home at ``home`` (lat, lon, alt AMSL)."""

    build: Path
    instance: int
    home: tuple[float, float, float]
    folder: Path
    speed_factor: float = 1.0
    params: Mapping[str, str] | None = None
    """Extra parameters, ``PX4_PARAM_<NAME>`` at start-up."""

    @property
    def api_port(self) -> int:
        """Where PX4 sends its API link (the relay listens there)."""
        return 14540 + self.instance

    def argv(self) -> list[str]:
        return [str(self.build / "bin" / "px4"), "-i", str(self.instance), "-d",
                str(self.build / "etc")]

    def env(self) -> dict[str, str]:
        lat, lon, alt = self.home
        env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
        env.update(PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim",
                   PX4_HOME_LAT=f"{lat:.8f}", PX4_HOME_LON=f"{lon:.8f}", PX4_HOME_ALT=f"{alt:.2f}")
        if self.speed_factor != 1.0:
            env["PX4_SIM_SPEED_FACTOR"] = f"{self.speed_factor:g}"
        for name, value in (self.params or {}).items():
            env[f"PX4_PARAM_{name}"] = value
        return env

    def check(self) -> None:
        """ValueError naming what is missing from the build folder."""
        for need in (self.build / "bin" / "px4", self.build / "etc"):
            if not need.exists():
                raise ValueError(f"--px4 {self.build}: no {need.relative_to(self.build)}; give "
                                 "a px4_sitl_default build folder (bin/px4 and etc/)")


def launch_px4(sup: Supervisor, build: Path, python: str, uav: str,
               home: tuple[float, float, float], taken: Sequence[int], work_dir: Path,
               speedup: float, clock_epoch_s: float, agent_port: int, control_port: int,
               track: Path) -> tuple[int, ManagedProcess, ManagedProcess]:
    """Start a PX4 SIH instance for ``uav`` (home at ``home``) and its relay, which the
    agent's MAVSDK talks to on ``agent_port``; (instance, PX4 process, relay process)."""
    (instance,) = free_instances(1, taken)
    px4 = Px4Instance(build, instance, home, work_dir / f"px4-{uav}", speed_factor=speedup)
    px4.folder.mkdir(parents=True, exist_ok=True)
    proc = sup.start(f"px4 {uav}", px4.argv(), f"px4-{uav}.log", env=px4.env(), cwd=px4.folder)
    argv = [
        python, "-m", "sitl.relay",
        "--listen", str(px4.api_port),
        "--agent-port", str(agent_port),
        "--uav", uav,
        "--track", str(track),
        "--clock-epoch", f"{clock_epoch_s:.6f}",
        "--speedup", f"{speedup:g}",
        "--control-port", str(control_port),
        "--stats", str(work_dir / f"relay-{uav}.json"),
    ]  # fmt: skip
    relay = sup.start(f"relay {uav}", argv, f"relay-{uav}.log")
    return instance, proc, relay


def px4_clocks(work_dir: Path, instances: Mapping[str, int | None]) -> dict[str, Any]:
    """Per UAV, PX4's clock against wall time as its relay measured it (``--px4``)."""
    out: dict[str, Any] = {}
    for uav, instance in instances.items():
        path = work_dir / f"relay-{uav}.json"
        if path.exists():
            with contextlib.suppress(ValueError):
                stats = json.loads(path.read_text())
                out[uav] = {"clock_rate": stats.get("clock_rate"),
                            "slowest_rate": stats.get("slowest_rate"), "instance": instance}
    return out

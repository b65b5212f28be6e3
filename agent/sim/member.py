"""One UAV of ``swarmplan sim``'s local swarm, as the orchestrator keeps it (mutable: its
processes come and go with the faults)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from agent.sim.procs import ManagedProcess
from agent.sim.status import EventTail, TrackTail

__all__ = ["SimUav"]


@dataclass
class SimUav:
    """One UAV of a local swarm: its ports and files, its processes, and what became of them."""

    uav: str
    sysid: int
    start: tuple[float, float]
    udp_port: int
    zenoh_port: int
    control_port: int
    events_path: Path
    track_path: Path
    joined: bool = False
    vehicle: ManagedProcess | None = None
    """The vehicle simulator, or the PX4 instance with ``--px4``."""
    relay: ManagedProcess | None = None
    """With ``--px4``: the MAVLink relay that writes the ground truth (:mod:`sitl.relay`)."""
    px4_instance: int | None = None
    agent: ManagedProcess | None = None
    agent_fate: Literal["running", "killed", "frozen", "crashed"] = "running"
    vehicle_fate: Literal["running", "killed", "crashed"] = "running"
    events: list[dict[str, Any]] = field(default_factory=list)
    anchor: tuple[float, float, float] | None = None
    """Where the vehicle was when it last moved more than SETTLED_MOVE_M (ENU) [m]."""
    moved_t_s: float = 0.0
    last_t_s: float = 0.0
    event_tail: EventTail | None = None
    track_tail: TrackTail | None = None

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.zenoh_port}"

    def agent_live(self) -> bool:
        """Running and not frozen: expected to take part in the swarm."""
        return self.agent_fate == "running"

"""The agent's error hierarchy: every failure the agent can act on has a name here.

Callers catch by meaning, not by library: the MAVSDK adapter (``agent.autopilot.vehicle``)
translates MAVSDK's results into :class:`VehicleError` subclasses, so no module but the adapter
needs to know MAVSDK's enums. Each error carries a short ``outcome`` string for logs and status
reports.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "AgentError",
    "BusError",
    "CommandDenied",
    "ConnectFailed",
    "ConnectTimeout",
    "FaultError",
    "HealthTimeout",
    "InvalidIdError",
    "LinkLost",
    "MissionError",
    "SimError",
    "SimFailure",
    "SimInputError",
    "SimInterrupted",
    "UnsafeMission",
    "UploadRefused",
    "VehicleError",
    "VehicleTimeout",
    "WatchError",
]


class AgentError(Exception):
    """Base of every error the agent raises on purpose."""

    outcome: str = "agent_error"
    """A short machine-friendly name of what went wrong (for logs and status)."""


class VehicleError(AgentError):
    """Something between the agent and its autopilot failed."""

    outcome = "vehicle_error"


class VehicleTimeout(VehicleError):
    """A remote call to the vehicle did not complete within its deadline."""

    outcome = "timeout"

    def __init__(self, what: str, timeout_s: float) -> None:
        super().__init__(f"{what}: no answer from the vehicle within {timeout_s:.2f} s")
        self.what = what
        self.timeout_s = timeout_s


class ConnectFailed(VehicleError):
    """The connection could not even be opened (malformed URL, unusable port): bad input."""

    outcome = "connect_failed"


class ConnectTimeout(VehicleTimeout):
    """No autopilot heartbeat on the connection within the deadline."""

    outcome = "connect_timeout"


class HealthTimeout(VehicleTimeout):
    """The vehicle was connected but not ready to fly (position, home, armable) in time."""

    outcome = "health_timeout"


class LinkLost(VehicleError):
    """The MAVLink link to the vehicle is down (no heartbeat); the vehicle may still be flying."""

    outcome = "link_lost"


class UploadRefused(VehicleError):
    """The vehicle (or MAVSDK on its behalf) refused a mission upload; retrying will not help."""

    outcome = "upload_refused"

    def __init__(self, result: str, detail: str = "") -> None:
        text = f"mission upload refused: {result}"
        super().__init__(f"{text} ({detail})" if detail else text)
        self.result = result
        """MAVSDK's result name, e.g. ``PROTOCOL_ERROR`` or ``TOO_MANY_MISSION_ITEMS``."""


class CommandDenied(VehicleError):
    """The autopilot denied a command (arm, start mission, hold, RTL)."""

    outcome = "command_denied"

    def __init__(self, command: str, result: str) -> None:
        super().__init__(f"{command} denied by the vehicle: {result}")
        self.command = command
        self.result = result


class UnsafeMission(AgentError):
    """The safety gate refused a mission; it must not be uploaded."""

    outcome = "unsafe_mission"

    def __init__(self, uav_id: str, reasons: Sequence[str]) -> None:
        joined = "; ".join(reasons) if reasons else "no reason given"
        super().__init__(f"mission for {uav_id} refused by the safety gate: {joined}")
        self.uav_id = uav_id
        self.reasons = tuple(reasons)


class MissionError(AgentError, ValueError):
    """A mission that cannot be used; ``errors`` lists every problem, one line each."""

    outcome = "mission_invalid"

    def __init__(self, errors: Sequence[str]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


class InvalidIdError(AgentError, ValueError):
    """A mission, UAV or instance id that cannot be used inside a key expression."""

    outcome = "invalid_id"


class BusError(AgentError):
    """The swarm bus (Zenoh) could not be opened or a remote interaction failed."""

    outcome = "bus_error"


class SimError(AgentError):
    """Base of ``swarmplan sim``'s own errors."""

    outcome = "sim_error"


class SimInputError(SimError, ValueError):
    """Bad input for a sim run (mission, faults, options): exit code 2, nothing launched."""

    outcome = "sim_input"


class FaultError(SimInputError):
    """A fault spec or schedule that cannot be run; the message says which and how to fix it."""

    outcome = "sim_fault"


class SimFailure(SimError, RuntimeError):
    """The swarm could not be started (a process died, agents never met); exit code 1."""

    outcome = "sim_failure"


class SimInterrupted(SimError):
    """SIGTERM or SIGHUP to ``sim``: stop the swarm and report what happened so far."""

    outcome = "sim_interrupted"


class WatchError(AgentError):
    """``swarmplan watch`` could not serve (its address is taken or not this machine's)."""

    outcome = "watch_error"

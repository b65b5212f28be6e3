"""Load a mission in a short-lived child process, so that the agent never imports pydantic.

Validation (:func:`agent.mission.config.load_mission`) needs pydantic and the schema models, about
13 MB of resident memory that an onboard agent would carry for its whole flight only to read one
file at start-up (issue 4: <= 90 MB per agent). The child validates and sends back the finished
:class:`~agent.mission.config.Mission` (frozen dataclasses) or the
:class:`~agent.mission.config.MissionError` with every problem, pickled on its stdout; the parent
gets exactly what ``load_mission`` would have returned or raised. ``python -m agent.mission.load
PATH`` is the child.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

from agent.mission.config import Mission, MissionError

__all__ = ["load_mission_isolated"]


def load_mission_isolated(path: str | Path, timeout_s: float = 60.0) -> Mission:
    """``load_mission(path)``, validated in a child process. Raises MissionError."""
    proc = subprocess.run(
        [sys.executable, "-m", "agent.mission.load", str(path)],
        capture_output=True, timeout=timeout_s, check=False,
    )
    if proc.returncode != 0:
        detail = proc.stderr.decode(errors="replace").strip().splitlines()
        raise MissionError([f"{path}: the mission loader failed: "
                            f"{detail[-1] if detail else f'exit {proc.returncode}'}"])
    kind, result = pickle.loads(proc.stdout)  # our own child's output, not network input
    if kind == "errors":
        raise MissionError(result)
    if not isinstance(result, Mission):
        raise MissionError([f"{path}: the mission loader returned {type(result).__name__}"])
    return result


def _child(path: str) -> int:
    from agent.mission.config import load_mission

    result: tuple[str, Mission | list[str]]
    try:
        result = ("mission", load_mission(path))
    except MissionError as exc:  # its errors, not the exception: that pickles as one string
        result = ("errors", exc.errors)
    sys.stdout.buffer.write(pickle.dumps(result))
    sys.stdout.buffer.flush()
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1]))

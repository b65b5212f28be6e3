"""Process supervision for ``swarmplan sim``: start children, signal them, leave none behind.

Every child runs in its own session (hence its own process group, pgid == pid), so that a
signal reaches the child and anything it spawned, and so that a Ctrl-C on the terminal reaches
only ``sim``, which then stops the children in order. On Linux each child also gets
``PR_SET_PDEATHSIG = SIGKILL``: if ``sim`` itself is SIGKILLed, the kernel kills its children.
Signals to ``sim`` are held back while it forks, so that none can leave an unrecorded child.

Stopping is one path for every way out (end of run, exception, Ctrl-C, SIGTERM): SIGTERM to each
group (plus SIGCONT, since a stopped process only acts on SIGTERM once continued), wait up to a
deadline, SIGKILL what is left, reap everything.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType, TracebackType

from agent.errors import SimInterrupted

__all__ = [
    "ManagedProcess",
    "PortPool",
    "Supervisor",
    "failure_text",
    "group_alive",
    "signals_raise",
    "tail_text",
    "unused_port",
]

log = logging.getLogger("agent.sim.orchestrator")

_PR_SET_PDEATHSIG = 1


_HELD = frozenset({signal.SIGINT, signal.SIGTERM, signal.SIGHUP})
"""Signals to sim that are held back while it forks or stops children."""


def _child_setup() -> None:  # pragma: no cover - runs in the child between fork and exec
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)  # held in the parent around the fork
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def _ephemeral_range() -> tuple[int, int]:
    try:
        low, high = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(low), int(high)
    except (OSError, ValueError):
        return 32768, 60999


def unused_port(kind: int = socket.SOCK_STREAM) -> int:
    """A loopback port that is free now and outside the OS's ephemeral range.

    A port from ``bind(0)`` is an ephemeral one, the kind the OS also hands to outgoing
    connections: while the swarm's agents dial each other (Zenoh retries every 0.25 s), one
    of those can take a port chosen for an agent that has not started listening yet ("address
    already in use", seen in the TLS flight). Ports below the ephemeral range are never handed
    out by the OS, so only another listener can take them.
    """
    low, _ = _ephemeral_range()
    rng = random.SystemRandom()
    for _ in range(200):
        port = rng.randrange(max(1024, low - 12000), low)
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    with socket.socket(socket.AF_INET, kind) as s:  # a crowded range: let the OS choose
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PortPool:
    """Free loopback ports (:func:`unused_port`), never the same one twice per run."""

    def __init__(self) -> None:
        self._given: set[tuple[int, int]] = set()

    def _free(self, kind: int) -> int:
        for _ in range(100):
            port = unused_port(kind)
            if (kind, port) not in self._given:
                self._given.add((kind, port))
                return port
        raise RuntimeError("the OS keeps handing out the same port")

    def udp(self) -> int:
        """A free UDP port (a vehicle's MAVLink link)."""
        return self._free(socket.SOCK_DGRAM)

    def tcp(self) -> int:
        """A free TCP port (an agent's Zenoh listen endpoint)."""
        return self._free(socket.SOCK_STREAM)


@dataclass
class ManagedProcess:
    """A child of ``sim``, with the log that holds its stdout and stderr."""

    name: str
    """Human name, e.g. "agent uav2" or "vehicle uav2"."""
    argv: tuple[str, ...]
    log_path: Path
    popen: subprocess.Popen[bytes] = field(repr=False)
    stopped: bool = False
    """SIGSTOPped by us (a frozen agent)."""
    expected_exit: bool = False
    """We killed it (a fault) or it was meant to end (a one-shot command)."""

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        """True until the process has exited (and is reaped)."""
        return self.popen.poll() is None


def group_alive(pgid: int) -> bool:
    """True while any process of group ``pgid`` exists (zombies included)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def failure_text(what: str, procs: Iterable[ManagedProcess | None]) -> str:
    """``what`` failed, with the last log lines of every process of ``procs`` that exited."""
    parts = [what]
    for proc in procs:
        if proc is not None and not proc.running():
            parts.append(f"--- {proc.name} (exit {proc.popen.returncode}), "
                         f"last lines of {proc.log_path}:\n{tail_text(proc.log_path)}")
    return "\n".join(parts)


def tail_text(path: Path, lines: int = 20) -> str:
    """The last ``lines`` lines of a log file (for error messages)."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


class Supervisor:
    """Owns every child of a sim run; use as a context manager so that exit stops them all."""

    def __init__(self, log_dir: Path, stop_deadline_s: float = 5.0) -> None:
        self.log_dir = log_dir
        self.stop_deadline_s = stop_deadline_s
        self.processes: list[ManagedProcess] = []

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop_all()

    def start(self, name: str, argv: Sequence[str], log_name: str, *,
              env: Mapping[str, str] | None = None, cwd: Path | None = None) -> ManagedProcess:
        """Start ``argv`` in its own session with stdout and stderr into ``log_dir/log_name``
        (in ``cwd`` with ``env`` when given)."""
        log_path = self.log_dir / log_name
        # a Ctrl-C in the middle of Popen could leave a child we do not know of: hold it back
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            with log_path.open("ab") as log_fh:
                popen = subprocess.Popen(
                    list(argv),
                    stdin=subprocess.DEVNULL,
                    stdout=log_fh,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                    preexec_fn=_child_setup,
                    close_fds=True,
                    env=None if env is None else dict(env),
                    cwd=cwd,
                )
            proc = ManagedProcess(name=name, argv=tuple(argv), log_path=log_path, popen=popen)
            self.processes.append(proc)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        log.debug("started %s pid %d: %s", name, popen.pid, " ".join(argv))
        return proc

    def signal(self, proc: ManagedProcess, sig: signal.Signals) -> None:
        """Send ``sig`` to the process group of ``proc`` (no error if it is gone)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        if sig == signal.SIGSTOP:
            proc.stopped = True
        elif sig == signal.SIGCONT:
            proc.stopped = False

    def kill(self, proc: ManagedProcess) -> None:
        """SIGKILL the group and reap the process: a fault, expected by the run."""
        proc.expected_exit = True
        self.signal(proc, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.popen.wait(timeout=5.0)

    def stop_all(self) -> None:
        """SIGTERM every group, wait up to the deadline, SIGKILL the rest, reap all.

        SIGINT, SIGTERM and SIGHUP to ``sim`` are held back meanwhile, so that an impatient
        second Ctrl-C cannot cut the clean-up short; they are delivered afterwards.
        """
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            self._stop_all()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def _stop_all(self) -> None:
        live = [p for p in self.processes if p.running() or group_alive(p.pid)]
        for p in live:
            p.expected_exit = True
            self.signal(p, signal.SIGTERM)
            self.signal(p, signal.SIGCONT)
        deadline = time.monotonic() + self.stop_deadline_s
        for p in live:
            left = max(0.0, deadline - time.monotonic())
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.popen.wait(timeout=left)
        for p in live:
            if p.running() or group_alive(p.pid):
                log.warning("%s (pid %d) ignored SIGTERM; killing it", p.name, p.pid)
                self.signal(p, signal.SIGKILL)
        for p in live:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.popen.wait(timeout=5.0)
        # grandchildren left in a group whose leader is gone: wait until the kernel drops them
        end = time.monotonic() + 2.0
        while any(group_alive(p.pid) for p in live) and time.monotonic() < end:
            for p in live:
                self.signal(p, signal.SIGKILL)
            time.sleep(0.02)


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """The first SIGINT/SIGTERM/SIGHUP interrupts the run; later ones are ignored while it stops.

    SIGINT raises KeyboardInterrupt, the others :class:`SimInterrupted`; either way the run
    stops its processes and still writes its report.
    """
    fired = False

    def handler(signum: int, _frame: FrameType | None) -> None:
        nonlocal fired
        if fired:
            return
        fired = True
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SimInterrupted(signal.Signals(signum).name)

    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    old = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)

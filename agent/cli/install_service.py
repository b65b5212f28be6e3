"""``swarmplan install-service``: put the systemd unit and its config examples in place.

Files come from the ``deploy`` package shipped in the wheel, so this works from an installed
wheel without the source tree. The unit is the project's and is always refreshed; the operator's
files (``agent.env``, ``zenoh.json5``) are written only when missing. ``--root`` installs into a
staging tree (an image build, a test); systemctl is never run, its commands are printed.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path, PurePosixPath

__all__ = [
    "InstallStep",
    "add_arguments",
    "default_exec",
    "plan_install",
    "render_unit",
    "run",
    "systemd_version",
]

UNIT_NAME = "swarmplan.service"
UNIT_DIR = PurePosixPath("/etc/systemd/system")
CONFIG_DIR = PurePosixPath("/etc/swarmplan")
BACKOFF_DROP_IN = "restart-backoff.conf"
TLS_DROP_IN = "tls-credentials.conf"
ZENOH_CONFIGS = ("peer-explicit.json5", "peer-tls.json5", "router.json5", "agent-via-router.json5")
#: RestartSteps= and RestartMaxDelaySec= exist from systemd 254 on.
BACKOFF_MIN_SYSTEMD = 254
#: The ExecStart of the shipped unit, before install-service points it at a binary.
SHIPPED_EXEC = "/usr/bin/env swarmplan"
#: Directories ProtectHome=yes hides from the service.
HIDDEN_BY_PROTECT_HOME = ("/home", "/root", "/run/user")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


@dataclass(frozen=True)
class InstallStep:
    """One file to write.

    Attributes:
        target: absolute path on the installed system (before ``--root``).
        content: the file's text.
        replace: True to overwrite an existing file (project-owned), False to keep it (operator's).
        mode: permission bits.
    """

    target: PurePosixPath
    content: str
    replace: bool
    mode: int = 0o644


def _shipped(name: str) -> str:
    return resources.files("deploy").joinpath(name).read_text(encoding="utf-8")


def systemd_version() -> int | None:
    """The running systemd's version from ``systemctl --version``, None if there is none."""
    systemctl = shutil.which("systemctl")
    if systemctl is None:
        return None
    try:
        out = subprocess.run(
            [systemctl, "--version"], capture_output=True, text=True, timeout=10, check=True
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    match = re.match(r"systemd (\d+)", out)
    return int(match.group(1)) if match else None


def default_exec() -> str:
    """The installed ``swarmplan`` beside this interpreter (a venv), else on PATH, else env."""
    beside = Path(sys.executable).parent / "swarmplan"
    if beside.is_file():
        return str(beside)
    found = shutil.which("swarmplan")
    return str(Path(found).resolve()) if found else SHIPPED_EXEC


def render_unit(exec_path: str) -> str:
    """The shipped unit with ExecStart pointing at ``exec_path``."""
    unit = _shipped(UNIT_NAME)
    old = f"ExecStart={SHIPPED_EXEC} run "
    if old not in unit:
        raise RuntimeError(f"shipped {UNIT_NAME} has no '{old}' line")
    return unit.replace(old, f"ExecStart={exec_path} run ")


def plan_install(exec_path: str, systemd: int | None) -> list[InstallStep]:
    """Every file ``install-service`` writes, in order, for a given binary and systemd version."""
    steps = [
        InstallStep(UNIT_DIR / UNIT_NAME, render_unit(exec_path), replace=True),
    ]
    drop_in = UNIT_DIR / f"{UNIT_NAME}.d" / BACKOFF_DROP_IN
    if systemd is not None and systemd >= BACKOFF_MIN_SYSTEMD:
        steps.append(InstallStep(drop_in, _shipped(BACKOFF_DROP_IN), replace=True))
    env = _shipped("agent.env")
    steps += [
        InstallStep(CONFIG_DIR / "agent.env", env, replace=False),
        InstallStep(CONFIG_DIR / "agent.env.example", env, replace=True),
        InstallStep(CONFIG_DIR / "zenoh.json5", _shipped("zenoh/peer-explicit.json5"), False),
        InstallStep(CONFIG_DIR / "README.md", _shipped("README.md"), replace=True),
    ]
    for name in ZENOH_CONFIGS:
        steps.append(InstallStep(CONFIG_DIR / "zenoh" / name, _shipped(f"zenoh/{name}"), True))
    # For mutual TLS (issue 7): copy into the unit's drop-in directory to use it.
    steps.append(InstallStep(CONFIG_DIR / TLS_DROP_IN, _shipped(TLS_DROP_IN), replace=True))
    return steps


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``swarmplan install-service``."""
    parser.add_argument(
        "--root",
        type=Path,
        default=Path("/"),
        help="install below this directory instead of / (staging, image builds, tests)",
    )
    parser.add_argument(
        "--exec",
        dest="exec_path",
        default=None,
        help="absolute path of the swarmplan binary for ExecStart (default: this installation's)",
    )
    parser.add_argument(
        "--systemd-version",
        type=int,
        default=None,
        help="target systemd version (default: the running one); >= 254 adds the restart back-off",
    )
    parser.add_argument("--dry-run", action="store_true", help="print what would be written")


def _under_root(root: Path, target: PurePosixPath) -> Path:
    return root / target.relative_to("/")


def run(args: argparse.Namespace) -> int:
    """Write the files of :func:`plan_install` below ``--root``; print the next steps."""
    exec_path: str = args.exec_path or default_exec()
    binary = exec_path.split()[0]
    if not binary.startswith("/"):
        print(
            f"install-service: --exec must be an absolute path, got {exec_path!r}", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    if binary.startswith(HIDDEN_BY_PROTECT_HOME):
        print(
            f"install-service: warning: {binary} is under a home directory, which the unit's "
            "ProtectHome=yes hides from the service; install swarmplan into /opt/swarmplan "
            "(python3 -m venv /opt/swarmplan && /opt/swarmplan/bin/pip install swarmplan) "
            "or pass --exec",
            file=sys.stderr,
        )
    systemd = args.systemd_version if args.systemd_version is not None else systemd_version()
    root: Path = args.root
    for step in plan_install(exec_path, systemd):
        path = _under_root(root, step.target)
        if path.exists() and not step.replace:
            print(f"keep    {path}")
            continue
        print(f"{'update' if path.exists() else 'write':7} {path}")
        if args.dry_run:
            continue
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(step.content, encoding="utf-8")
            path.chmod(step.mode)
        except OSError as exc:
            print(f"install-service: cannot write {path}: {exc} (run as root?)", file=sys.stderr)
            return EXIT_FAILURE
    if systemd is None or systemd < BACKOFF_MIN_SYSTEMD:
        print(f"note: systemd {systemd or 'unknown'} < {BACKOFF_MIN_SYSTEMD}: fixed restart delay")
    print(
        "next: edit /etc/swarmplan/agent.env, copy the mission to /etc/swarmplan/mission.yaml\n"
        "  systemctl daemon-reload && systemctl enable --now swarmplan.service\n"
        "  journalctl -u swarmplan -f"
    )
    return EXIT_OK

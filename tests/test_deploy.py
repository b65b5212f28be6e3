"""The systemd unit and ``swarmplan install-service``: verified by systemd's own tools.

``systemd-analyze verify`` loads the unit as systemd would (unknown keys, bad values, a missing
ExecStart binary); ``systemd-analyze security --offline`` rates its hardening.
"""

from __future__ import annotations

import re
import shlex
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from agent.cli.main import COMMANDS, build_parser, main

REPO = Path(__file__).resolve().parent.parent
DEPLOY = REPO / "deploy"
UNIT = DEPLOY / "swarmplan.service"
ENV_FILE = DEPLOY / "agent.env"

#: `swarmplan run` flags from CONTRACTS.md: (flag, required).
RUN_FLAGS = {"--mission": True, "--id": True, "--vehicle": True, "--zenoh": False}

SYSTEMD_ANALYZE = shutil.which("systemd-analyze")


def unit_settings(text: str) -> dict[str, list[str]]:
    """``Key=value`` lines of a unit file (keys may repeat), section names dropped."""
    settings: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        settings.setdefault(key, []).append(value)
    return settings


def env_file(text: str) -> dict[str, str]:
    """``KEY=value`` lines of an EnvironmentFile (unquoted values, as shipped)."""
    return dict(
        line.split("=", 1)
        for line in text.splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    )


def expand_exec(command: str, env: dict[str, str]) -> list[str]:
    """systemd's ExecStart expansion: ``${X}`` is one argument, ``$X`` splits into 0..n."""
    argv: list[str] = []
    for word in shlex.split(command):
        whole = re.fullmatch(r"\$\{(\w+)\}", word)
        split = re.fullmatch(r"\$(\w+)", word)
        if whole:
            argv.append(env[whole.group(1)])
        elif split:
            argv.extend(env[split.group(1)].split())
        else:
            argv.append(word)
    return argv


def assert_run_command(argv: list[str]) -> dict[str, str]:
    """``argv`` (starting at ``run``) is a valid ``swarmplan run``; returns flag -> value.

    Parsed with the real CLI parser once ``run`` has landed; while it is still a stub, checked
    against the CONTRACTS.md flags.
    """
    assert argv[0] == "run", argv
    pairs = argv[1:]
    assert len(pairs) % 2 == 0, f"flags without values: {pairs}"
    flags = dict(zip(pairs[::2], pairs[1::2], strict=True))
    assert set(flags) <= set(RUN_FLAGS), f"not in CONTRACTS.md: {set(flags) - set(RUN_FLAGS)}"
    assert {f for f, required in RUN_FLAGS.items() if required} <= set(flags)
    assert all(value and not value.startswith("-") for value in flags.values()), flags
    if COMMANDS["run"][0] is not None:  # the real `run` parser: it must accept every flag
        parsed = vars(build_parser().parse_args(argv))
        for value in flags.values():
            assert value in {str(v) for v in parsed.values()}, (value, parsed)
    return flags


def _verify(unit: Path) -> subprocess.CompletedProcess[str]:
    assert SYSTEMD_ANALYZE is not None
    return subprocess.run(
        [SYSTEMD_ANALYZE, "verify", str(unit)], capture_output=True, text=True, timeout=120
    )


@pytest.fixture(scope="module")
def systemd_analyze(tmp_path_factory: pytest.TempPathFactory) -> str:
    """systemd-analyze, if it can verify units in this container; else skip with the reason."""
    if SYSTEMD_ANALYZE is None:
        pytest.skip("systemd-analyze not installed (apt-get install systemd)")
    probe = tmp_path_factory.mktemp("probe") / "probe.service"
    probe.write_text("[Service]\nType=oneshot\nExecStart=/bin/true\n")
    proc = _verify(probe)
    if proc.returncode != 0:
        pytest.skip(f"systemd-analyze verify cannot run here: {proc.stderr.strip()}")
    return SYSTEMD_ANALYZE


def _fake_binary(directory: Path) -> Path:
    binary = directory / "opt" / "swarmplan" / "bin" / "swarmplan"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\nexit 0\n")
    binary.chmod(0o755)
    return binary


def _install(root: Path, *extra: str) -> int:
    return main(["install-service", "--root", str(root), *extra])


def test_shipped_unit_verifies_without_warnings(systemd_analyze: str, tmp_path: Path) -> None:
    shutil.copy(UNIT, tmp_path / UNIT.name)
    proc = _verify(tmp_path / UNIT.name)
    assert proc.returncode == 0, proc.stderr
    assert "swarmplan.service" not in proc.stderr, proc.stderr  # no "Unknown key", no bad value


def test_tls_drop_in_verifies_with_the_unit(systemd_analyze: str, tmp_path: Path) -> None:
    shutil.copy(UNIT, tmp_path / UNIT.name)
    (tmp_path / "swarmplan.service.d").mkdir()
    shutil.copy(DEPLOY / "tls-credentials.conf", tmp_path / "swarmplan.service.d")
    proc = _verify(tmp_path / UNIT.name)
    assert proc.returncode == 0, proc.stderr
    assert "tls-credentials.conf" not in proc.stderr, proc.stderr
    credentials = unit_settings((DEPLOY / "tls-credentials.conf").read_text())["LoadCredential"]
    # The names the TLS Zenoh config reads from /run/credentials/swarmplan.service/.
    tls_config = (DEPLOY / "zenoh/peer-tls.json5").read_text()
    for credential in credentials:
        assert f"/run/credentials/swarmplan.service/{credential.split(':')[0]}" in tls_config


def test_verify_catches_a_missing_binary(systemd_analyze: str, tmp_path: Path) -> None:
    """The check above means something: a unit whose binary does not exist fails."""
    assert (
        _install(tmp_path, "--exec", "/nonexistent/bin/swarmplan", "--systemd-version", "252") == 0
    )
    proc = _verify(tmp_path / "etc/systemd/system/swarmplan.service")
    assert proc.returncode != 0
    assert "/nonexistent/bin/swarmplan" in proc.stderr


def test_installed_unit_points_at_the_binary_and_verifies(
    systemd_analyze: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = _fake_binary(tmp_path)
    root = tmp_path / "root"
    assert _install(root, "--exec", str(binary), "--systemd-version", "252") == 0
    unit = root / "etc/systemd/system/swarmplan.service"
    exec_start = unit_settings(unit.read_text())["ExecStart"]
    assert exec_start[0].startswith(f"{binary} run --mission ")
    assert not (root / "etc/systemd/system/swarmplan.service.d").exists()  # 252: no back-off keys
    proc = _verify(unit)
    assert proc.returncode == 0, proc.stderr
    assert "swarmplan.service" not in proc.stderr, proc.stderr
    assert "systemctl daemon-reload" in capsys.readouterr().out


def test_hardening_exposure_is_low(systemd_analyze: str, tmp_path: Path) -> None:
    shutil.copy(UNIT, tmp_path / UNIT.name)
    proc = subprocess.run(
        [systemd_analyze, "security", "--offline=true", str(tmp_path / UNIT.name)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", proc.stdout + proc.stderr)
    if match is None:
        pytest.skip(f"systemd-analyze security --offline unsupported here: {proc.stderr.strip()}")
    # 10 is an unconfined root service, systemd calls < 3.0 "OK"; this unit rates 1.5.
    assert float(match.group(1)) <= 2.5, proc.stdout


def test_unit_keeps_the_deployment_contract() -> None:
    s = unit_settings(UNIT.read_text())
    assert s["Type"] == ["notify"] and s["NotifyAccess"] == ["main"]
    assert s["WatchdogSec"] and s["Restart"] == ["on-failure"] and s["RestartSec"]
    assert s["StartLimitIntervalSec"] == ["0"]  # never give up restarting on a UAV
    assert s["RestartPreventExitStatus"] == ["2"]  # ... except on bad input (CLI exit code 2)
    assert s["EnvironmentFile"] == ["/etc/swarmplan/agent.env"]
    assert s["StandardOutput"] == ["journal"] and s["StandardError"] == ["journal"]
    assert s["DynamicUser"] == ["yes"] and "dialout" in s["SupplementaryGroups"][0].split()
    assert s["ProtectSystem"] == ["strict"] and s["ProtectHome"] == ["yes"]
    assert s["NoNewPrivileges"] == ["yes"] and s["PrivateTmp"] == ["yes"]
    assert s["CapabilityBoundingSet"] == [""]
    assert set(s["RestrictAddressFamilies"][0].split()) == {
        "AF_UNIX",
        "AF_INET",
        "AF_INET6",
        "AF_NETLINK",
    }
    allowed = {line.split()[0] for line in s["DeviceAllow"]}
    assert {"char-ttyACM", "char-ttyUSB"} <= allowed
    assert "PrivateDevices" not in s  # it would hide the serial link to PX4


def test_exec_start_is_a_valid_run_command_with_the_env_file() -> None:
    env = env_file(ENV_FILE.read_text())
    (command,) = unit_settings(UNIT.read_text())["ExecStart"]
    argv = expand_exec(command, env)
    assert argv[:2] == ["/usr/bin/env", "swarmplan"]
    flags = assert_run_command(argv[2:])
    assert flags["--id"] == env["SWARMPLAN_UAV_ID"]
    assert flags["--zenoh"] == "/etc/swarmplan/zenoh.json5"  # where install-service puts it
    # Every variable the unit uses is set by the shipped env file.
    used = set(re.findall(r"\$\{?(\w+)\}?", command))
    assert used <= set(env), used - set(env)


def test_expand_exec_keeps_spaces_in_braced_variables() -> None:
    env = {"A": "/etc/my mission.yaml", "B": "", "C": "--x 1"}
    assert expand_exec("run ${A} $B $C", env) == ["run", "/etc/my mission.yaml", "--x", "1"]


def test_backoff_drop_in_only_for_systemd_254_and_later(tmp_path: Path) -> None:
    binary = str(_fake_binary(tmp_path))
    for version, expected in (("253", False), ("254", True), ("255", True)):
        root = tmp_path / version
        assert _install(root, "--exec", binary, "--systemd-version", version) == 0
        drop_in = root / "etc/systemd/system/swarmplan.service.d/restart-backoff.conf"
        assert drop_in.exists() is expected, version
        if expected:
            keys = unit_settings(drop_in.read_text())
            assert {"RestartSteps", "RestartMaxDelaySec", "RestartSec"} <= set(keys)


def test_reinstall_keeps_operator_files_and_refreshes_the_unit(tmp_path: Path) -> None:
    binary = str(_fake_binary(tmp_path))
    root = tmp_path / "root"
    assert _install(root, "--exec", binary, "--systemd-version", "252") == 0
    env = root / "etc/swarmplan/agent.env"
    zenoh = root / "etc/swarmplan/zenoh.json5"
    unit = root / "etc/systemd/system/swarmplan.service"
    assert env.read_text() == ENV_FILE.read_text()
    assert zenoh.read_text() == (DEPLOY / "zenoh/peer-explicit.json5").read_text()
    for name in ("peer-explicit.json5", "peer-tls.json5", "router.json5", "agent-via-router.json5"):
        assert (root / "etc/swarmplan/zenoh" / name).is_file()
    assert (root / "etc/swarmplan/tls-credentials.conf").is_file()
    env.write_text("SWARMPLAN_UAV_ID=uav7\n")
    zenoh.write_text("{}\n")
    unit.write_text("stale\n")
    assert _install(root, "--exec", binary, "--systemd-version", "252") == 0
    assert env.read_text() == "SWARMPLAN_UAV_ID=uav7\n"
    assert zenoh.read_text() == "{}\n"
    assert (root / "etc/swarmplan/agent.env.example").read_text() == ENV_FILE.read_text()
    assert unit.read_text().startswith("# swarmplan onboard agent")
    assert stat.S_IMODE(unit.stat().st_mode) == 0o644


def test_dry_run_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "root"
    assert _install(root, "--exec", "/opt/swarmplan/bin/swarmplan", "--dry-run") == 0
    assert not root.exists()
    out = capsys.readouterr().out
    assert f"write   {root}/etc/systemd/system/swarmplan.service" in out


def test_bad_exec_paths(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _install(tmp_path / "a", "--exec", "bin/swarmplan") == 2
    assert "--exec must be an absolute path" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    assert _install(tmp_path / "b", "--exec", "/home/pilot/.venv/bin/swarmplan") == 0
    assert "ProtectHome=yes hides" in capsys.readouterr().err


def test_unwritable_root_fails_with_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "not-a-directory"
    root.write_text("")
    assert _install(root, "--exec", "/opt/swarmplan/bin/swarmplan") == 1
    assert f"cannot write {root}/etc/systemd/system/swarmplan.service" in capsys.readouterr().err

"""The README, tried as a new user would: its commands exist, its examples hold, its steps work.

The fast tests check the README against the code (the first screen's two make commands, the
annotated mission, every documented command and option). The slow test follows the README's
"Try it by hand" section in a fresh copy of the repository with a fresh virtual environment:
the setup line exactly as written, then each operator command, and checks what each promises.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from agent.cli.main import COMMANDS, build_parser
from agent.mission.config import load_mission, parse_mission

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

SETUP_MARK = "<!-- tests/test_readme.py: setup -->"
COMMANDS_MARK = "<!-- tests/test_readme.py: operator commands -->"
PLAN_MARK = "<!-- tests/test_readme.py: plan sample -->"

# The plan JSON keys CONTRACTS.md promises, at the top and per UAV.
PLAN_KEYS = {"mission", "origin", "safe_distance_m", "threats", "channels", "allocation",
             "objective", "allocation_time_s", "uavs", "min_separation_m"}
PLAN_UAV_KEYS = {"channel", "speed_m_s", "depart_s", "waypoints_enu", "waypoints_geodetic",
                 "length_m", "plan_time_s"}

_BLOCK = re.compile(r"^```[^\n]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def code_blocks(text: str) -> list[str]:
    """The bodies of the fenced code blocks, in order."""
    return [m.group(1) for m in _BLOCK.finditer(text)]


def block_after(text: str, mark: str) -> str:
    """The first code block after ``mark`` (an HTML comment the reader does not see)."""
    at = text.index(mark)
    match = _BLOCK.search(text, at)
    assert match is not None, f"no code block after {mark}"
    return match.group(1)


def command_lines(block: str) -> list[str]:
    """Non-empty lines of a shell block without their trailing comments."""
    lines = (shlex.split(line, comments=True) for line in block.splitlines())
    return [shlex.join(words) for words in lines if words]


def section(text: str, heading: str) -> str:
    """The body of the ``## heading`` section up to the next ``## ``."""
    start = text.index(f"\n## {heading}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def make_targets() -> dict[str, str]:
    """Makefile target -> its recipe (the tab-indented lines below it)."""
    targets: dict[str, str] = {}
    current: str | None = None
    for line in (ROOT / "Makefile").read_text().splitlines():
        rule = re.match(r"^([A-Za-z0-9_.$()/-]+):(?!=)", line)
        if rule:
            current = rule.group(1)
            targets[current] = ""
        elif line.startswith("\t") and current is not None:
            targets[current] += line.strip() + "\n"
        elif line.strip() and not line.startswith("#"):
            current = None
    return targets


def sub_parsers() -> dict[str, argparse.ArgumentParser]:
    """``swarmplan``'s sub-command parsers by name."""
    action = next(a for a in build_parser()._actions
                  if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_first_code_block_is_the_two_make_commands() -> None:
    first = code_blocks(README.read_text())[0]
    assert command_lines(first) == ["make demo", "make test"]


def test_the_make_targets_do_what_the_readme_says() -> None:
    targets = make_targets()
    assert {"demo", "test"} <= set(targets)
    demo = targets["demo"]
    assert "swarmplan sim mission_configs/paper-4uav.yaml" in demo
    assert "--png out/sim.png" in demo
    # both depend on the stamp: .venv from the hash-pinned uv, then the lock's exact set
    assert "-m venv" in targets["$(UV)"] and "--require-hashes" in targets["$(UV)"]
    assert "sync --quiet --locked" in targets["$(STAMP)"]
    lint_line = next(line for line in (ROOT / "Makefile").read_text().splitlines()
                     if line.startswith("lint:"))
    assert "check-lock" in lint_line  # a stale lock or constraints file fails lint
    test_line = next(line for line in (ROOT / "Makefile").read_text().splitlines()
                     if line.startswith("test:"))
    assert "$(STAMP)" in test_line and "lint" in test_line
    assert "pytest" in targets["test"]
    assert "ruff check" in targets["lint"] and "mypy" in targets["lint"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_the_annotated_mission_is_valid_and_matches_the_file_it_shortens() -> None:
    block = next(b for b in code_blocks(README.read_text()) if b.startswith("# yaml-language"))
    _, shown = parse_mission(block, "README.md")
    full = load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")
    assert shown.name == full.name
    assert shown.scene == full.scene
    assert shown.fleet == full.fleet
    assert shown.target_slots == full.target_slots


def test_every_command_is_documented_and_every_documented_option_exists() -> None:
    text = README.read_text()
    for name in COMMANDS:
        assert f"swarmplan {name}" in text, f"README does not mention `swarmplan {name}`"
    parsers = sub_parsers()
    for command, heading in (("sim", "The local swarm: `swarmplan sim`"),
                             ("plan", "`swarmplan plan`: see what the swarm will do"),
                             ("watch", "The live view: `swarmplan watch`")):
        documented = set(re.findall(r"`(--[a-z0-9-]+)", section(text, heading)))
        known = {s for a in parsers[command]._actions for s in a.option_strings}
        assert documented, f"no options documented for {command}"
        assert documented <= known, f"{command}: README documents {documented - known}"
        missing = {s for s in known if s.startswith("--") and s != "--help"} - documented
        assert not missing, f"{command}: README does not document {missing}"


def test_not_implemented_commands_are_the_ones_the_readme_names() -> None:
    stubs = {name for name, (module, _) in COMMANDS.items() if module is None}
    # Paragraphs, and table rows on their own, that say a command is not implemented yet.
    pieces = re.split(r"\n\s*\n|\n(?=\|)", README.read_text())
    named: set[str] = set()
    for piece in pieces:
        if "not implemented yet" in " ".join(piece.split()):
            named |= set(re.findall(r"`swarmplan ([a-z-]+)", piece))
    assert named == stubs


def blocks_after(text: str, mark: str, n: int) -> list[str]:
    """The ``n`` code blocks after ``mark``."""
    return [m.group(1) for m in _BLOCK.finditer(text, text.index(mark))][:n]


_TIMES = re.compile(r"\d+\.\d+ s")


def _plan_timing_masked(output: str) -> list[list[str]]:
    """``plan``'s output as words per line, the machine-dependent times masked: the
    plan_time_s column of the UAV table and every duration of the ``time:`` line."""
    out: list[list[str]] = []
    table = False
    for line in output.strip("\n").splitlines():
        words = line.split()
        if words[:2] == ["UAV", "channel"]:
            table = True
        elif table and len(words) >= 5 and words[0] != "UAV":
            words[3] = "<plan_time_s>"
        elif table:
            table = bool(words) and words[0] != "total"
        if line.startswith("time:"):
            words = _TIMES.sub("<t> s", line).split()
        out.append(words)
    return out


def test_the_plan_sample_is_what_plan_prints(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """The README's ``plan`` command and output, run again: the same lines, allocation,
    lengths and separation; only the planning times may differ."""
    pytest.importorskip("matplotlib")  # the sample draws --png
    from agent.cli.main import main

    command, shown = blocks_after(README.read_text(), PLAN_MARK, 2)
    words = shlex.split(command.replace("\\\n", " "))
    assert words[:2] == ["swarmplan", "plan"]
    args = words[1:]
    args[1] = str(ROOT / args[1])  # the mission, from the repository; outputs land in tmp_path
    monkeypatch.chdir(tmp_path)
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert _plan_timing_masked(printed) == _plan_timing_masked(shown), printed
    doc = json.loads((tmp_path / words[words.index("--json") + 1]).read_text())
    assert f"min separation: {doc['min_separation_m']:.1f} m" in shown


def _run(cmd: str, cwd: Path, timeout_s: float) -> subprocess.CompletedProcess[str]:
    """Run one README line in bash, as a user would type it (the venv activated)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHON"))}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if not p.startswith(str(Path(sys.prefix))))
    script = f"set -e\nif [ -d .venv ]; then . .venv/bin/activate; fi\n{cmd}\n"
    return subprocess.run(["bash", "-c", script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout_s, check=False)


def _copy_repository(dest: Path) -> None:
    """The tracked files only: what a fresh clone holds (no .venv, no caches, no outputs)."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            (dest / rel).write_bytes(src.read_bytes())
            (dest / rel).chmod(src.stat().st_mode)


@pytest.mark.slow
@pytest.mark.extended  # a fresh venv and three commands; CI runs it
def test_try_it_by_hand_in_a_fresh_virtual_environment(tmp_path: Path) -> None:
    text = README.read_text()
    setup = command_lines(block_after(text, SETUP_MARK))
    commands = command_lines(block_after(text, COMMANDS_MARK))
    assert len(setup) == 1 and "-m venv .venv" in setup[0] and "pip install" in setup[0]
    assert [c.split()[:2] for c in commands] == [
        ["swarmplan", "validate"], ["swarmplan", "plan"], ["swarmplan", "sim"]]

    repo = tmp_path / "swarmplan"
    _copy_repository(repo)
    done = _run(block_after(text, SETUP_MARK), repo, timeout_s=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (repo / ".venv" / "bin" / "swarmplan").exists()

    validate, plan, sim = commands
    done = _run(validate, repo, timeout_s=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.splitlines()[0] == "ok"

    done = _run(plan, repo, timeout_s=300)
    assert done.returncode == 0, done.stdout + done.stderr
    words = shlex.split(plan)
    doc = json.loads((repo / words[words.index("--json") + 1]).read_text())
    assert set(doc) >= PLAN_KEYS
    mission = load_mission(repo / words[2])
    assert set(doc["uavs"]) == set(doc["allocation"]) == {u.id for u in mission.fleet}
    for uav in doc["uavs"].values():
        assert set(uav) >= PLAN_UAV_KEYS
    assert doc["min_separation_m"] >= doc["safe_distance_m"]

    done = _run(sim, repo, timeout_s=600)
    assert done.returncode == 0, done.stdout + done.stderr
    words = shlex.split(sim)
    report = json.loads((repo / words[words.index("--report") + 1]).read_text())
    fleet = {u.id for u in load_mission(repo / words[2]).fleet}
    assert set(report["uavs"]) == fleet
    assert all(u["reached_target"] for u in report["uavs"].values()), report["uavs"]


def test_every_relative_link_of_the_readme_and_docs_exists() -> None:
    for doc in [README, *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#:\s]+)(?:#[^)]*)?\)", doc.read_text()):
            assert (doc.parent / target).exists(), f"{doc.name} links to missing {target}"
    assert "docs/algorithms.md" in README.read_text() and "docs/benchmarks.md" in README.read_text()

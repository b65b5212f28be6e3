"""``swarmplan plan``: bad input writes nothing; a real plan writes every requested output."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from agent.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
PAPER2 = ROOT / "mission_configs" / "paper-2uav.yaml"


def _outputs(tmp_path: Path) -> list[str]:
    return ["--json", str(tmp_path / "plan.json"), "--geojson", str(tmp_path / "plan.geojson"),
            "--png", str(tmp_path / "plan.png"), "--qgc", str(tmp_path / "qgc")]


@pytest.mark.parametrize("mutate", ["invalid", "no-fleet", "missing-dir", "negative-seed"])
def test_bad_input_exits_2_and_writes_nothing(mutate: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    data = yaml.safe_load(PAPER2.read_text(encoding="utf-8"))
    extra: list[str] = []
    if mutate == "invalid":
        data["threats"][0]["radius_m"] = -1
    elif mutate == "no-fleet":
        data["fleet"] = []
    elif mutate == "negative-seed":
        extra = ["--seed", "-3"]
    mission = tmp_path / "m.yaml"
    mission.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    args = ["plan", str(mission), *_outputs(out), *extra]
    if mutate == "missing-dir":
        args += ["--json", str(tmp_path / "nowhere" / "plan.json")]
    assert main(args) == 2
    assert list(out.iterdir()) == []
    err = capsys.readouterr().err
    expected = {"invalid": "threats[0].radius_m",
                "no-fleet": "fleet: [] must list at least one UAV",
                "missing-dir": "does not exist", "negative-seed": "--seed -3"}[mutate]
    assert expected in err


def test_plan_writes_the_contract_and_the_exports(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("planners.framework")
    assert main(["plan", str(PAPER2), *_outputs(tmp_path), "--seed", "3"]) == 0
    doc = json.loads((tmp_path / "plan.json").read_text(encoding="utf-8"))
    assert doc["mission"] == "paper-2uav" and doc["seed"] == 3
    assert sorted(doc["allocation"].values()) == ["bottom", "top"]  # Table 1 of the paper
    assert doc["min_separation_m"] >= doc["safe_distance_m"]
    for uav_id, u in doc["uavs"].items():
        assert u["feasible"] and len(u["waypoints_enu"]) == len(u["waypoints_geodetic"]) >= 2
        assert u["length_m"] > 1400.0
        assert (tmp_path / "qgc" / f"{uav_id}.plan").is_file()
    assert json.loads((tmp_path / "plan.geojson").read_text())["type"] == "FeatureCollection"
    assert (tmp_path / "plan.png").stat().st_size > 20_000
    out = capsys.readouterr().out
    assert "UAV" in out and "top" in out and "min separation" in out

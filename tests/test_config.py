"""Mission loading: shipped files validate, the schema round-trips, errors come all at once."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.cli.main import main
from agent.mission.checks import GATE_TOLERANCE_M, generate_channels
from agent.mission.config import MissionError, load_mission, load_mission_spec, parse_mission
from agent.mission.schema import MissionSpec, json_schema

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "mission_configs").glob("*.yaml"))
PAPER4 = ROOT / "mission_configs" / "paper-4uav.yaml"


def test_the_promised_scenes_are_shipped() -> None:
    names = {p.stem for p in SHIPPED}
    assert {"paper-2uav", "paper-3uav", "paper-4uav", "three-threats", "swarm-10",
            "swarm-20"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_mission_validates(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "ok"
    mission = load_mission(path)
    assert out[1].startswith(f"{mission.name}: {len(mission.fleet)} UAV")
    assert len(out) == 2, out  # no headroom warning: every shipped mission can be paced
    assert len(mission.target_slots) >= len(mission.fleet)


def test_paper_scene_converts_to_the_domain() -> None:
    m = load_mission(PAPER4)
    assert m.name == "paper-4uav"
    assert (m.origin.lat, m.origin.lon, m.origin.alt) == (47.397742, 8.545594, 488.0)
    assert [c.name for c in m.scene.channels] == ["top", "bottom"]
    assert m.scene.channel("top").gate == ((700.0, 200.0), (700.0, 500.0))
    assert m.scene.safe_distance_m == 20.0 and m.scene.speed_m_s == 8.0
    assert [u.id for u in m.fleet] == ["uav1", "uav2", "uav3", "uav4"]
    assert m.starts()["uav4"] == (0.0, -45.0)
    assert m.agent.min_fleet == 4 and m.agent.on_shutdown == "continue"
    slots = m.target_slots
    assert all(math.dist(s, m.target_area.center) <= m.target_area.radius_m + 1e-9 for s in slots)
    assert min(math.dist(a, b) for i, a in enumerate(slots) for b in slots[:i]) >= 30.0 - 1e-9


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_round_trip_through_the_schema(path: Path, tmp_path: Path) -> None:
    spec = load_mission_spec(path)
    dumped = tmp_path / "dumped.yaml"
    dumped.write_text(yaml.safe_dump(spec.model_dump(mode="json")), encoding="utf-8")
    assert load_mission_spec(dumped) == spec
    assert load_mission(dumped) == load_mission(path)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_json_schema_accepts_shipped_files(path: Path) -> None:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator(json_schema()).validate(data)


def test_json_schema_rejects_unknown_keys_and_is_written(tmp_path: Path) -> None:
    data = yaml.safe_load(PAPER4.read_text(encoding="utf-8"))
    data["threats"][0]["radius"] = 5
    validator = jsonschema.Draft202012Validator(json_schema())
    assert not validator.is_valid(data)
    out = tmp_path / "mission.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text(encoding="utf-8")) == json_schema()


def test_all_errors_at_once_with_lines() -> None:
    text = PAPER4.read_text(encoding="utf-8")
    text = text.replace("radius_m: 200.0", "radius_m: -5").replace("speed_m_s: 8.0", "speed: 3")
    with pytest.raises(MissionError) as exc:
        parse_mission(text, "m.yaml")
    errors = exc.value.errors
    assert any(e.startswith("threats[0].radius_m: -5 must be greater than 0 (line ")
               for e in errors)
    assert any(e.startswith("cruise.speed: unknown key; did you mean 'speed_m_s'?") for e in errors)
    assert any(e.startswith("cruise.speed_m_s: is required") for e in errors)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "radius_m: -5" in s)
    assert any(f"(line {line})" in e for e in errors if e.startswith("threats[0]"))


def test_a_start_in_a_threat_outside_the_start_area_is_named_twice() -> None:
    data = yaml.safe_load(PAPER4.read_text(encoding="utf-8"))
    data["fleet"][2]["start"] = [600.0, 0.0]
    with pytest.raises(MissionError) as exc:
        parse_mission(yaml.safe_dump(data))
    about = [e for e in exc.value.errors if e.startswith("fleet[2].start: [600, 0] is ")]
    assert any("outside start_area" in e for e in about), exc.value.errors
    assert any("inside threat 'radar'" in e for e in about), exc.value.errors


def test_ints_stand_for_floats_and_4e_3_is_a_number() -> None:
    text = PAPER4.read_text(encoding="utf-8")
    assert "radius_m: 200.0" in text and "energy_coefficient: 4.0e-3" in text
    # 4e-3 is a string to YAML 1.1 (PyYAML), a number to YAML 1.2 and to editors
    _, mission = parse_mission(text.replace("radius_m: 200.0", "radius_m: 200")
                               .replace("energy_coefficient: 4.0e-3", "energy_coefficient: 4e-3"))
    assert mission.scene.threats[0].radius_m == 200.0
    assert mission.allocation.energy_coefficient == 4e-3


@pytest.mark.parametrize(("original", "broken", "field"), [
    ("radius_m: 200.0", 'radius_m: "200"', "threats[0].radius_m"),
    ("radius_m: 200.0", "radius_m: true", "threats[0].radius_m"),
    ("seed: 0}", "seed: 0.0}", "allocation.seed"),
    ("seed: 0}", 'seed: "0"}', "allocation.seed"),
    ("polish: true", "polish: 1", "planner.polish"),
])
def test_numbers_and_flags_are_strict(original: str, broken: str, field: str) -> None:
    text = PAPER4.read_text(encoding="utf-8")
    assert original in text
    with pytest.raises(MissionError) as exc:
        parse_mission(text.replace(original, broken, 1))
    assert any(e.startswith(f"{field}: ") for e in exc.value.errors), exc.value.errors


def test_defaults_fill_what_an_operator_leaves_out() -> None:
    data = yaml.safe_load(PAPER4.read_text(encoding="utf-8"))
    for key in ("channels", "allocation", "planner", "agent"):
        del data[key]
    spec, mission = parse_mission(yaml.safe_dump(data))
    assert spec.planner.particles == 50 and mission.planner.waypoints == 6
    assert mission.allocation.energy_coefficient == 4e-3 and mission.allocation.seed == 0
    assert mission.agent.lease_s == 1.0 and mission.agent.min_fleet == 4
    assert mission.channels_generated
    top, bottom = mission.scene.channels
    assert (top.name, bottom.name) == ("top", "bottom")
    assert top.gate == ((700.0, 200.0), (700.0, 500.0))


@settings(max_examples=40, deadline=None)
@given(heading=st.floats(0.0, 2 * math.pi), radius=st.floats(50.0, 300.0),
       two=st.booleans())
def test_generated_gates_touch_their_threat_beside_the_route(heading: float, radius: float,
                                                              two: bool) -> None:
    """For any travel direction the generated gates start on the edge, cross-track, and pass."""
    d = (math.cos(heading), math.sin(heading))
    target = (1600.0 * d[0], 1600.0 * d[1])
    mid = (800.0 * d[0], 800.0 * d[1])
    threats = [{"name": "a", "center": list(mid), "radius_m": radius}]
    if two:
        threats.append({"name": "b", "center": [mid[0] - 700 * d[1], mid[1] + 700 * d[0]],
                        "radius_m": 100.0})
    half = 1600.0
    spec = MissionSpec.model_validate({
        "mission": "gen", "origin": {"lat": 47.0, "lon": 8.0, "alt": 400.0},
        "cruise": {"altitude_m": 30.0, "speed_m_s": 10.0}, "safe_distance_m": 20.0,
        "threats": threats, "start_area": {"center": [0.0, 0.0], "radius_m": 40.0},
        "target_area": {"center": list(target), "radius_m": 40.0},
        "fleet": [{"id": "uav1", "start": [0.0, 0.0]}],
        "geofence": {"polygon": [[-half, -half], [2 * half, -half], [2 * half, 2 * half],
                                 [-half, 2 * half]]} if d[0] >= 0 and d[1] >= 0 else
        {"polygon": [[-2 * half, -2 * half], [2 * half, -2 * half], [2 * half, 2 * half],
                     [-2 * half, 2 * half]]},
    })
    channels = generate_channels(spec)
    names = [c.name for c in channels]
    if not two:
        assert names == ["top", "bottom"]
    for ch in channels:
        owner = next(t for t in spec.threats if ch.name.startswith(t.name) or not two)
        inner, outer = ch.gate
        assert abs(math.dist(inner, owner.center) - owner.radius_m) < GATE_TOLERANCE_M
        gate_dir = (outer[0] - inner[0], outer[1] - inner[1])
        assert abs(gate_dir[0] * d[0] + gate_dir[1] * d[1]) < 1e-6 * math.hypot(*gate_dir)
        assert math.hypot(*gate_dir) >= spec.safe_distance_m
    # and the generated mission passes every check
    _, mission = parse_mission(yaml.safe_dump(spec.model_dump(mode="json", exclude={"channels"})))
    assert mission.channels_generated


_JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                  st.lists(st.floats(-2000, 2000), max_size=3),
                  st.lists(st.lists(st.floats(-2000, 2000), min_size=2, max_size=2), max_size=4),
                  st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _paths(node: object, prefix: tuple[str | int, ...] = ()) -> list[tuple[str | int, ...]]:
    out: list[tuple[str | int, ...]] = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


_BASE = yaml.safe_load(PAPER4.read_text(encoding="utf-8"))
_FIELDS = _paths(_BASE)


@settings(max_examples=80, deadline=None)
@given(picks=st.lists(st.tuples(st.sampled_from(_FIELDS), _JUNK), min_size=1, max_size=3))
def test_any_broken_field_gives_a_mission_error_naming_it(
        picks: list[tuple[tuple[str | int, ...], object]]) -> None:
    """Whatever junk lands in whatever fields, loading ends in a Mission or a MissionError."""
    data = yaml.safe_load(PAPER4.read_text(encoding="utf-8"))
    for path, junk in picks:
        node: object = data
        try:
            for part in path[:-1]:
                node = node[part]  # type: ignore[index]
            node[path[-1]] = junk  # type: ignore[index]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier pick replaced a parent of this one
    try:
        parse_mission(yaml.safe_dump(data))
    except MissionError as exc:
        assert exc.errors and all(isinstance(e, str) and ": " in e for e in exc.errors)


def test_shipped_json_schema_is_current() -> None:
    """mission_configs/mission.schema.json (what the YAML files point editors at) is fresh."""
    shipped = json.loads((ROOT / "mission_configs" / "mission.schema.json").read_text("utf-8"))
    assert shipped == json_schema(), "regenerate: swarmplan schema --out " \
                                     "mission_configs/mission.schema.json"


def test_a_cruise_speed_without_headroom_is_warned_with_the_field_and_the_fix(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """SIH holds 9.62 m/s at its tilt limit: a 10 m/s plan leaves a late vehicle nothing to
    catch up with, 8.6 m/s (0.9 of it) does. Warned, not refused: the mission still flies."""
    fast = tmp_path / "fast.yaml"
    fast.write_text(PAPER4.read_text(encoding="utf-8").replace("speed_m_s: 8.0", "speed_m_s: 10.0"),
                    encoding="utf-8")
    assert main(["validate", str(fast)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "ok"
    assert out[2].startswith("warning: cruise.speed_m_s: 10 m/s leaves no headroom")
    assert "9.62 m/s" in out[2] and "plan at 8.6 m/s or less" in out[2]
    edge = tmp_path / "edge.yaml"
    edge.write_text(fast.read_text(encoding="utf-8").replace("speed_m_s: 10.0", "speed_m_s: 8.6"),
                    encoding="utf-8")
    assert main(["validate", str(edge)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2

"""sitl/docker-compose.yml, checked statically (no Docker engine here): every UAV's instance,
system id, ports, home, Zenoh endpoints and command line agree with each other, with PX4 SITL's
conventions, with the mission and with the CLI.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pymap3d
import pytest
import yaml

from tests.test_deploy import assert_run_command
from tests.test_deploy_zenoh import _load as load_zenoh_configs

REPO = Path(__file__).resolve().parent.parent
COMPOSE = REPO / "sitl" / "docker-compose.yml"
N_UAVS = 4
# `swarmplan-vehicle` flags from CONTRACTS.md, plus --bind (the sitl vehicle's local address).
VEHICLE_FLAGS = {"--port", "--sysid", "--home", "--speedup", "--bind"}

Services = dict[str, dict[str, Any]]


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load(COMPOSE.read_text())
    return loaded


@pytest.fixture(scope="module")
def services(compose: dict[str, Any]) -> Services:
    found: Services = compose["services"]
    return found


def _flags(command: list[str]) -> dict[str, str]:
    assert len(command) % 2 == 0, command
    return dict(zip(command[::2], command[1::2], strict=True))


def _uavs(services: Services) -> list[str]:
    return sorted(name for name in services if re.fullmatch(r"uav\d+", name))


def _by_uav(services: Services, suffix: str) -> dict[str, dict[str, Any]]:
    return {uav: services[f"{uav}-{suffix}"] for uav in _uavs(services)}


def _all_unique(values: list[Any]) -> bool:
    return len(values) == len(set(values))


def test_four_uavs_each_a_pod_with_vehicle_variants_and_an_agent(services: Services) -> None:
    uavs = _uavs(services)
    assert uavs == [f"uav{i}" for i in range(1, N_UAVS + 1)]
    expected = {f"{uav}{suffix}" for uav in uavs for suffix in ("", "-px4", "-sim", "-agent")}
    assert set(services) == expected
    for uav in uavs:
        pod = services[uav]
        assert pod["networks"] == ["swarm"]
        for suffix in ("-px4", "-sim", "-agent"):
            member = services[uav + suffix]
            # Same namespace as its pod: loopback API link, the pod's host name for Zenoh.
            assert member["network_mode"] == f"service:{uav}"
            assert "ports" not in member and "networks" not in member
            assert uav in member["depends_on"]
        assert services[uav + "-px4"]["profiles"] == ["px4"]
        assert services[uav + "-sim"]["profiles"] == ["sim"]
        assert "profiles" not in services[uav + "-agent"] and "profiles" not in pod


def test_one_bridge_network(compose: dict[str, Any]) -> None:
    assert compose["networks"] == {"swarm": {"driver": "bridge"}}


def test_px4_vehicles_follow_sitl_conventions(services: Services) -> None:
    instances = []
    for uav, px4 in _by_uav(services, "px4").items():
        command = px4["command"]
        assert command[0] == "-i" and "-d" in command  # instance, daemon (no interactive shell)
        instance = int(command[1])
        assert instance == int(uav[3:]) - 1  # MAV_SYS_ID = instance + 1 = the uav number
        assert instance <= 9  # above 9 PX4 collapses the API ports onto 14549
        instances.append(instance)
        env = px4["environment"]
        assert env["PX4_SIMULATOR"] == "sihsim" and env["PX4_SIM_MODEL"] == "sihsim_quadx"
        assert env["PX4_SYS_AUTOSTART"] == "10040"
        image = px4["image"]
        assert not image.endswith(":latest")
        assert re.search(r"px4io/px4-sitl:v\d+\.\d+\.\d+", image), image
    assert _all_unique(instances)


def _homes(services: Services) -> dict[str, tuple[float, float, float]]:
    homes = {}
    for uav, px4 in _by_uav(services, "px4").items():
        env = px4["environment"]
        homes[uav] = (
            float(env["PX4_HOME_LAT"]),
            float(env["PX4_HOME_LON"]),
            float(env["PX4_HOME_ALT"]),
        )
    return homes


def test_ports_ids_and_homes_agree_across_vehicle_agent_and_pod(services: Services) -> None:
    homes = _homes(services)
    api_ports, gcs_ports, sysids = [], [], []
    for uav in _uavs(services):
        instance = int(services[uav + "-px4"]["command"][1])
        api_port, gcs_port = 14540 + instance, 18570 + instance
        # QGroundControl reaches each vehicle's GCS port through the pod's published port.
        assert services[uav]["ports"] == [f"{gcs_port}:{gcs_port}/udp"]
        sim = _flags(services[uav + "-sim"]["command"])
        assert set(sim) <= VEHICLE_FLAGS, set(sim) - VEHICLE_FLAGS
        assert int(sim["--port"]) == api_port  # sends where PX4 instance i would
        assert int(sim["--sysid"]) == instance + 1
        assert sim["--bind"] == f"0.0.0.0:{gcs_port}"
        assert tuple(float(x) for x in sim["--home"].split(",")) == homes[uav]
        agent = _flags(services[uav + "-agent"]["command"])
        assert agent["--id"] == uav
        assert agent["--vehicle"] == f"udpin://0.0.0.0:{api_port}"
        api_ports.append(api_port)
        gcs_ports.append(gcs_port)
        sysids.append(instance + 1)
    assert _all_unique(api_ports) and _all_unique(gcs_ports) and _all_unique(sysids)
    assert _all_unique(list(homes.values()))


def test_sim_vehicle_command_matches_its_cli(services: Services) -> None:
    from sitl.cli import build_parser

    for sim in _by_uav(services, "sim").values():
        build_parser().parse_args(sim["command"])  # exits 2 on an unknown flag or a bad value


def test_agent_commands_match_the_cli_and_their_mounts(services: Services) -> None:
    for uav, agent in _by_uav(services, "agent").items():
        assert agent["image"] == services[uav]["image"] == services[uav + "-sim"]["image"]
        assert (COMPOSE.parent / agent["build"]["context"] / agent["build"]["dockerfile"]).is_file()
        flags = assert_run_command(["run", *agent["command"]])
        mounts = {}
        for volume in agent["volumes"]:
            source, target, mode = volume.split(":")
            assert mode == "ro"
            mounts[target] = COMPOSE.parent / source
        assert flags["--zenoh"] in mounts and flags["--mission"] in mounts
        assert mounts[flags["--zenoh"]].resolve() == REPO / "deploy/zenoh/peer-explicit.json5"
        assert mounts[flags["--zenoh"]].is_file()


def test_zenoh_endpoints_are_exactly_the_pods(services: Services) -> None:
    (config,) = load_zenoh_configs(REPO / "deploy/zenoh/peer-explicit.json5").values()
    assert config["scouting/multicast/enabled"] is False
    listen_port = config["listen/endpoints"][0].rsplit(":", 1)[1]
    hosts = set()
    for endpoint in config["connect/endpoints"]:
        match = re.fullmatch(r"tcp/([\w.-]+):(\d+)", endpoint)
        assert match, endpoint
        assert match.group(2) == listen_port
        hosts.add(match.group(1))
    assert hosts == set(_uavs(services))


def test_homes_are_the_mission_fleet_starts(services: Services) -> None:
    mission_path = REPO / "mission_configs" / "paper-4uav.yaml"
    mounted = {Path(v.split(":")[0]).name for v in services["uav1-agent"]["volumes"]}
    assert mission_path.name in mounted
    if not mission_path.exists():
        pytest.skip("mission_configs/paper-4uav.yaml not in this tree yet (config branch)")
    mission = yaml.safe_load(mission_path.read_text())
    origin = mission["origin"]
    starts = {uav["id"]: uav["start"] for uav in mission["fleet"]}
    for uav, (lat, lon, alt) in _homes(services).items():
        east, north, up = pymap3d.geodetic2enu(
            lat, lon, alt, origin["lat"], origin["lon"], origin["alt"]
        )
        assert east == pytest.approx(starts[uav][0], abs=0.5)
        assert north == pytest.approx(starts[uav][1], abs=0.5)
        assert up == pytest.approx(0.0, abs=0.5)

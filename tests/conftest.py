"""Fixtures shared by the whole-swarm flight modules (they declare ``FLIGHTS``), and the
``extended`` tier: tests marked ``extended`` (minutes each: most whole-swarm flights, the fresh
virtual environments) run in CI (``make test-all``, ``SWARMPLAN_ALL_FLIGHTS=1``), and are left
out of ``make test`` so that a local run stays within minutes on a loaded 2-core machine."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from tests.flights import FlightResult, Flights, module_flights

ALL_FLIGHTS = "SWARMPLAN_ALL_FLIGHTS"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect the ``extended`` tests unless ``SWARMPLAN_ALL_FLIGHTS=1`` (deselected, not
    skipped: a module's background flights start only for the selected tests)."""
    if os.environ.get(ALL_FLIGHTS) == "1":
        return
    extended = [item for item in items if item.get_closest_marker("extended") is not None]
    if extended:
        config.hook.pytest_deselected(items=extended)
        items[:] = [item for item in items if item.get_closest_marker("extended") is None]


def pytest_report_header(config: pytest.Config) -> str:
    if os.environ.get(ALL_FLIGHTS) == "1":
        return "extended tests: included (SWARMPLAN_ALL_FLIGHTS=1)"
    return f"extended tests: deselected (CI runs them: make test-all, or {ALL_FLIGHTS}=1)"



@pytest.fixture(scope="module")
def flights(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Flights]:
    """The module's ``FLIGHTS`` (keyed by test name), flown in the background on first use."""
    name = request.module.__name__.rsplit(".", 1)[-1]
    yield from module_flights(request, tmp_path_factory.mktemp(name), request.module.FLIGHTS)


@pytest.fixture
def flight(flights: Flights, request: pytest.FixtureRequest) -> FlightResult:
    """This test's flight (flown in the background with the module's others)."""
    return flights.take(request.node.originalname)

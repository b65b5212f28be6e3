"""Fixtures shared by the whole-swarm flight modules (they declare ``FLIGHTS``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.flights import FlightResult, Flights, module_flights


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

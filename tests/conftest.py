"""Shared fixtures. Every random draw in the tests is seeded."""

from __future__ import annotations

import pytest

import windcontrol  # noqa: F401  (enables float64 before any test builds arrays)


@pytest.fixture(scope="session")
def nwp400():
    from windcontrol.models.turbine import load_turbine

    return load_turbine("nwp400")


@pytest.fixture(scope="session")
def nrel5mw():
    from windcontrol.models.turbine import load_turbine

    return load_turbine("nrel5mw")

"""Shared fixtures. Every random draw in the tests is seeded."""

from __future__ import annotations

import os

# The suite neither reads nor fills a user's persistent JAX compilation cache (results never depend on what an
# earlier run left there; CI starts from a fresh clone): set before windcontrol (and with it JAX) is imported.
# Subprocesses of the tests inherit it. tests/test_startup.py checks the cache itself in temporary folders.
os.environ["WINDCONTROL_CACHE_DIR"] = "off"

import pytest  # noqa: E402

import windcontrol  # noqa: F401  (enables float64 before any test builds arrays)


@pytest.fixture(scope="session")
def nwp400():
    from windcontrol.models.turbine import load_turbine

    return load_turbine("nwp400")


@pytest.fixture(scope="session")
def nrel5mw():
    from windcontrol.models.turbine import load_turbine

    return load_turbine("nrel5mw")

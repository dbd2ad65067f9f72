"""Shared, session-scoped objects for the simulator tests: one turbine, plant and controller per kind, so every
test reuses the same compiled loops (compile time dominates these tests)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def nrel_plant(nrel5mw):
    return nrel5mw.plant("full")


@pytest.fixture(scope="session")
def nrel_ctrl(nrel5mw):
    from windcontrol.control.baseline import baseline_controller

    return baseline_controller(nrel5mw, dt=0.01)


@pytest.fixture(scope="session")
def nrel_act(nrel5mw):
    from windcontrol.sim import ActuatorLimits

    return ActuatorLimits.for_turbine(nrel5mw)

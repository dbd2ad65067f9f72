"""Scenario (issue 25 item 3): one way to build a closed-loop run. Bad input is refused at construction, naming the
field, what was expected and what was found; a scenario's run is the direct simulator call with the same arguments,
bit for bit (single run and batch)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from windcontrol.control.torque import OmegaSquaredController
from windcontrol.errors import ConfigError
from windcontrol.models.wind import wind_from_spec
from windcontrol.sim import ActuatorLimits, Sensor, simulate, simulate_batch
from windcontrol.tuning import registry
from windcontrol.tuning.scenario import Scenario, WindSpec

_LOG = ("omega_r", "torque_gen", "power", "omega_g_meas")


def _omega2(turbine, dt=0.01, T_filter=0.0):
    """A cheap controller (K ω², no design step) on the cheap two-mass plant: these tests check the plumbing."""
    return OmegaSquaredController(dt=dt, k_opt=turbine.k_opt, omega_min=turbine.operation.min_rotor_speed,
                                  torque_max=2 * turbine.operation.rated_power / turbine.operation.rated_rotor_speed,
                                  T_filter=T_filter)


@dataclass(frozen=True)
class Omega2Settings:
    """Settings of the test's registry entry."""

    T_filter: float = 0.0


@pytest.fixture
def own_registry(monkeypatch):
    """A copy of the registry with an ``omega2-test`` entry (gone after the test)."""
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    registry.register_controller("omega2-test", lambda t, dt, st: _omega2(t, dt, st.T_filter), Omega2Settings)


@pytest.fixture(scope="module")
def ctrl(nwp400):
    return _omega2(nwp400)


@pytest.fixture(scope="module")
def x0(nwp400):
    w0 = nwp400.operation.rated_rotor_speed * 0.8
    return np.array([w0, w0, nwp400.k_opt * w0**2 / nwp400.params.K_s])


def _same(a, b):
    assert list(a.signals) == list(b.signals)
    assert_array_equal(a.time, b.time)
    for k in a.signals:
        assert_array_equal(a[k], b[k], err_msg=k)  # the same call: bit for bit
    assert a.metadata == b.metadata


@pytest.mark.parametrize(("change", "message"), [
    ({"turbine": "nrel5mw"}, r"turbine: expected a Turbine .*found str"),
    ({"controller": object()}, r"controller: expected a DiscreteController \(with dt and step\), found object"),
    ({"plant_model": "three_mass"}, r"plant_model: expected one of \['rigid', 'two_mass', 'full'\], "
                                    r"found 'three_mass'"),
    ({"decimation": 0}, r"decimation: expected a positive integer, found 0"),
    ({"decimation": True}, r"decimation: expected a positive integer, found True"),
    ({"seeds": ()}, r"seeds: expected a non-empty sequence of non-negative integers, found \(\)"),
    ({"seeds": "12"}, r"seeds: expected a non-empty sequence .* found '12'"),
    ({"seeds": (1, -2)}, r"seeds: expected non-negative integers, found -2 in \[1, -2\]"),
    ({"seeds": (1.5,)}, r"seeds: expected non-negative integers, found 1.5"),
    ({"wind": None}, r"wind: expected a wind speed \[m/s\], a record or a non-empty list of records, found None"),
    ({"wind": []}, r"wind: expected .* found \[\]"),
    ({"wind": [12.0, 13.0], "seeds": (1, 2, 3)}, r"seeds: expected one seed per wind record \(2\), found 3"),
    ({"sensors": [Sensor(0.1)]}, r"sensors: expected a mapping of measurement name to Sensor"),
    ({"actuators": "rated"}, r"actuators: expected an ActuatorLimits, None \(no limits\) or 'turbine'.*found 'rated'"),
    ({"log": "omega_r"}, r"log: expected a sequence of signal names, found 'omega_r'"),
    ({"supervisor": "on"}, r"supervisor: expected a SupervisorSettings, None \(no supervisor\) or 'turbine'.*"
                           r"found 'on'"),
])
def test_bad_fields_are_refused_naming_the_field(nwp400, ctrl, change, message):
    kw = {"turbine": nwp400, "controller": ctrl, "wind": 8.0, "duration": 10.0, "plant_model": "two_mass", **change}
    with pytest.raises(ConfigError, match=message):
        Scenario(**kw)


def test_from_names_refusals(nwp400, ctrl, own_registry):
    with pytest.raises(ConfigError, match=r"controller: expected one of \[.*'omega2-test'.*\], found 'fuzzy'"):
        Scenario.from_names(nwp400, "fuzzy", 8.0, duration=10.0)
    with pytest.raises(ConfigError, match=r"controller\.T: expected a setting of controller 'omega2-test' among "
                                          r"\['T_filter'\], found 'T'"):
        Scenario.from_names(nwp400, "omega2-test", 8.0, duration=10.0, settings={"T": 0.5})
    with pytest.raises(ConfigError, match=r"settings: expected None with a controller object"):
        Scenario.from_names(nwp400, ctrl, 8.0, duration=10.0, settings={"T_filter": 0.5})
    with pytest.raises(ConfigError, match=r"dt_ctrl: expected the controller's dt = 0.01 s, found 0.02 s"):
        Scenario.from_names(nwp400, ctrl, 8.0, duration=10.0, dt_ctrl=0.02)
    batch = Scenario(nwp400, ctrl, [8.0, 9.0], 10.0, seeds=(1, 2))
    assert batch.is_batch
    with pytest.raises(ConfigError, match=r"expected a single run for simulate, found a batch.*use batch_kwargs"):
        batch.simulate_kwargs()


def test_defaults_and_the_registry_path(nwp400, ctrl, own_registry):
    sc = Scenario(nwp400, ctrl, 8.0, 10.0)
    assert sc.plant == nwp400.plant("full") and sc.dt_ctrl == 0.01 and not sc.is_batch
    assert sc.actuators == ActuatorLimits.for_turbine(nwp400)
    assert Scenario(nwp400, ctrl, 8.0, 10.0, actuators=None).actuators is None
    assert Scenario(nwp400, ctrl, 8.0, 10.0, plant_model="two_mass").plant == nwp400.plant("two_mass")
    built = Scenario.from_names("nwp400", "omega2-test", 8.0, duration=10.0, dt_ctrl=0.02,
                                settings={"T_filter": 0.5}, plant_model="two_mass")
    by_hand = _omega2(nwp400, 0.02, 0.5)
    assert built.dt_ctrl == 0.02 and built.turbine.name == "nwp400"
    leaves = jax.tree_util.tree_leaves
    for a, b in zip(leaves(built.controller.params), leaves(by_hand.params), strict=True):
        assert_array_equal(a, b)


def test_a_single_run_is_the_direct_simulate_call(nwp400, ctrl, x0):
    """IEC turbulence from a WindSpec, a noisy speed sensor (seeded), a torque rate limit, 20 s."""
    dt, T, seed = 0.01, 20.0, 4
    sensors = {"omega_g": Sensor(0.02)}
    lim = ActuatorLimits(lower={"torque_gen": 0.0}, upper={"torque_gen": 1e5}, rate={"torque_gen": 2e4})
    sc = Scenario.from_names(nwp400, ctrl, WindSpec("ntm", 8.0), duration=T, dt_plant=dt, plant_model="two_mass",
                             sensors=sensors, actuators=lim, decimation=10, seeds=(seed,), log=_LOG)
    sc = dataclasses.replace(sc, x0=x0)
    wind = wind_from_spec("ntm", 8.0, T, dt, seed, "B", turbine_class="I", rotor_diameter=2 * nwp400.radius,
                          hub_height=nwp400.hub_height)
    direct = simulate(nwp400.plant("two_mass"), ctrl, wind, duration=T, dt_plant=dt, x0=x0, sensors=sensors,
                      actuators=lim, log=list(_LOG), decimation=10, seed=seed)
    _same(sc.run(), direct)
    assert float(direct["omega_g_meas"].std()) > 0  # the noise and the turbulence are there


def test_a_batch_is_the_direct_simulate_batch_call(nwp400, ctrl, x0):
    """Two parameter sets on two wind records with common random numbers (2 x 2 runs), no actuator limits, 20 s."""
    dt, T = 0.01, 20.0
    t = dt * np.arange(round(T / dt) + 1)
    winds = [8.0 + 0.5 * np.sin(0.4 * t), 9.0 + 0.5 * np.sin(0.7 * t)]
    params = [ctrl.params, _omega2(nwp400, T_filter=2.0).params]
    sc = Scenario(nwp400, ctrl, winds, T, dt, plant_model="two_mass", actuators=None, decimation=10, seeds=(1, 2),
                  x0=x0, log=_LOG, controller_params=params, common_random_numbers=True)
    direct = simulate_batch(nwp400.plant("two_mass"), ctrl, winds, duration=T, dt_plant=dt, seeds=[1, 2],
                            controller_params=params, x0=x0, log=list(_LOG), decimation=10,
                            common_random_numbers=True)
    _same(sc.run(), direct)
    assert direct["omega_r"].shape[0] == 4


def test_a_supervised_run_is_the_supervised_controller_and_its_replay(nwp400):
    """``supervisor="turbine"``: the controller under the turbine's supervisor settings, the result annotated by
    ``annotate_supervisor`` — the same as wrapping and annotating by hand (what ``windcontrol simulate`` did in
    cli.py before), bit for bit. A step to 30 m/s (above nwp400's 25 m/s cut-out) so that the supervisor acts."""
    from windcontrol.control.baseline import baseline_controller
    from windcontrol.control.supervisor import SupervisedController, SupervisorSettings, annotate_supervisor, supervised

    dt, T = 0.01, 30.0
    t = dt * np.arange(round(T / dt) + 1)
    wind = np.where(t < 5.0, 20.0, 30.0)
    base = baseline_controller(nwp400, dt=dt)
    sc = Scenario(nwp400, base, wind, T, dt, decimation=10, supervisor="turbine")
    settings = SupervisorSettings.for_turbine(nwp400)
    assert sc.supervisor == settings and isinstance(sc.controller, SupervisedController)
    by_hand = supervised(base, settings)
    direct = annotate_supervisor(by_hand, simulate(nwp400.plant("full"), by_hand, wind, duration=T, dt_plant=dt,
                                                   actuators=ActuatorLimits.for_turbine(nwp400), decimation=10),
                                 approximate=True)
    res = sc.run()
    _same(res, direct)
    assert [x["cause"] for x in res.metadata["supervisor"]["transitions"]], "the supervisor never acted"
    again = dataclasses.replace(sc, duration=20.0)  # replace() does not wrap twice
    assert again.controller is sc.controller
    with pytest.raises(ConfigError, match=r"supervisor: expected None or the settings of the controller's own"):
        dataclasses.replace(sc, supervisor=SupervisorSettings.for_turbine(nwp400, overspeed_factor=1.1))


def test_a_plant_without_a_turbine(nwp400, ctrl, x0):
    """``turbine=None`` with a plant (the crane study's case): the turbine's defaults are refused by name, and the
    run is the direct call."""
    plant = nwp400.plant("two_mass")
    with pytest.raises(ConfigError, match=r"turbine: expected a Turbine .*or None with a plant, found None and no"):
        Scenario(None, ctrl, 8.0, 10.0)
    with pytest.raises(ConfigError, match=r"actuators: expected no 'turbine' without a turbine .*found 'turbine'"):
        Scenario(None, ctrl, 8.0, 10.0, plant=plant)
    with pytest.raises(ConfigError, match=r"supervisor: expected no 'turbine' without a turbine"):
        Scenario(None, ctrl, 8.0, 10.0, plant=plant, actuators=None, supervisor="turbine")
    sc = Scenario(None, ctrl, 8.0, 20.0, plant=plant, actuators=None, x0=x0, log=_LOG, decimation=10)
    direct = simulate(plant, ctrl, 8.0, duration=20.0, dt_plant=0.01, x0=x0, log=list(_LOG), decimation=10)
    _same(sc.run(), direct)

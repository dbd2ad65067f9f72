import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.errors import ConfigError
from windcontrol.models import wind as W
from windcontrol.sim import Sensor, plan_batch, simulate, simulate_batch

T, DT = 5.0, 0.01
LOG = ["omega_r", "omega_g_meas", "pitch", "torque_gen", "power", "wind"]


@pytest.fixture(scope="module")
def winds(nrel5mw):
    return W.kaimal_batch(14.0, T, DT, list(range(64)), hub_height=nrel5mw.hub_height)


def test_batch_over_64_seeds_equals_64_runs(nrel_plant, nrel_ctrl, nrel_act, winds):
    sens = {"omega_g": Sensor(noise_std=0.005)}
    x0, u0 = nrel_ctrl.initial_plant_state(nrel_plant, 14.0)
    kw = dict(duration=T, dt_plant=DT, x0=x0, u0=u0, sensors=sens, actuators=nrel_act, log=LOG)
    seeds = list(range(100, 164))
    batch = simulate_batch(nrel_plant, nrel_ctrl, list(winds.values), seeds=seeds, chunk_size=32, **kw)
    assert batch.batch_size == 64 and batch["omega_r"].shape == (64, 500)
    assert batch.metadata["seeds"] == seeds
    for i in range(64):
        one = simulate(nrel_plant, nrel_ctrl, winds.values[i], seed=seeds[i], **kw)
        sc = batch.scenario(i)
        for name in LOG:
            assert_allclose(sc[name], one[name], rtol=1e-12, atol=1e-12 * np.max(np.abs(one[name])), err_msg=name)


def test_common_random_numbers_grid(nrel_plant, nrel_ctrl, nrel_act, winds):
    """Two controller variants × 3 wind/noise realisations: each variant sees the same realisations."""
    p0 = nrel_ctrl.params
    p1 = p0._replace(kp=0.5 * p0.kp, ki=0.5 * p0.ki)
    x0, u0 = nrel_ctrl.initial_plant_state(nrel_plant, 14.0)
    kw = dict(duration=T, dt_plant=DT, x0=x0, u0=u0, sensors={"omega_g": Sensor(noise_std=0.005)},
              actuators=nrel_act, log=LOG)
    res = simulate_batch(nrel_plant, nrel_ctrl, list(winds.values[:3]), seeds=[7, 8, 9], controller_params=[p0, p1],
                         common_random_numbers=True, **kw)
    assert res.batch_size == 6
    assert res.metadata["batch"]["controller_variant"] == [0, 0, 0, 1, 1, 1]
    for s in range(3):
        assert_allclose(res["wind"][s], res["wind"][3 + s])
        ref = simulate(nrel_plant, nrel_ctrl, winds.values[s], seed=7 + s, controller_params=p1, **kw)
        assert_allclose(res.scenario(3 + s)["pitch"], ref["pitch"], rtol=1e-12, atol=1e-15)
    assert not np.allclose(res["pitch"][0], res["pitch"][3])  # the variants differ
    with pytest.raises(ConfigError, match=r"expected batched inputs of one length .*found \{'seeds': 3, "
                                          r"'wind': 2\}"):
        simulate_batch(nrel_plant, nrel_ctrl, list(winds.values[:2]), seeds=[1, 2, 3], **kw)


def test_per_scenario_initial_state(nrel_plant, nrel_ctrl, nrel_act):
    """A sweep over mean wind speeds: ``x0="operating_point"`` starts every scenario at its own equilibrium, the
    same as three single runs with their default x0; an explicit (B, n) x0 array equals single runs with each row."""
    means = [8.0, 14.0, 20.0]
    records = [np.full(int(T / DT) + 1, v) for v in means]
    kw = dict(duration=T, dt_plant=DT, actuators=nrel_act, log=LOG)
    res = simulate_batch(nrel_plant, nrel_ctrl, records, x0="operating_point", **kw)
    for i, v in enumerate(means):
        one = simulate(nrel_plant, nrel_ctrl, records[i], **kw)
        for name in LOG:  # same arithmetic in one vmap as in single runs: 1e-12 as in the seed test above
            assert_allclose(res.scenario(i)[name], one[name], rtol=1e-12, atol=1e-12 * np.max(np.abs(one[name])),
                            err_msg=f"{name} at {v} m/s")
    # in equilibrium at steady wind the speed stays put; a shared 14 m/s start would not at 8 m/s
    assert np.ptp(res["omega_r"][0]) < 1e-3 * np.mean(res["omega_r"][0])
    pairs = [nrel_ctrl.initial_plant_state(nrel_plant, v) for v in (9.0, 9.0, 16.0)]
    x0 = np.stack([p[0] for p in pairs])
    u0 = np.stack([p[1] for p in pairs])
    x0[1, 0] *= 1.05  # scenario 1: 5 % over-speed start on the same wind as scenario 0
    res2 = simulate_batch(nrel_plant, nrel_ctrl, [records[0]] * 3, x0=x0, u0=u0, **kw)
    for i in range(3):
        one = simulate(nrel_plant, nrel_ctrl, records[0], x0=x0[i], u0=u0[i], **kw)
        assert_allclose(res2.scenario(i)["omega_r"], one["omega_r"], rtol=1e-12)
    assert not np.allclose(res2["omega_r"][0], res2["omega_r"][1])


def test_per_scenario_initial_state_bad_input(nrel_plant, nrel_ctrl):
    rec = [np.full(11, 9.0)] * 2
    kw = dict(duration=0.1, dt_plant=DT)
    x_ok = nrel_ctrl.initial_plant_state(nrel_plant, 9.0)[0]
    with pytest.raises(ConfigError, match=r"found \{'wind': 2, 'x0': 3\}"):
        simulate_batch(nrel_plant, nrel_ctrl, rec, x0=np.stack([x_ok] * 3), **kw)
    with pytest.raises(ConfigError, match=r"x0\[1\]: expected \d+ finite values"):
        simulate_batch(nrel_plant, nrel_ctrl, rec, x0=np.stack([x_ok, np.full_like(x_ok, np.nan)]), **kw)
    with pytest.raises(ConfigError, match=r"x0: expected an array or 'operating_point', found 'trim'"):
        simulate_batch(nrel_plant, nrel_ctrl, rec, x0="trim", **kw)


def test_plan_batch_is_an_inspectable_index_grid(nrel_plant, nrel_ctrl):
    """Planning alone (no run): 2 controller variants × 3 seeds with common random numbers is the 6-scenario grid
    p · S + s; without them the inputs are zipped and must have one length."""
    variants = [nrel_ctrl.params, nrel_ctrl.params._replace(kp=2.0 * nrel_ctrl.params.kp)]
    plan = plan_batch(nrel_plant, nrel_ctrl, 11.0, dt_plant=0.01, seeds=[7, 8, 9], controller_params=variants,
                      common_random_numbers=True)
    assert plan.size == 6
    assert plan.controller_variant.tolist() == [0, 0, 0, 1, 1, 1]
    assert plan.realisation.tolist() == [0, 1, 2, 0, 1, 2]
    assert plan.scenario(4) == {"controller_variant": 1, "realisation": 1, "seed": 8}
    with pytest.raises(ConfigError, match=r"expected batched inputs of one length .* found \{'seeds': 3, "
                                          r"'controller_params': 2\}"):
        plan_batch(nrel_plant, nrel_ctrl, 11.0, dt_plant=0.01, seeds=[7, 8, 9], controller_params=variants)

"""Crane swing plant (SPEC §7): Appendix-A linearisation vs jax.jacfwd, pressure limits, cavitation flag, the
shipped plant file and its validation errors."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from windcontrol.errors import ConfigError
from windcontrol.linear import linearize
from windcontrol.models import hydraulic as hy
from windcontrol.models.plant import rk4_step

SPEC = hy.load_crane()
PRM = SPEC.params


def test_shipped_file_values():
    # bore 160 mm / rod 90 mm; k = Cq sqrt(2 Δp/ρ) = 0.67 sqrt(2·7e5/870)
    assert PRM.A1 == pytest.approx(np.pi / 4 * 0.16**2, rel=1e-14)
    assert PRM.A2 == pytest.approx(np.pi / 4 * (0.16**2 - 0.09**2), rel=1e-14)
    assert PRM.k == pytest.approx(0.67 * np.sqrt(2 * 7e5 / 870.0), rel=1e-14)
    assert (PRM.p_s, PRM.p_relief) == (140e5, 160e5)
    assert SPEC.mass_range == (1e6, 7e6)
    assert "cylinder.bore" in SPEC.spec.assumed
    plant = SPEC.plant()
    assert plant.state_names == ("p1", "p2", "x", "v")
    assert plant.input_names == ("u1", "u2")
    assert plant.disturbance_names == ("F_l", "m_eq")
    assert "angle" in plant.output_names and "cavitation" in plant.output_names
    sens = SPEC.sensors()
    assert sens["p1"].noise_std == 0.5e5 and sens["angle"].noise_std == 1e-3


@pytest.mark.parametrize("x0, u0, m", [
    ([60e5, 50e5, 0.175, 0.0], [0.0, 0.0], 4e6),
    ([80e5, 30e5, 0.05, 0.02], [2e-5, -1.5e-5], 1e6),
    ([45e5, 95e5, 0.30, -0.015], [-1e-5, 1.2e-5], 7e6),
    ([120e5, 20e5, 0.20, 0.03], [3.5e-5, -3e-5], 2.5e6),
])
def test_linearisation_equals_appendix_a(x0, u0, m):
    """jacfwd of the non-linear model equals the source's analytic Appendix-A matrices where the pressures
    are inside the compensated range (no limit active): relative 1e-10 (observed ~1e-16)."""
    ss = linearize(SPEC.plant(), x0, u0, [0.0, m])
    A, B = (np.asarray(M) for M in hy.appendix_a(PRM, x0, u0, m))
    scaleA, scaleB = np.abs(A).max(), np.abs(B).max()
    assert np.max(np.abs(ss.A - A)) <= 1e-10 * scaleA
    assert np.max(np.abs(ss.B - B)) <= 1e-10 * scaleB
    # and the load force / mass enter as SPEC §7 says
    assert ss.Bd[3, 0] == pytest.approx(-1.0 / m, rel=1e-12)


def test_compensated_flow_is_linear_and_limited():
    u = jnp.asarray(2e-5)
    assert float(hy.valve_flow(u, jnp.asarray(60e5), PRM)) == pytest.approx(PRM.k * 2e-5, rel=1e-14)
    # filling a chamber at supply pressure: no flow; draining at tank pressure: no flow
    assert float(hy.valve_flow(u, jnp.asarray(PRM.p_s), PRM)) == 0.0
    assert float(hy.valve_flow(-u, jnp.asarray(PRM.p_t), PRM)) == 0.0
    # half the compensator drop available: orifice law sqrt(1/2)
    q = float(hy.valve_flow(u, jnp.asarray(PRM.p_s - 0.5 * PRM.dp_comp), PRM))
    assert q == pytest.approx(PRM.k * 2e-5 * np.sqrt(0.5), rel=1e-12)


def _simulate(x, u, m, t_end, dt=5e-4):
    import jax

    plant = SPEC.plant()

    def body(xc, _):
        xn = rk4_step(plant, xc, jnp.asarray(u), jnp.asarray([0.0, m]), dt)
        return xn, xn

    x0 = jnp.asarray(x)
    _, xs = jax.lax.scan(body, x0, None, length=round(t_end / dt))
    return np.vstack([np.asarray(x0)[None], np.asarray(xs)])


def test_pressure_limits_and_cavitation_flag():
    """Full valve openings for 2 s, then the valves closed while the mass coasts: the driven chamber never
    exceeds the supply pressure through the valve, the compressed one is held near the 160 bar relief
    setting, the expanding one falls to ~0 Pa but never negative, and the cavitation output flags it."""
    x0 = [60e5, 60e5 * PRM.A1 / PRM.A2, 0.05, 0.0]
    umax = SPEC.u_max
    xs1 = _simulate(x0, [umax, -umax], 2e6, 2.0)
    # RK4 at 0.5 ms on the orifice-law cusp may overshoot by a few hundredths of a bar: allow 0.1 bar
    assert xs1[:, 0].max() <= PRM.p_s + 0.1e5
    assert xs1[:, 1].min() >= PRM.p_t * (1 - 1e-6)
    assert xs1[-1, 3] > 0.02  # moving
    xs2 = _simulate(xs1[-1], [0.0, 0.0], 2e6, 0.3)
    assert xs2[:, 0].min() >= 0.0
    assert xs2[:, 0].min() < PRM.p_cav  # chamber 1 cavitates while the mass coasts
    # the relief valve (conductance 4e-10 m³/(s Pa)) holds it within 15 bar above the setting (pressure override)
    assert xs2[:, 1].max() < PRM.p_relief + 15e5
    assert xs2[:, 1].max() > PRM.p_relief
    y = np.array([np.asarray(hy.crane_outputs(jnp.asarray(x), jnp.zeros(2), jnp.asarray([0.0, 2e6]), PRM))
                  for x in xs2])
    names = hy.OUTPUT_NAMES
    cav = y[:, names.index("cavitation")]
    assert cav.max() == 1.0 and cav[0] == 0.0
    assert np.array_equal(cav == 1.0, y[:, names.index("p_low")] < PRM.p_cav)
    np.testing.assert_allclose(y[:, names.index("angle")], PRM.angle_ratio * xs2[:, 2], rtol=1e-14)


def test_reference_pressures_balance_force():
    p1, p2 = hy.reference_pressures(PRM, 0.02, 1e4, 60e5)
    assert PRM.A1 * p1 - PRM.A2 * p2 == pytest.approx(1e4 + PRM.Bp * 0.02, rel=1e-12)
    assert float(hy.lowest_pressure(jnp.asarray(1e5), jnp.asarray(1e8))) == pytest.approx(1e5, rel=1e-3)


# ------------------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------------------
def _write(tmp_path, text_from, text_to):
    src = SPEC.path.read_text()
    assert text_from in src
    p = tmp_path / "crane.toml"
    p.write_text(src.replace(text_from, text_to))
    return p


@pytest.mark.parametrize("old, new, match", [
    ('dead_volume_1 = "1.5 l"', 'dead_volume_1 = "-0.5 l"', r"crane\.toml: field 'cylinder\.dead_volume_1': "
                                                            r"expected a positive volume, found '-0\.5 l'"),
    ('rod = "90 mm"', 'rod = "170 mm"', r"field 'cylinder\.rod': expected a rod diameter below the bore"),
    ('mass_min = "1.0e6 kg"', 'mass_min = "8e6 kg"', r"field 'load\.mass_min': expected mass_min < mass_max"),
    ('mass_min = "1.0e6 kg"', 'mass_min = "7.0e6 kg"', r"field 'load\.mass_min': expected mass_min < mass_max"),
    ('dead_volume_2 = "1.5 l"', 'dead_volume_2 = "0 l"', r"field 'cylinder\.dead_volume_2': expected a positive "
                                                         r"volume"),
    ('rod = "90 mm"', 'rod = "160 mm"', r"field 'cylinder\.rod': expected a rod diameter below the bore"),
    ('bore = "160 mm"', 'bore = "160 furlong"', r"field 'cylinder\.bore': expected a unit of length"),
    ('relief_pressure = "160 bar"', 'relief_pressure = "120 bar"', r"field 'valves\.supply_pressure'"),
    ('[sensors]', '[sensors]\nspeed_noise = 1', r"field 'sensors\.speed_noise': expected no such field"),
    ('friction = "2.0e6 N s/m"', '', r"field 'cylinder\.friction': expected a value, found none"),
])
def test_plant_file_errors_name_file_and_field(tmp_path, old, new, match):
    with pytest.raises(ConfigError, match=match):
        hy.load_crane(_write(tmp_path, old, new))


def test_unknown_name_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"crane: expected a shipped plant name"):
        hy.load_crane("no_such_crane")
    p = tmp_path / "bad.toml"
    p.write_text("name = [")
    with pytest.raises(ConfigError, match=r"bad\.toml: expected valid TOML"):
        hy.load_crane(p)


def test_out_of_range_mass():
    with pytest.raises(ConfigError, match=r"settings\.m: expected an equivalent mass in \[1e\+06, 7e\+06\] kg"):
        SPEC.check_mass([2e6, 9e6], "settings.m")
    SPEC.check_mass(1e6)


def test_params_are_a_pytree():
    import jax

    leaves = jax.tree_util.tree_leaves(PRM)
    assert len(leaves) == len(dataclasses.fields(PRM))

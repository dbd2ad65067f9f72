import control
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.errors import ConfigError
from windcontrol.linear import StateSpace, c2d, d2c, linearize, modes, trim, zeros
from windcontrol.models import aero


def test_two_mass_modes_gamma_zero(nwp400):
    """Converter-fed (μ = 0), γ = 0: pair at √(Ks(JT+JG)/(JT JG)), anti-resonance at √(Ks/JT), to 1e-9."""
    p = nwp400.params
    ss = linearize(nwp400.plant("two_mass", aero=False), jnp.zeros(3), jnp.zeros(1), jnp.zeros(1))
    pair = modes(ss).oscillatory()
    assert pair.wn.size == 1
    assert_allclose(pair.wn[0], np.sqrt(p.K_s * (p.J_t + p.J_g) / (p.J_t * p.J_g)), rtol=1e-9)
    assert_allclose(pair.wn[0], 16.8, atol=0.01)
    z = zeros(ss, "torque_gen", "omega_g")
    assert_allclose(np.abs(z), np.sqrt(p.K_s / p.J_t), rtol=1e-9)
    assert_allclose(np.abs(z[0]), 9.26, atol=0.01)


def test_jacfwd_equals_analytic_spec_matrices(nwp400):
    p = nwp400.params
    plant = nwp400.plant("two_mass")
    wind = 9.0
    lam = nwp400.tsr_opt
    w0 = lam * wind / p.radius
    qa = float(aero.torque_aero(p.cp_model, w0, wind, 0.0, p.radius, p.rho))
    x0 = np.array([w0, w0, qa / p.K_s])
    ss = linearize(plant, x0, [qa], [wind])
    gamma, c = aero.linearization_coefficients(p.cp_model, w0, wind, 0.0, p.radius, p.rho)
    JT, JG, Ks, Bs = p.J_t, p.J_g, p.K_s, p.B_s
    A = np.array([[(gamma - Bs) / JT, Bs / JT, -Ks / JT], [Bs / JG, -Bs / JG, Ks / JG], [1, -1, 0]])
    B = np.array([[0], [-1 / JG], [0]])
    assert_allclose(ss.A, A, rtol=1e-12, atol=1e-12 * np.abs(A).max())
    assert_allclose(ss.B, B, rtol=1e-12)
    assert_allclose(ss.Bd, [[c / JT], [0], [0]], rtol=1e-12)
    assert ss.output_names[0] == "omega_g"
    assert_allclose(ss.C[0], [0, 1, 0])


def test_modes_agree_with_python_control(nwp400, nrel5mw):
    for tb in (nwp400, nrel5mw):
        ss = linearize(tb.plant("two_mass"), [1.0, 1.0, 0.0], [0.0], [8.0])
        wn, zeta, poles = control.damp(ss.to_control(), doprint=False)
        m = modes(ss)
        assert_allclose(np.sort(m.wn), np.sort(wn), rtol=1e-10)
        assert_allclose(np.sort(m.zeta), np.sort(zeta), rtol=1e-8, atol=1e-12)
        assert_allclose(np.sort_complex(ss.poles()), np.sort_complex(control.poles(ss.to_control())), rtol=1e-10)


def test_python_control_round_trip(nwp400):
    ss = linearize(nwp400.plant("two_mass"), [4.0, 4.0, 0.0], [0.0], [9.0])
    back = StateSpace.from_control(ss.to_control())
    assert_allclose(back.A, ss.A)
    assert back.state_names == ss.state_names and back.output_names == ss.output_names


def test_c2d_d2c_round_trip_and_against_control(nwp400):
    ss = linearize(nwp400.plant("two_mass"), [4.0, 4.0, 0.0], [0.0], [9.0]).select(["torque_gen"], ["omega_g"])
    for method in ("zoh", "tustin"):
        d = c2d(ss, 0.05, method)
        ref = control.c2d(ss.to_control(), 0.05, method)
        assert_allclose(np.sort_complex(d.poles()), np.sort_complex(control.poles(ref)), rtol=1e-10)
        assert_allclose(d.freqresp([1.0, 10.0]), ref.frequency_response([1.0, 10.0]).frdata.transpose(2, 0, 1),
                        rtol=1e-9)
        back = d2c(d, method)
        assert_allclose(back.A, ss.A, rtol=1e-8, atol=1e-8 * np.abs(ss.A).max())
        assert_allclose(back.freqresp([3.0]), ss.freqresp([3.0]), rtol=1e-8)


def test_trim_region2(nwp400):
    """Trim at fixed generator torque = K ω² solution: free input found given a fixed speed."""
    p = nwp400.params
    wind = 8.0
    w_opt = nwp400.tsr_opt * wind / p.radius
    res = trim(nwp400.plant("two_mass"), [w_opt, w_opt, 0.0], [0.0], [wind], free_inputs=(0,), fixed_states=(0,))
    qa = float(aero.torque_aero(p.cp_model, w_opt, wind, 0.0, p.radius, p.rho))
    assert_allclose(res.u[0], qa, rtol=1e-10)
    assert_allclose(res.x[1], w_opt, rtol=1e-12)
    assert_allclose(res.x[2] * p.K_s, qa, rtol=1e-10)


def test_bad_vectors_rejected(nwp400):
    with pytest.raises(ConfigError, match=r"x0: expected a vector of length 3, found shape \(2,\)"):
        linearize(nwp400.plant("two_mass"), [1.0, 1.0], [0.0], [8.0])

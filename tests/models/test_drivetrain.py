import jax
import jax.numpy as jnp
import numpy as np
from numpy.testing import assert_allclose

from windcontrol.models import drivetrain, generator, pitch
from windcontrol.models.plant import rk4_step


def _energy_drift(tb, dt, T=20.0):
    p = tb.plant("two_mass", aero=False).with_params(tb.with_params(B_s=0.0).params)
    x0 = jnp.array([1.0, 0.9, 1e-3])
    u = jnp.zeros(1)
    d = jnp.zeros(1)
    n = int(round(T / dt))

    def body(x, _):
        return rk4_step(p, x, u, d, dt), None

    xT, _ = jax.lax.scan(body, x0, None, length=n)
    e = lambda x: drivetrain.two_mass_energy(x[0], x[1], x[2], p.params.J_t, p.params.J_g, p.params.K_s)  # noqa
    return abs(float(e(xT) - e(x0))) / float(e(x0))


def test_energy_conserved_to_integrator_order(nwp400):
    """No aero torque, damping or generator torque: ½JTωT²+½JGωG²+½Ksθ² is constant up to the integrator.
    On a linear oscillator RK4's amplification is |R(iθ)|² = 1 − θ⁶/72 + O(θ⁸) (θ = ωn·dt), so the energy
    drift over a fixed time scales as dt⁵: halving dt must cut it by 2⁵ = 32 (accept 28…36, the O(θ⁸) terms
    at θ ≤ 0.07 are < 1 %)."""
    d1 = _energy_drift(nwp400, 0.004)
    d2 = _energy_drift(nwp400, 0.002)
    assert d1 < 1e-6
    assert 28 < d1 / d2 < 36


def test_referral_helpers():
    assert drivetrain.inertia_to_lss(534.116, 97.0) == 534.116 * 97**2
    assert drivetrain.torque_to_lss(10.0, 97.0) == 970.0
    assert drivetrain.speed_to_hss(1.0, 97.0) == 97.0


def test_pmsg_power_balance_and_circuit():
    c = generator.PmsgCircuit(k_e=0.06)
    om = 50.0
    op = generator.pmsg_operating_point(c, om, 5.0)
    we = 4 * om
    i = 0.06 * we / np.hypot(0.8485 + 5.0, we * 2.358e-3)
    assert_allclose(float(op.current), i, rtol=1e-13)
    assert_allclose(float(op.voltage), i * 5.0, rtol=1e-13)
    assert_allclose(float(op.torque) * om, 3 * i**2 * (0.8485 + 5.0), rtol=1e-12)  # mechanical = Joule heat
    # More load resistance at fixed speed: less current, less torque.
    assert float(generator.pmsg_operating_point(c, om, 20.0).torque) < float(op.torque)


def test_induction_stiffness_and_lag():
    assert generator.induction_torque(1.02, 1.0, 1e5) == 1e5 * 0.02 or abs(
        generator.induction_torque(1.02, 1.0, 1e5) - 2000.0) < 1e-9
    assert generator.converter_torque_derivative(0.0, 1.0, 0.5) == 2.0


def test_pitch_rate_limit_holds():
    rate_max = 0.1

    def f(x):
        dp, dr = pitch.pitch_actuator_derivatives(x[0], x[1], 0.5, 10.0, 0.7, rate_max, 0.0, 1.5)
        return jnp.stack([dp, dr])

    x = jnp.zeros(2)
    peak = 0.0
    for _ in range(400):  # 4 s, explicit Euler is enough to check the limit logic
        x = x + 0.01 * f(x)
        peak = max(peak, float(f(x)[0]))
    assert peak <= rate_max + 1e-12
    assert abs(float(x[0]) - 0.4) < 0.05  # still moving at the limited rate: 0.1 rad/s × 4 s

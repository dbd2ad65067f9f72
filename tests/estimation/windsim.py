"""Test-only closed-loop truth for the wind observers.

`simulate_ntm` runs the package's simulator (baseline controller, full plant) in Kaimal NTM rotor-effective wind.
The older helpers below step a plant directly for the two-mass region-2 loop of Novak's filter:

The turbine's own plant (`load_turbine(name).plant(...)`) is stepped with `rk4_step` under `lax.scan`, with
a seeded rotor-effective wind: mean + first-order (Markov) turbulence with the IEC NTM standard deviation
σ1 = I_ref (0.75 V + 5.6) (class A, I_ref = 0.16) and time constant L/V, L = 8.1 Λ1 = 340.2 m (Kaimal length at
hub heights ≥ 60 m; first-order spectrum with the same zero-frequency level as Kaimal). No rotor averaging is
applied, which makes the wind rougher than a real rotor-effective wind (a conservative test).
Controller: region-2 law Tg = min(k_opt ω_g², rated torque) and a gain-scheduled PI on generator speed to
pitch (NREL 5-MW baseline gains converted to the low-speed side, GK = 1/(1 + β/0.11)).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
import scipy.signal

import windcontrol
from windcontrol.models import aero
from windcontrol.models.plant import rk4_step

I_REF = 0.16
L_KAIMAL = 8.1 * 42.0


@functools.cache
def turbine(name: str) -> windcontrol.models.turbine.Turbine:
    """Loaded once per test session (its first ``k_opt`` runs an eager cp-maximum search, ≈ 4 s)."""
    t = windcontrol.load_turbine(name)
    t.k_opt  # noqa: B018  (warm the cached property)
    return t


def ntm_sigma(v: float) -> float:
    return I_REF * (0.75 * v + 5.6)


def wind_series(v_mean: float, n: int, dt: float, seed: int) -> np.ndarray:
    T = L_KAIMAL / v_mean
    a = np.exp(-dt / T)
    g = ntm_sigma(v_mean) * np.sqrt(1 - a * a)
    e = np.random.default_rng(seed).normal(size=n)
    e[0] = 0.0
    return v_mean + scipy.signal.lfilter([g], [1.0, -a], e)


def initial_state(t: windcontrol.models.turbine.Turbine, v: float) -> np.ndarray:
    p = t.params
    w_rated = t.operation.rated_rotor_speed
    w = min(t.tsr_opt * v / p.radius, w_rated)
    tg = min(t.k_opt * w**2, t.rated_torque)
    pitch = 0.0
    if t.tsr_opt * v / p.radius > w_rated:
        def excess(b):
            return float(aero.torque_aero(p.cp_model, w, v, b, p.radius, p.rho)) - tg
        pitch = scipy.optimize.brentq(excess, 0.0, 0.6)
    return np.array([w, w, tg / p.K_s, pitch, 0.0, tg, 0.0, 0.0])


def simulate_ntm(name: str, means: tuple[float, ...], n: int, dt: float, seeds: tuple[int, ...], noise_seed: int):
    """Closed loop of ``name``'s full plant with the baseline controller (``windcontrol.sim.simulate_batch``) in
    seeded IEC NTM class-A Kaimal turbulence through the rotor-effective-wind filter, one scenario per mean wind.

    Returns the turbine, the rotor-effective winds (B, n) [m/s], the states (B, n, 8) and noisy sensors
    (B, n, 3) = [omega_g, torque_gen, pitch] (noise std 1e-3 rad/s, 0.5 % of rated torque, 0.1°).
    """
    from windcontrol.control.baseline import baseline_controller
    from windcontrol.models import wind as W
    from windcontrol.sim import simulate_batch

    t = turbine(name)
    plant = t.plant("full")
    winds = np.stack([W.rotor_effective(W.kaimal(v, (n - 1) * dt, dt, s, hub_height=t.hub_height,
                                                 turbulence_class="A"), t.radius).values[:n]
                      for v, s in zip(means, seeds, strict=True)])
    ctrl = baseline_controller(t, dt)
    # every scenario starts from its own mean wind's operating point: one run each (batch of 1), same compilation
    names = list(plant.state_names)
    runs = []
    for w in winds:
        x0, u0 = ctrl.initial_plant_state(plant, float(w[0]))
        runs.append(simulate_batch(plant, ctrl, [w], duration=n * dt, dt_plant=dt, seeds=[0], x0=x0, u0=u0,
                                   log=names))
    xs = np.stack([np.stack([r[nm][0] for nm in names], axis=-1) for r in runs])
    rng = np.random.default_rng(noise_seed)
    noise = rng.normal(size=xs.shape[:2] + (3,)) * np.array([1e-3, 0.005 * t.rated_torque, np.deg2rad(0.1)])
    sensors = np.stack([xs[..., 1], xs[..., 5], xs[..., 3]], axis=-1) + noise
    return t, winds, xs, sensors


def simulate(name: str, winds: np.ndarray, dt: float, seed: int):
    """Closed loop for each row of ``winds`` (batch under vmap). Returns states (B, N, 8) and sensors (B, N, 3)
    = [omega_g + noise, torque_gen + noise, pitch + noise]."""
    t = turbine(name)
    plant = t.plant("full")
    p = t.params
    w_rated, k_opt, tq_rated = t.operation.rated_rotor_speed, t.k_opt, t.rated_torque
    kp, ki = 0.01882681 * p.gearbox_ratio, 0.008068634 * p.gearbox_ratio

    def run(x0, wind):
        def body(carry, wk):
            x, integ = carry
            wg = x[1]
            tq = jnp.minimum(k_opt * wg**2, tq_rated)
            gk = 1.0 / (1.0 + x[3] / 0.11)
            err = wg - w_rated
            integ = jnp.clip(integ + ki * gk * err * dt, 0.0, 0.5)
            pitch_cmd = jnp.clip(kp * gk * err + integ, 0.0, 0.5)
            xn = rk4_step(plant, x, jnp.stack([tq, pitch_cmd]), jnp.atleast_1d(wk), dt)
            return (xn, integ), x

        (_, _), xs = jax.lax.scan(body, (x0, x0[3]), wind)
        return xs

    x0 = np.stack([initial_state(t, float(np.mean(w[:100]))) for w in winds])
    xs = np.asarray(jax.jit(jax.vmap(run))(jnp.asarray(x0), jnp.asarray(winds)))
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=xs.shape[:2] + (3,)) * np.array([1e-3, 0.005 * tq_rated, np.deg2rad(0.1)])
    sensors = np.stack([xs[..., 1], xs[..., 5], xs[..., 3]], axis=-1) + noise
    return t, xs, sensors


def simulate_two_mass(name: str, wind: np.ndarray, dt: float, seed: int):
    """Region-2 closed loop of the two-mass plant (Tg = k_opt ω_g²); returns (turbine, states, u, ω_g + noise)."""
    t = turbine(name)
    plant = t.plant("two_mass")
    k_opt = t.k_opt
    x0 = initial_state(t, float(np.mean(wind[:100])))[:3]

    def body(x, wk):
        u = jnp.atleast_1d(k_opt * x[1] ** 2)
        return rk4_step(plant, x, u, jnp.atleast_1d(wk), dt), (x, u)

    _, (xs, us) = jax.jit(lambda w: jax.lax.scan(body, jnp.asarray(x0), w))(jnp.asarray(wind))
    xs, us = np.asarray(xs), np.asarray(us)
    y = xs[:, 1] + np.random.default_rng(seed).normal(size=xs.shape[0]) * 1e-3
    return t, xs, us, y

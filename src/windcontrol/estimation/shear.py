"""The rotor as a wind sensor (SPEC §4.3, Bottasso): :func:`estimate_shear` reconstructs the 1P terms V_s, V_c of
the inflow V(t, ψ) = V_0 + V_s sin ψ + V_c cos ψ from the blade-root moments of the azimuth rotor model
(:mod:`windcontrol.models.rotor`); :func:`fit_shear` turns them into that model's shear (α, κ), the design model of a
cyclic-pitch law (:mod:`windcontrol.control.ipc`) when the shear is measured rather than known.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from windcontrol.errors import DataError
from windcontrol.linear.periodic import linear_periodic
from windcontrol.models.plant import Plant
from windcontrol.models.rotor import XB_FLAP, XB_FLAP_RATE, XB_OMEGA, XB_PITCH, wind_harmonics

__all__ = ["estimate_shear", "fit_shear"]

_TWO_PI = 2.0 * math.pi


def fit_shear(plant: Plant, wind: float, vs: float, vc: float, *, tol: float = 1e-9, max_iterations: int = 30
              ) -> Plant:
    """The rotor as a sensor, closed: a copy of ``plant`` whose vertical shear exponent α and horizontal shear κ
    reproduce the 1P coefficients V_s, V_c [m/s] of the blade-local wind at ``wind`` [m/s] (e.g. from
    :func:`estimate_shear`), tower shadow, tilt and everything else kept — the design model for a cyclic-pitch
    law when the shear is measured rather than known. Newton on (α, κ) with a forward-difference Jacobian (the map
    is smooth and nearly diagonal: V_s ∝ κ, V_c grows with α).

    Parameters
    ----------
    wind : hub wind [m/s];  vs, vc : target V_s, V_c [m/s];  tol : on |V(α, κ) − target| [m/s]

    Raises
    ------
    DataError
        Non-finite targets; a fit outside the model's range (α < 0); no convergence within ``max_iterations``.
    """
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in (wind, vs, vc)) or wind <= 0:
        raise DataError(f"wind, vs, vc: expected a positive wind and finite shear terms [m/s], found "
                        f"{wind!r}, {vs!r}, {vc!r}")
    target = np.array([vs, vc], dtype=float)

    def harmonics(z):
        q = replace(plant, params=replace(plant.params, shear=float(z[0]), shear_h=float(z[1])))
        return np.array(wind_harmonics(q, wind)[1:]), q

    z = np.array([plant.params.shear, plant.params.shear_h], dtype=float)
    for _ in range(max_iterations):
        h, q = harmonics(z)
        r = h - target
        if np.max(np.abs(r)) <= tol:
            if z[0] < 0:
                raise DataError(f"vc: expected a vertical 1P term that a shear exponent >= 0 explains, found "
                                f"{vc:.4g} m/s (fitted α = {z[0]:.3g})")
            return q
        J = np.column_stack([(harmonics(z + dz)[0] - h) / dz[k] for k, dz in
                             enumerate(np.diag([1e-6, 1e-6]))])
        z = z - np.linalg.solve(J, r)
    raise DataError(f"vs, vc: expected shear terms the model can reproduce within {max_iterations} Newton steps, "
                    f"found a residual of {np.max(np.abs(r)):.3g} m/s")


def estimate_shear(result: Any, plant: Plant, turbine: Any, wind: float, t_from: float) -> tuple[float, float]:
    """The rotor as a sensor: V_s, V_c [m/s] from the blade-root moments (and the pitch angles).

    The multi-blade (Coleman) transform of the root moments, ``(2/3) Σ_i M_i e^{−jψ_i}``, averaged over ``t ≥
    t_from``, is the 1P phasor of the moment response; removing the measured pitch's contribution and dividing by
    the frequency response G(jΩ) of one blade's linearised flap dynamics from its local wind to its root moment
    (with aerodynamic damping, from ``jax.jacfwd`` of the model) gives the wind phasor ``V_c − j V_s``. With rotor
    up-tilt the known 1P of the tangential speed (U_0 sin θ_t sin ψ_i, U_0 the mean local wind) is removed first
    through the linearised ∂q̈/∂(ω r_c), and the out-of-plane phasor is divided by cos θ_t.

    Raises
    ------
    DataError
        Fewer than one revolution after ``t_from``.
    """
    sel = np.asarray(result.time) >= t_from
    psi = np.asarray(result["azimuth"])[sel]
    if psi.size < 2 or psi[-1] - psi[0] < _TWO_PI:
        raise DataError(f"t_from: expected at least one revolution of data after {t_from:g} s, found "
                        f"{(psi[-1] - psi[0]) if psi.size else 0.0:.3g} rad")
    A, B, xb, u, w = linear_periodic(replace(plant, params=replace(plant.params, shear=0.0, shear_h=0.0,
                                                                      shadow=0.0, tilt=0.0)), turbine, wind, 4,
                                     "uniform")
    # one blade: states (q, q̇) driven by its wind (through the q̇ column, since V_eff = V − q̇) and its pitch
    q1, qd1, b1 = XB_FLAP.start, XB_FLAP_RATE.start, XB_PITCH.start  # blade 1's flap, flap rate and pitch in x̄
    Ab = A[0][np.ix_([q1, qd1], [q1, qd1])]
    g_v = -A[0][qd1, qd1] - plant.params.flap_damping / plant.params.flap_mass  # ∂q̈/∂V = −∂q̈/∂q̇ (aero part)
    g_b = A[0][qd1, b1]  # ∂q̈/∂β_1
    kq = plant.params.r_c * plant.params.flap_stiffness
    H = kq * np.linalg.solve(1j * w * np.eye(2) - Ab, np.array([0.0, 1.0]))[0]  # M per unit q̈ forcing
    phasor_m, phasor_b = 0j, 0j
    for i in range(3):
        e = np.exp(-1j * (psi + _TWO_PI * i / 3))
        phasor_m += np.mean(np.asarray(result[f"root_moment_{i + 1}"])[sel] * e)
        phasor_b += np.mean(np.asarray(result[f"pitch_{i + 1}"])[sel] * e)
    phasor_m *= 2.0 / 3.0
    phasor_b *= 2.0 / 3.0
    # known rotor up-tilt: the in-plane wind U_0 sin θ_t sin ψ_i adds to the tangential speed ω r_c (phasor
    # −j U_0 sin θ_t), acting through ∂q̈/∂(ω r_c); the rest is the out-of-plane wind U cos θ_t
    tilt = plant.params.tilt
    g_t = A[0][qd1, XB_OMEGA] / plant.params.r_c
    tilt_ph = -1j * wind_harmonics(plant, wind)[0] * math.sin(tilt) if tilt != 0.0 else 0.0
    v_ph = (phasor_m / H - g_b * phasor_b - g_t * tilt_ph) / g_v / math.cos(tilt)
    return float(-v_ph.imag), float(v_ph.real)

"""The computation behind ``windcontrol identify --model greybox``: a record, a shipped turbine's two-mass
drive train as the initial guess, the free parameters and the noise model → estimates with standard
deviations, 95 % intervals, correlations and flags (JSON-ready; the CLI only formats it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from windcontrol.errors import ConfigError, DataError
from windcontrol.ident.data import load_record
from windcontrol.ident.disturbance import KINDS, TwoMassLinearParams, two_mass_linear_plant
from windcontrol.ident.greybox import GreyBox

__all__ = ["greybox_from_file", "parse_free", "parse_disturbance"]

FREE_NAMES = ("J_t", "J_g", "K_s", "B_s", "gamma")


def parse_free(text: str) -> tuple[str, ...]:
    """``"J_t,J_g,K_s"`` → names, each one of the two-mass parameters."""
    names = tuple(p.strip() for p in str(text).split(",") if p.strip())
    if not names:
        raise ConfigError(f"free: expected a comma-separated list of {list(FREE_NAMES)}, found {text!r}")
    for nm in names:
        if nm not in FREE_NAMES:
            raise ConfigError(f"free: expected names from {list(FREE_NAMES)}, found {nm!r}")
    if len(set(names)) != len(names):
        raise ConfigError(f"free: expected each parameter once, found {list(names)}")
    return names


def parse_disturbance(text: str) -> dict[str, str]:
    """``"torque_wind:first_order"`` (several separated by commas) → ``{name: kind}``."""
    out = {}
    for part in str(text).split(","):
        name, _, kind = part.strip().partition(":")
        kind = kind or "first_order"
        if not name or kind not in KINDS:
            raise ConfigError(f"disturbance: expected name:kind with kind in {list(KINDS)}, found {part!r}")
        out[name] = kind
    return out


def _initial_guess(turbine: str, variant: str | None, wind: float | None) -> tuple[TwoMassLinearParams, dict]:
    from windcontrol.models import aero
    from windcontrol.models.turbine import load_turbine

    t = load_turbine(turbine, variant=variant) if variant else load_turbine(turbine)
    p = t.params
    w = float(wind) if wind is not None else 0.9 * float(t.operation.wind_rated)
    if not (math.isfinite(w) and w > 0):
        raise ConfigError(f"wind: expected a positive operating-point wind speed [m/s], found {wind}")
    omega = t.tsr_opt * w / p.radius
    gamma, _ = aero.linearization_coefficients(p.cp_model, omega, w, p.pitch_fine, p.radius, p.rho)
    guess = TwoMassLinearParams(J_t=p.J_t, J_g=p.J_g, K_s=p.K_s, B_s=p.B_s, gamma=float(gamma))
    return guess, {"turbine": turbine, "variant": variant, "wind": w, "rotor_speed": omega}


def greybox_from_file(path: str | Path, input: str, output: str, *, turbine: str, free: str,
                      variant: str | None = None, noise: str = "disturbance",
                      disturbance: str = "torque_wind:first_order", dt: float | None = None,
                      time: str | None = None, closed_loop: bool = True, input_scale_known: bool = True,
                      wind: float | None = None, burn_in: float = 10.0) -> dict:
    """Grey-box fit of the linear two-mass drive train (`two_mass_linear_plant`) to a record.

    Parameters
    ----------
    path : CSV or Parquet record (means removed before the fit)
    input, output : column names of the generator torque [N m] and the generator speed [rad/s]
    turbine, variant : shipped turbine whose drive train gives the initial guess
    free : comma-separated free parameters (of J_t, J_g, K_s, B_s, gamma)
    noise : ``"disturbance"``, ``"kalman"`` or ``"none"``
    disturbance : ``name:kind[,...]`` for ``noise="disturbance"`` (the plant has ``torque_wind``)
    dt [s], time : sampling (as ``windcontrol identify``)
    closed_loop : the record was taken in closed loop
    input_scale_known : False when the torque column is in an unknown (normalised) scale
    wind : operating-point wind for the initial γ [m/s] (default 0.9 × rated)
    burn_in : predictor start-up left out of the criterion [s]

    Returns
    -------
    dict with ``estimates`` rows (estimate, std, 95 % interval, flag), ``correlation``, ``flags``, ``noise``.
    """
    names = parse_free(free)
    if noise not in ("disturbance", "kalman", "none"):
        raise ConfigError(f"noise: expected 'disturbance', 'kalman' or 'none', found {noise!r}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: expected a positive sample time [s], found {dt}")
    guess, op = _initial_guess(turbine, variant, wind)
    data = load_record(path, input, output, dt, time, closed_loop).detrend("constant")
    dist = parse_disturbance(disturbance) if noise == "disturbance" else None
    if data.n_samples * data.dt <= 2 * burn_in:
        raise DataError(f"data: expected a record longer than twice the burn-in ({2 * burn_in:g} s), found "
                        f"{data.n_samples * data.dt:g} s")
    gb = GreyBox(plant=two_mass_linear_plant(guess), free=names, input="torque_gen", output="omega_g",
                 noise_model=noise, disturbances=dist, input_scale_known=input_scale_known, burn_in=burn_in,
                 max_iter=200).fit(data)
    unc = gb.uncertainty_
    return {"model": "greybox", "noise": noise, "disturbances": dist or {}, "dt": float(data.dt),
            "n_samples": data.n_samples, "operating_point": op,
            "initial": {k: float(getattr(guess, k)) for k in names},
            "estimates": unc.records(), "correlation": {"names": list(unc.names), "matrix": unc.corr.tolist()},
            "flags": dict(unc.flags), "noise_parameters": gb.noise_, "iterations": gb.n_iter_,
            "innovation_variance": gb.noise_variance_}

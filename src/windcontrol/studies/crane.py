"""Electro-hydraulic crane swing (Andersson & Majuri 2011, SPEC §7): the estimation and control toolbox on a
second plant, and the comparison study.

Stages (each reports through ``progress``):

1. **design** — LQ (Bryson start weights), LQpmin, LQI, LQIreset at the nominal mass; the gain schedule over
   the mass range; LPV by LMIs with ρ = 1/m (certificate, affine-grid and exact-grid checks): the study's LPV
   is an ℓ2 design on the LQ weights with the lowest-pressure state x5 (one design per x5 linearisation,
   blended like LQpmin); the stabilising-only LPV without x5 is kept as the reference row ``LPV (no x5)``.
2. **fixed inertia** — a lever step and release at the nominal mass: pressures with and without the pmin
   state, step responses LQ/LQpmin/LQI/LQIreset (source Figs. 7.2, 7.3).
3. **inertia range** — fixed LQIreset, LPV, gain-scheduled LQIreset, LPV (no x5) and the open-loop original
   system L90 (lever → valve openings, the baseline of the source's Fig. 7.8): a lever step and release at five
   constant masses over the range (settling, the load-pressure oscillation after the release and its damping
   estimated from the decay, cavitation, the plant's acceleration limit), a small step above the design mass,
   and a mass that changes during an operator-like lever sequence (Fig. 7.7).
4. **estimators** — one closed-loop record with the mass stepping down; the five estimators replayed on the
   measurements it logged: velocity-estimate error of each (Fig. 7.5).
5. **mass estimation** — 40+ s of operator activity with changing mass, then a poorly excited stretch: EKF
   with the mass as a state vs RLS with variable forgetting (Fig. 7.6).
6. **report** — ``report.html`` with the findings (the source's results as inequalities on the computed
   numbers, :func:`findings`), the tables and figures, CSV and JSON numbers.

The time-varying equivalent mass is fed to the plant as its ``m_eq`` disturbance record (the simulator's
"wind" argument); the known-inertia estimator measures it, the mass-state EKF does not.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, require_positive
from windcontrol.models.hydraulic import CraneSpec, load_crane, reference_pressures
from windcontrol.studies import crane_control as cc
from windcontrol.studies.crane_findings import L90, LPV_REF, findings
from windcontrol.tuning.scenario import Scenario

__all__ = ["CraneSettings", "CraneResult", "STAGES", "run", "lever_sequence", "check_reference", "step_metrics",
           "release_oscillation", "accel_limit_t90", "x5_blend", "findings", "Designs", "design_all"]

log = logging.getLogger(__name__)

STAGES = ("design", "fixed inertia", "inertia range", "estimators", "mass estimation", "report")
DEG = math.pi / 180.0


@dataclass(frozen=True)
class CraneSettings:
    """Settings of the study (SI units except where the name says deg). Defaults are the full size.

    Attributes
    ----------
    seed : seed of every random draw (lever sequences, sensor noise) [-]
    plant : shipped plant name or TOML path
    dt_ctrl, dt_plant : controller (ECU) and RK4 steps [s]
    p_c : chamber pressure level of the references [Pa]
    m_design : design mass of the fixed-gain controllers [kg] (default: the file's nominal mass)
    n_schedule : masses of the gain schedule (geometric over the range) [-]
    lpv_alpha : spectral-radius bound of the LPV synthesis [-]
    p_max, v_max, xi_max, pmin_max : Bryson maxima [Pa, m/s, m, Pa] (see ``crane_control.Weights``)
    step_deg_s : lever step of the step tests [deg/s]; step_duration : its hold time [s]
    small_step_deg_s : small lever step above the design mass (no valve or pressure limit reached) [deg/s]
    lever_ramp : time the operator takes to move the lever fully [s]
    step_time : length of each step test [s]
    range_masses : constant masses of the inertia-range test [kg] (empty: min, √(min·design), design,
        √(design·max), max)
    sequence_time : length of the operator-sequence runs [s]
    mass_time : length of the mass-estimation run [s] (≥ quiet_after + 10)
    quiet_after : the lever is released for good after this time [s]
    """

    seed: int = 1
    plant: str = "forwarder_swing"
    dt_ctrl: float = 0.01
    dt_plant: float = 5e-4
    p_c: float = 60e5
    m_design: float | None = None
    n_schedule: int = 7
    lpv_alpha: float = 0.995
    p_max: float = 140e5
    v_max: float = 4e-4
    xi_max: float = 6e-5
    pmin_max: float = 3e5
    step_deg_s: float = 20.0
    small_step_deg_s: float = 4.0
    step_duration: float = 3.0
    lever_ramp: float = 0.3
    step_time: float = 8.0
    range_masses: tuple[float, ...] = ()
    sequence_time: float = 30.0
    mass_time: float = 60.0
    quiet_after: float = 40.0

    def __post_init__(self) -> None:
        require_positive(self, ("dt_ctrl", "dt_plant", "p_c", "lpv_alpha", "p_max", "v_max", "xi_max", "pmin_max",
                                "step_deg_s", "small_step_deg_s", "step_duration", "lever_ramp", "step_time",
                                "sequence_time", "mass_time", "quiet_after"), "settings.")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"settings.seed: expected a non-negative integer, found {self.seed!r}")
        ratio = self.dt_ctrl / self.dt_plant
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(f"settings.dt_ctrl: expected a multiple of dt_plant = {self.dt_plant} s, found "
                              f"{self.dt_ctrl} s")
        if not self.lpv_alpha <= 1.0:
            raise ConfigError(f"settings.lpv_alpha: expected a spectral-radius bound in (0, 1], found "
                              f"{self.lpv_alpha}")
        if not (isinstance(self.n_schedule, int) and self.n_schedule >= 2):
            raise ConfigError(f"settings.n_schedule: expected an integer >= 2, found {self.n_schedule!r}")
        if self.step_time < 0.5 + self.step_duration + 2.0:
            raise ConfigError(f"settings.step_time: expected at least step_duration + 2.5 = "
                              f"{self.step_duration + 2.5} s, found {self.step_time} s")
        if self.mass_time < self.quiet_after + 10.0:
            raise ConfigError(f"settings.mass_time: expected at least quiet_after + 10 = {self.quiet_after + 10} s, "
                              f"found {self.mass_time} s")

    @classmethod
    def quick(cls, seed: int = 1) -> CraneSettings:
        """Reduced size for tests: shorter runs, a coarser schedule."""
        return cls(seed=seed, n_schedule=5, step_time=6.0, sequence_time=12.0, mass_time=36.0, quiet_after=25.0)


# ------------------------------------------------------------------------------------------------------
# References
# ------------------------------------------------------------------------------------------------------
def lever_sequence(n: int, dt: float, segments: Sequence[tuple[float, float]], ramp: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise lever sequence on the controller grid.

    Parameters
    ----------
    n : samples [-];  dt : sample time [s]
    segments : ``(t_start [s], v_ref [m/s])`` in increasing time; ``v_ref = 0`` is a release
    ramp : time to move the lever over the full step [s] (the operator's hand is not a step)

    Returns
    -------
    (v_ref (n,) [m/s], active (n,) [-]: 1 while the lever is held)
    """
    t = np.arange(n) * dt
    target = np.zeros(n)
    for t0, v in segments:
        target[t >= t0] = v
    active = (target != 0.0).astype(float)
    v_ref = np.empty(n)
    rate = max(abs(v) for _, v in segments) / ramp if segments else 1.0
    cur = 0.0
    for k in range(n):
        cur += float(np.clip(target[k] - cur, -rate * dt, rate * dt))
        v_ref[k] = cur
    return v_ref, active


def check_reference(spec: CraneSpec, v_ref: np.ndarray, dt: float, x0: float, field_name: str,
                    margin: float = 0.02) -> None:
    """Raise ConfigError naming ``field_name`` if following ``v_ref`` [m/s] from ``x0`` [m] would leave the
    stroke (with ``margin`` [m] at both ends)."""
    x = x0 + np.cumsum(v_ref) * dt
    lo, hi = margin, spec.params.xmax - margin
    bad = np.flatnonzero((x < lo) | (x > hi))
    if bad.size:
        k = int(bad[0])
        raise ConfigError(f"{field_name}: expected a lever sequence that keeps the piston within [{lo:.3g}, "
                          f"{hi:.3g}] m of the {spec.params.xmax:g} m stroke, found x = {x[k]:.3g} m at "
                          f"t = {k * dt:.3g} s")


def operator_segments(rng: np.random.Generator, duration: float, quiet_after: float, ratio: float,
                      amplitude_deg: tuple[float, float] = (8.0, 22.0), stroke: float | None = None
                      ) -> list[tuple[float, float]]:
    """Operator-like lever steps and releases: holds of 1.5–3 s at ±8…22 deg/s alternating in direction,
    releases of 1–2.5 s, nothing after ``quiet_after`` [s] (seeded by ``rng``). With ``stroke`` [m] given, a
    hold that would take the piston (started mid-stroke) more than 30 % of the stroke from the middle is
    turned back, as an operator would."""
    segs, t, sign, x = [(0.0, 0.0)], 0.5, 1.0, 0.0
    while t < min(duration, quiet_after) - 1.0:
        hold = rng.uniform(1.5, 3.0)
        amp = rng.uniform(*amplitude_deg) * DEG / ratio
        if stroke is not None and abs(x + sign * amp * hold) > 0.3 * stroke:
            sign = -sign
        segs.append((t, sign * amp))
        x += sign * amp * hold
        t += hold
        segs.append((t, 0.0))
        t += rng.uniform(1.0, 2.5)
        sign = -sign
    return segs


# ------------------------------------------------------------------------------------------------------
# Designs
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Designs:
    """Gain tables (pairs for the two x5 linearisations) of every controller, the study's LPV design (with the
    x5 penalty, ``lpv``) and the stabilising-only LPV without it (``lpv_ref``, reference)."""

    tables: dict[str, tuple[Any, Any]]
    lpv: cc.LPVx5Design
    lpv_ref: cc.LPVDesign
    m_design: float
    schedule_masses: np.ndarray
    poles: dict[str, list[dict[str, float]]]


def design_all(spec: CraneSpec, s: CraneSettings) -> Designs:
    """All controller designs of the study (stage 1)."""
    md = spec.mass_nominal if s.m_design is None else float(s.m_design)
    spec.check_mass(md, "settings.m_design")
    lo, hi = spec.mass_range
    grid = np.geomspace(lo, hi, s.n_schedule)
    w = cc.Weights(s.p_max, s.v_max, s.xi_max, 1.0, s.pmin_max)
    dt, pc = s.dt_ctrl, s.p_c

    def const(K):
        return cc.gain_table(grid, lambda m: K)

    def pair(integrator: bool, pmin: bool, m: float):
        if not pmin:
            t = const(cc.design_gain(spec, m, dt, pc, w, integrator))
            return t, t
        return (const(cc.design_gain(spec, m, dt, pc, w, integrator, 0)),
                const(cc.design_gain(spec, m, dt, pc, w, integrator, 1)))

    tables = {"LQ": pair(False, False, md), "LQpmin": pair(False, True, md), "LQI": pair(True, True, md)}
    tables["LQIreset"] = tables["LQI"]
    tables["GS LQIreset"] = tuple(cc.gain_table(grid, lambda m, c=c: cc.design_gain(spec, m, dt, pc, w, True, c))
                                  for c in (0, 1))
    lpv = cc.design_lpv_x5(spec, dt, pc, s.lpv_alpha, w)
    tables["LPV"] = tuple(cc.gain_table(grid, dd.gain) for dd in lpv.designs)
    lpv_ref = cc.design_lpv(spec, dt, pc, s.lpv_alpha)
    t_ref = cc.gain_table(grid, lpv_ref.gain)
    tables[LPV_REF] = (t_ref, t_ref)
    wa = x5_blend(spec, pc)
    K_fixed = _blend(wa, cc.design_gain(spec, md, dt, pc, w, True, 0), cc.design_gain(spec, md, dt, pc, w, True, 1))
    K_plain = cc.design_gain(spec, md, dt, pc, w, True, None)
    poles: dict[str, list[dict[str, float]]] = {"fixed LQIreset": [], "GS LQIreset": [], "LPV": [],
                                                "fixed LQIreset (no x5)": [], LPV_REF: []}
    for m in np.geomspace(lo, hi, 7):
        K_gs = _blend(wa, cc.design_gain(spec, m, dt, pc, w, True, 0), cc.design_gain(spec, m, dt, pc, w, True, 1))
        for name, K in (("fixed LQIreset", K_fixed), ("GS LQIreset", K_gs), ("LPV", _blend(wa, *lpv.gains(m))),
                        ("fixed LQIreset (no x5)", K_plain), (LPV_REF, lpv_ref.gain(m))):
            ev = cc.loop_poles(spec, K, m, dt, pc)
            lam = np.log(ev.astype(complex)) / dt
            zeta = -lam.real / np.maximum(np.abs(lam), 1e-12)
            i = int(np.argmin(zeta))
            poles[name].append({"m": float(m), "radius": float(np.abs(ev).max()), "zeta_min": float(zeta[i]),
                                "f_zeta_min_hz": float(abs(lam[i].imag) / (2 * np.pi))})
    return Designs(tables, lpv, lpv_ref, md, grid, poles)


def x5_blend(spec: CraneSpec, p_c: float) -> float:
    """Share ``wa`` of the chamber-1 x5 design in the controller's blend at the reference operating point
    (zero velocity and load, level ``p_c`` [Pa]): ``wa = p2²/(p1² + p2²)`` [-] (see ``CraneController``)."""
    p1, p2 = reference_pressures(spec.params, 0.0, 0.0, p_c)
    return float(p2**2 / (p1**2 + p2**2))


def _blend(wa: float, Ka: np.ndarray, Kb: np.ndarray) -> np.ndarray:
    return wa * Ka + (1.0 - wa) * Kb


def accel_limit_t90(spec: CraneSpec, m: float, v_ref: float) -> float:
    """Shortest time [s] to reach 90 % of the velocity ``v_ref`` [m/s] from rest at mass ``m`` [kg]: the full
    supply pressure on the piston side and tank pressure on the rod side, against the viscous friction
    (``m v̇ = F_max − Bp v``, ``F_max = A1 p_s − A2 p_t``); no controller can do better (inf: unreachable)."""
    prm = spec.params
    f_max = prm.A1 * prm.p_s - prm.A2 * prm.p_t
    v90 = 0.9 * abs(v_ref)
    if prm.Bp <= 0.0:
        return m * v90 / f_max
    r = v90 * prm.Bp / f_max
    return math.inf if r >= 1.0 else -m / prm.Bp * math.log(1.0 - r)


def _params(spec: CraneSpec, s: CraneSettings, tables: tuple[Any, Any], reset: bool, v_ref: np.ndarray,
            active: np.ndarray, x0: Sequence[float], m0: float, known: bool, open_loop: bool = False
            ) -> cc.CraneParams:
    lo, hi = spec.mass_range
    law = cc.CraneLawParams(tables[0], tables[1], jnp.asarray(s.p_c), jnp.asarray(1.0 if reset else 0.0),
                            jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(spec.u_max),
                            jnp.asarray(1.0 if open_loop else 0.0))
    ekf = cc.crane_ekf(spec, s.dt_ctrl, x0, m0, known_mass=known)
    return cc.CraneParams(law, ekf, spec.params, jnp.asarray(v_ref), jnp.asarray(active))


def _x0(spec: CraneSpec, s: CraneSettings) -> list[float]:
    p1, p2 = reference_pressures(spec.params, 0.0, 0.0, s.p_c)
    return [p1, p2, 0.5 * spec.params.xmax, 0.0]


def _run(spec: CraneSpec, s: CraneSettings, params: list[cc.CraneParams], masses: list[np.ndarray],
         duration: float, seed: int, log_names: Sequence[str]):
    n_plant = round(duration / s.dt_plant)
    winds = [np.column_stack([np.zeros(n_plant + 1), np.interp(np.arange(n_plant + 1) * s.dt_plant,
                                                               np.arange(m.size) * s.dt_ctrl, m)])
             for m in masses]
    M = round(s.dt_ctrl / s.dt_plant)
    return Scenario(None, cc.CraneController(s.dt_ctrl), winds, duration, s.dt_plant, plant=spec.plant(),
                    actuators=None, controller_params=params, x0=_x0(spec, s), sensors=spec.sensors(),
                    log=tuple(log_names), decimation=M, seeds=(seed,) * len(params)).run()


# ------------------------------------------------------------------------------------------------------
# Metrics
# ------------------------------------------------------------------------------------------------------
def release_oscillation(t: np.ndarray, p_load: np.ndarray, t_release: float, skip: float = 0.5,
                        band: tuple[float, float] = (4.0, 30.0)) -> dict[str, float]:
    """Residual oscillation of the load pressure after the lever is released, and its damping estimated from
    the response.

    The load pressure ``p_L = p1 − (A2/A1) p2`` (cylinder force per piston area) carries the pressure–mass
    mode; it is band-passed (4th-order Butterworth, zero phase) over ``band`` [Hz] and taken from ``skip`` [s]
    after the release to the end. The decay rate σ is minus the slope of the log Hilbert envelope, fitted from
    the window start until the envelope first falls below 20 % of its initial value (at most over 90 % of the
    window: edge effect), so the noise floor does not bias it; ω = 2π f at the spectral peak,
    ζ = σ/√(σ² + ω²). A free decay is claimed only where the RMS over the first 0.5 s of the window is over 2×
    that over its last 0.5 s and the fit spans ≥ 10 samples; otherwise (noise-driven residual) σ, ζ are NaN.

    Parameters
    ----------
    t : time [s] (uniform);  p_load : load pressure [Pa];  t_release : lever released [s]
    skip : time after the release before the window starts [s];  band : pass band [Hz]

    Returns
    -------
    dict with ``osc_bar`` (band RMS over the window) [bar], ``osc_first_bar`` (over its first 0.5 s) [bar],
    ``osc_hz`` [Hz], ``osc_decay_1_s`` σ [1/s] and ``osc_zeta`` [-].
    """
    import scipy.signal

    dt = float(t[1] - t[0])
    nyq = 0.5 / dt
    lo, hi = band[0], min(band[1], 0.9 * nyq)
    sos = scipy.signal.butter(4, [lo / nyq, hi / nyq], "band", output="sos")
    xb = scipy.signal.sosfiltfilt(sos, p_load - np.mean(p_load))
    sel = t >= t_release + skip
    x, tt = xb[sel], t[sel]
    n05 = max(2, round(0.5 / dt))
    first, last = _rms(x[:n05]), _rms(x[-n05:])
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, dt)
    f_peak = float(f[int(np.argmax(spec))])
    sigma = zeta = math.nan
    if first > 2.0 * last:
        env = np.abs(scipy.signal.hilbert(x))
        env0 = float(np.mean(env[: max(2, round(0.1 / dt))]))
        below = np.flatnonzero(env[: int(0.9 * x.size)] < 0.2 * env0)
        k = int(below[0]) if below.size else int(0.9 * x.size)
        if k >= 10:
            sigma = -float(np.polyfit(tt[:k], np.log(env[:k] + 1e-300), 1)[0])
            zeta = sigma / math.hypot(sigma, 2 * math.pi * f_peak)
    return {"osc_bar": _rms(x) / 1e5, "osc_first_bar": first / 1e5, "osc_hz": f_peak, "osc_decay_1_s": sigma,
            "osc_zeta": zeta}


def step_metrics(t: np.ndarray, omega: np.ndarray, omega_ref: float, t_step: float, t_release: float,
                 p_low: np.ndarray, cavitation: np.ndarray, p_load: np.ndarray | None = None) -> dict[str, float]:
    """Numbers of one step-and-release response.

    Parameters
    ----------
    t : time [s];  omega : crane angular velocity [rad/s];  omega_ref : held lever reference [rad/s]
    t_step, t_release : lever moved and released [s]
    p_low : lower chamber pressure [Pa];  cavitation : flag [-]
    p_load : load pressure ``p1 − (A2/A1) p2`` [Pa], optional: adds the :func:`release_oscillation` numbers

    Returns
    -------
    dict with overshoot [%], rise time 10–90 % [s], settling time into ±10 % [s] (inf: never), steady error
    over the last 0.5 s of the hold [%], residual oscillation after release (RMS from 1 s after it) [deg/s],
    minimum pressure [bar] and cavitation time [s].
    """
    hold = (t >= t_step) & (t < t_release)
    o, r = omega[hold] / omega_ref, t[hold] - t_step
    over = max(0.0, float(o.max()) - 1.0) * 100.0
    i10 = np.argmax(o >= 0.1) if (o >= 0.1).any() else None
    i90 = np.argmax(o >= 0.9) if (o >= 0.9).any() else None
    rise = float(r[i90] - r[i10]) if i10 is not None and i90 is not None else math.inf
    out_band = np.flatnonzero(np.abs(o - 1.0) > 0.1)
    settle = math.inf if out_band.size and out_band[-1] == o.size - 1 else \
        float(r[out_band[-1] + 1]) if out_band.size else 0.0
    last = r >= r[-1] - 0.5
    ss = float(np.mean(o[last]) - 1.0) * 100.0
    after = t >= t_release + 1.0
    resid = float(np.sqrt(np.mean(omega[after] ** 2))) / DEG
    dt = float(t[1] - t[0])
    out = {"overshoot_pct": over, "rise_s": rise, "settling_s": settle, "steady_error_pct": ss,
           "residual_deg_s": resid, "p_min_bar": float(p_low.min()) / 1e5,
           "cavitation_s": float(np.sum(cavitation)) * dt}
    if p_load is not None:
        out.update(release_oscillation(t, p_load, t_release))
    return out


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# ------------------------------------------------------------------------------------------------------
# Stages
# ------------------------------------------------------------------------------------------------------
_LOG = ("omega", "v", "p1", "p2", "p_low", "cavitation", "u1", "u2", "m_eq", "p1_meas", "p2_meas", "angle_meas",
        "m_eq_meas", "F_l_meas")


def fixed_inertia_study(spec: CraneSpec, s: CraneSettings, d: Designs) -> dict[str, Any]:
    """LQ / LQpmin / LQI / LQIreset on a lever step and release at the design mass (stage 2)."""
    n = round(s.step_time / s.dt_ctrl)
    ratio = spec.params.angle_ratio
    w_ref = s.step_deg_s * DEG
    t_rel = 0.5 + s.step_duration
    v_ref, active = lever_sequence(n, s.dt_ctrl, [(0.0, 0.0), (0.5, w_ref / ratio), (t_rel, 0.0)], s.lever_ramp)
    check_reference(spec, v_ref, s.dt_ctrl, _x0(spec, s)[2], "settings.step_deg_s")
    names = ["LQ", "LQpmin", "LQI", "LQIreset"]
    ps = [_params(spec, s, d.tables[k], k == "LQIreset", v_ref, active, _x0(spec, s), d.m_design, True)
          for k in names]
    res = _run(spec, s, ps, [np.full(n, d.m_design)] * len(ps), s.step_time, s.seed, _LOG)
    rows, traces = [], {"time": res.time.tolist(), "omega_ref": (v_ref * ratio).tolist()}
    for i, k in enumerate(names):
        r = res.scenario(i)
        met = step_metrics(r.time, r["omega"], w_ref, 0.5, t_rel, r["p_low"], r["cavitation"])
        rows.append({"controller": k, "mass_kg": d.m_design, **met})
        traces[k] = {sig: r[sig].tolist() for sig in ("omega", "p1", "p2")}
    return {"rows": rows, "traces": traces}


def inertia_range_study(spec: CraneSpec, s: CraneSettings, d: Designs) -> dict[str, Any]:
    """Fixed LQIreset, LPV and GS LQIreset over the mass range and with a changing mass (stage 3)."""
    lo, hi = spec.mass_range
    md = d.m_design
    masses = list(s.range_masses) or [lo, math.sqrt(lo * md), md, math.sqrt(md * hi), hi]
    spec.check_mass(masses, "settings.range_masses")
    prm = spec.params
    ratio = prm.angle_ratio
    n = round(s.step_time / s.dt_ctrl)
    w_ref = s.step_deg_s * DEG
    t_rel = 0.5 + s.step_duration
    v_ref, active = lever_sequence(n, s.dt_ctrl, [(0.0, 0.0), (0.5, w_ref / ratio), (t_rel, 0.0)], s.lever_ramp)
    w_small = s.small_step_deg_s * DEG
    v_small, a_small = lever_sequence(n, s.dt_ctrl, [(0.0, 0.0), (0.5, w_small / ratio), (t_rel, 0.0)],
                                      s.lever_ramp)
    names = ["fixed LQIreset", "LPV", "GS LQIreset", LPV_REF, L90]
    tabs = {k: d.tables["LQIreset" if k in ("fixed LQIreset", L90) else k] for k in names}
    ps, recs, keys = [], [], []
    for m in masses:
        for k in names:
            ps.append(_params(spec, s, tabs[k], True, v_ref, active, _x0(spec, s), m, True, k == L90))
            recs.append(np.full(n, m))
            keys.append((k, m, s.step_deg_s))
    # small lever step (valves and pressures away from their limits) above the design mass
    for m in [m for m in masses if m > md]:
        for k in ("fixed LQIreset", "GS LQIreset"):
            ps.append(_params(spec, s, tabs[k], True, v_small, a_small, _x0(spec, s), m, True))
            recs.append(np.full(n, m))
            keys.append((k, m, s.small_step_deg_s))
    res = _run(spec, s, ps, recs, s.step_time, s.seed + 1, _LOG)
    rows, small_rows, traces = [], [], {"time": res.time.tolist()}
    for i, (k, m, step) in enumerate(keys):
        r = res.scenario(i)
        p_load = r["p1"] - prm.A2 / prm.A1 * r["p2"]
        met = step_metrics(r.time, r["omega"], step * DEG, 0.5, t_rel, r["p_low"], r["cavitation"], p_load)
        row = {"controller": k, "mass_kg": m, "step_deg_s": step, **met,
               "t90_limit_s": accel_limit_t90(spec, m, step * DEG / ratio)}
        if step == s.step_deg_s:
            rows.append(row)
            traces[f"{k} @ {m:.3g} kg"] = r["omega"].tolist()
        else:
            small_rows.append(row)
    # operator sequence with the mass changing from max to min and back
    rng = np.random.default_rng(s.seed)
    nq = round(s.sequence_time / s.dt_ctrl)
    segs = operator_segments(rng, s.sequence_time, s.sequence_time, ratio, stroke=spec.params.xmax)
    vq, aq = lever_sequence(nq, s.dt_ctrl, segs, s.lever_ramp)
    check_reference(spec, vq, s.dt_ctrl, _x0(spec, s)[2], "lever sequence")
    tq = np.arange(nq) * s.dt_ctrl
    mq = np.interp(tq, [0.0, 0.4 * s.sequence_time, 0.6 * s.sequence_time, s.sequence_time], [hi, lo, lo, hi])
    ps = [_params(spec, s, tabs[k], True, vq, aq, _x0(spec, s), hi, True, k == L90) for k in names]
    rs = _run(spec, s, ps, [mq] * len(ps), s.sequence_time, s.seed + 2, _LOG)
    seq = {"time": rs.time.tolist(), "omega_ref": (vq * ratio).tolist(), "mass": mq.tolist()}
    seq_rows = []
    for i, k in enumerate(names):
        r = rs.scenario(i)
        err = r["omega"] - vq * ratio
        released = aq < 0.5
        seq_rows.append({"controller": k, "tracking_rms_deg_s": _rms(err) / DEG,
                         "released_rms_deg_s": _rms(r["omega"][released]) / DEG,
                         "p_min_bar": float(r["p_low"].min()) / 1e5})
        seq[k] = r["omega"].tolist()
    return {"rows": rows, "small_step_rows": small_rows, "traces": traces, "sequence_rows": seq_rows,
            "sequence": seq}


def _meas(r) -> tuple[dict[str, np.ndarray], np.ndarray]:
    meas = {k: r[f"{k}_meas"] for k in cc.MEASUREMENTS}
    return meas, np.stack([r["u1"], r["u2"]], axis=1)


def estimator_study(spec: CraneSpec, s: CraneSettings, d: Designs) -> dict[str, Any]:
    """Velocity estimates of the estimators on one closed-loop record, mass stepping down (stage 4).

    "Kalman (fixed inertia)" is the filter on the source's model with the design mass, re-linearised at the
    estimate (see ``crane_control``); "Kalman (linearised once at x0)" is the stationary filter on the model
    linearised at the first sample, shown for reference: it fails where braking the heavy design mass drives a
    chamber to the supply/relief pressure (valve no longer pressure-compensated), not because of the inertia.
    """
    lo, _ = spec.mass_range
    ratio = spec.params.angle_ratio
    n = round(s.sequence_time / s.dt_ctrl)
    t_change = 0.5 * s.sequence_time
    segs = operator_segments(np.random.default_rng(s.seed + 10), s.sequence_time, s.sequence_time, ratio,
                             stroke=spec.params.xmax)
    v_ref, active = lever_sequence(n, s.dt_ctrl, segs, s.lever_ramp)
    check_reference(spec, v_ref, s.dt_ctrl, _x0(spec, s)[2], "lever sequence")
    t = np.arange(n) * s.dt_ctrl
    m = np.where(t < t_change, d.m_design, lo)
    ps = [_params(spec, s, d.tables["GS LQIreset"], True, v_ref, active, _x0(spec, s), d.m_design, True)]
    r = _run(spec, s, ps, [m], s.sequence_time, s.seed + 3, _LOG).scenario(0)
    meas, u = _meas(r)
    rep = cc.replay_estimators(spec, s.dt_ctrl, meas, u, d.m_design, d.m_design)
    before, after = (r.time > 1.0) & (r.time < t_change), r.time >= t_change + 0.5
    rows = []
    est = {"differentiated + 20 rad/s": rep.v_diff, "Kalman (fixed inertia)": rep.v_kf,
           "Kalman (linearised once at x0)": rep.v_kf_linear, "EKF (known inertia)": rep.v_ekf_known,
           "EKF (mass state)": rep.v_ekf_mass}
    for name, v in est.items():
        e = (v - r["v"]) * ratio / DEG
        rows.append({"estimator": name, "rms_before_deg_s": _rms(e[before]), "rms_after_deg_s": _rms(e[after])})
    traces = {"time": r.time.tolist(), "omega": (r["v"] * ratio).tolist(),
              **{k: (v * ratio).tolist() for k, v in est.items()}, "t_change": t_change}
    return {"rows": rows, "traces": traces}


def mass_study(spec: CraneSpec, s: CraneSettings, d: Designs) -> dict[str, Any]:
    """EKF with the mass as a state vs RLS with variable forgetting over 40+ s (stage 5)."""
    lo, hi = spec.mass_range
    ratio = spec.params.angle_ratio
    n = round(s.mass_time / s.dt_ctrl)
    segs = operator_segments(np.random.default_rng(s.seed + 20), s.mass_time, s.quiet_after, ratio,
                             stroke=spec.params.xmax)
    v_ref, active = lever_sequence(n, s.dt_ctrl, segs, s.lever_ramp)
    check_reference(spec, v_ref, s.dt_ctrl, _x0(spec, s)[2], "lever sequence")
    t = np.arange(n) * s.dt_ctrl
    m = np.interp(t, [0.0, 0.3 * s.quiet_after, 0.6 * s.quiet_after, s.mass_time],
                  [0.5 * (lo + hi), hi, 0.5 * (lo + hi), 0.5 * (lo + hi)])
    m0 = d.m_design
    ps = [_params(spec, s, d.tables["GS LQIreset"], True, v_ref, active, _x0(spec, s), m0, False)]
    r = _run(spec, s, ps, [m], s.mass_time, s.seed + 4, _LOG).scenario(0)
    meas, u = _meas(r)
    rep = cc.replay_estimators(spec, s.dt_ctrl, meas, u, d.m_design, m0)
    conv = (r.time >= 10.0) & (r.time < s.quiet_after)
    quiet = r.time >= s.quiet_after + 2.0
    rows = []
    for name, est in (("EKF (mass state)", rep.m_ekf), ("RLS (variable forgetting)", rep.m_rls)):
        e = (est - r["m_eq"]) / r["m_eq"] * 100.0
        rows.append({"estimator": name, "rms_active_pct": _rms(e[conv]), "rms_quiet_pct": _rms(e[quiet]),
                     "max_abs_quiet_pct": float(np.max(np.abs(e[quiet]))),
                     "range_kg": f"[{est.min():.3g}, {est.max():.3g}]"})
    traces = {"time": r.time.tolist(), "mass": r["m_eq"].tolist(), "EKF": rep.m_ekf.tolist(),
              "RLS": rep.m_rls.tolist(), "omega": r["omega"].tolist(), "omega_ref": (v_ref * ratio).tolist(),
              "quiet_after": s.quiet_after}
    return {"rows": rows, "traces": traces}


# ------------------------------------------------------------------------------------------------------
# Driver
# ------------------------------------------------------------------------------------------------------
@dataclass
class CraneResult:
    """Numbers of every stage (JSON-ready) and the report path."""

    settings: CraneSettings
    design: dict[str, Any] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)
    inertia: dict[str, Any] = field(default_factory=dict)
    estimators: dict[str, Any] = field(default_factory=dict)
    mass: dict[str, Any] = field(default_factory=dict)
    findings: list[dict[str, Any]] = field(default_factory=list)
    report_path: Path | None = None

    def to_json(self) -> dict[str, Any]:
        out = {k: _strip(getattr(self, k)) for k in ("design", "fixed", "inertia", "estimators", "mass")}
        out["findings"] = self.findings
        out["settings"] = asdict(self.settings)
        return out


def _strip(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k not in ("traces", "sequence")}


def _lpv_summary(lp: cc.LPVDesign) -> dict[str, Any]:
    c = lp.certificate
    return {"status": c.status, "alpha": c.alpha, "gamma": c.gamma, "lmi_min_eig": c.lmi_min_eig.tolist(),
            "affine_grid_worst_radius": lp.affine_check.worst, "affine_grid_stable": lp.affine_check.stable,
            "exact_grid_worst_radius": float(lp.exact_radius.max()), "solve_time_s": c.solve_time}


def _design_summary(d: Designs) -> dict[str, Any]:
    x5 = d.lpv
    parts = [_lpv_summary(dd) for dd in x5.designs]
    lpv = {"status": "optimal" if all(p["status"] == "optimal" for p in parts) else
           "/".join(p["status"] for p in parts), "alpha": parts[0]["alpha"], "gamma": x5.gamma.tolist(),
           "lmi_min_eig": parts[0]["lmi_min_eig"] + parts[1]["lmi_min_eig"],
           "affine_grid_worst_radius": max(float(x5.blend_affine_radius.max()),
                                           *(p["affine_grid_worst_radius"] for p in parts)),
           "affine_grid_stable": all(p["affine_grid_stable"] for p in parts),
           "exact_grid_worst_radius": max(float(x5.blend_exact_radius.max()),
                                          *(p["exact_grid_worst_radius"] for p in parts)),
           "blend_shares": x5.blend_shares.tolist(), "solve_time_s": sum(p["solve_time_s"] for p in parts),
           "designs": parts}
    return {"m_design": d.m_design, "schedule_masses": d.schedule_masses.tolist(), "poles": d.poles,
            "lpv": lpv, "lpv_ref": _lpv_summary(d.lpv_ref)}


def run(settings: CraneSettings, out: str | Path, progress: Callable[[str], None] | None = None,
        spec: CraneSpec | None = None) -> CraneResult:
    """Run the whole study and write ``out/report.html`` plus PNG/CSV files and ``results.json``.

    Parameters
    ----------
    settings : CraneSettings
    out : output folder (created; must be writable)
    progress : called with each stage name once it has finished
    spec : the plant (default: ``load_crane(settings.plant)``)

    Raises
    ------
    ConfigError
        Bad settings, plant file or output folder (the message names the field).
    """
    from windcontrol.studies import crane_report

    if not isinstance(settings, CraneSettings):
        raise ConfigError(f"settings: expected CraneSettings, found {type(settings).__name__}")
    from windcontrol.report import writable_folder

    out = writable_folder(out)
    done = progress or (lambda name: None)
    spec = spec or load_crane(settings.plant)
    res = CraneResult(settings)
    d = design_all(spec, settings)
    res.design = _design_summary(d)
    done(STAGES[0])
    res.fixed = fixed_inertia_study(spec, settings, d)
    done(STAGES[1])
    res.inertia = inertia_range_study(spec, settings, d)
    done(STAGES[2])
    res.estimators = estimator_study(spec, settings, d)
    done(STAGES[3])
    res.mass = mass_study(spec, settings, d)
    done(STAGES[4])
    res.findings = findings(res)
    (out / "results.json").write_text(json.dumps(res.to_json(), default=float, indent=1))
    res.report_path = crane_report.write_report(res, spec, out)
    done(STAGES[5])
    return res

"""The cyclic-pitch designs of :mod:`windcontrol.control.ipc` evaluated (SPEC §4.3, Bottasso): on the transient
criterion the Riccati gains minimise (:func:`linear_lq_cost`), on the forced linear problem (:func:`forced_lq_cost`),
on the non-linear closed-loop periodic orbit (:func:`orbit_metrics`), and by simulation — in steady sheared wind with
tower shadow and rotor up-tilt (:func:`compare_cyclic`: collective vs (a) periodic, (b) sampled, (c) averaged LQR,
with the criteria above beside the non-linear runs) and in turbulent sheared wind (:func:`turbulent_loads`: every
law on common seeded Kaimal records, one batched simulation). Figures: BENCHMARKS.md ("Cyclic pitch …").
"""

from __future__ import annotations

import logging
import math
from types import SimpleNamespace
from typing import Any

import numpy as np

from windcontrol.analysis.fatigue import damage_equivalent_load
from windcontrol.control.ipc import (
    IPC_WEIGHTS,
    IPCDesign,
    PeriodicGainController,
    averaged_lqr,
    check_feedforward,
    collective_lqr,
    lq_weights,
    periodic_lqr,
    sampled_lqr,
)
from windcontrol.errors import ConfigError, require_positive
from windcontrol.estimation.shear import estimate_shear
from windcontrol.linear.periodic import (
    N_ORBIT,
    check_inflow,
    closed_loop_orbit,
    linear_periodic,
    periodic_orbit,
    periodic_resample,
    periodic_trim,
)
from windcontrol.models.plant import Plant, rk4
from windcontrol.models.rotor import (
    INPUT_NAMES,
    STATE_NAMES,
    XB_FLAP,
    XB_OMEGA,
    XB_PITCH,
    ipc_plant,
    wind_harmonics,
)
from windcontrol.models.wind import kaimal_batch
from windcontrol.tuning.scenario import Scenario

__all__ = ["blade_load_metrics", "linear_lq_cost", "forced_lq_cost", "orbit_metrics", "stage_cost", "turbulent_loads",
           "compare_cyclic"]

_log = logging.getLogger(__name__)
_TWO_PI = 2.0 * math.pi


def _p2p_1p(m: np.ndarray, psi_i: np.ndarray, wt: np.ndarray | None = None) -> float:
    """Peak-to-peak [N m] of the 1P harmonic of a blade's moment ``m`` over its azimuth ``psi_i`` [rad] (time
    weights ``wt`` summing to 1; default uniform)."""
    wt = np.full(m.size, 1.0 / m.size) if wt is None else wt
    return 2.0 * abs(2.0 * np.sum(wt * (m - np.sum(wt * m)) * np.exp(-1j * psi_i)))


def blade_load_metrics(result: Any, t_from: float) -> dict[str, float]:
    """1P and total peak-to-peak of the out-of-plane root moments [N m] and pitch duty (mean |β̇|) [rad/s] for
    ``t ≥ t_from`` [s] (averaged over the blades)."""
    sel = np.asarray(result.time) >= t_from
    psi = np.asarray(result["azimuth"])[sel]
    dt = float(np.diff(result.time[:2])[0])
    p2p, amp1, duty = [], [], []
    for i in range(3):
        m = np.asarray(result[f"root_moment_{i + 1}"])[sel]
        amp1.append(_p2p_1p(m, psi + _TWO_PI * i / 3))
        p2p.append(float(m.max() - m.min()))
        duty.append(float(np.mean(np.abs(np.diff(np.asarray(result[f"pitch_{i + 1}"])[sel]))) / dt))
    return {"p2p_1p": float(np.mean(amp1)), "p2p": float(np.mean(p2p)), "pitch_duty": float(np.mean(duty))}


def linear_lq_cost(design: IPCDesign, plant: Plant, turbine: Any, x0: Any, *,
                   weights: dict[str, float] | None = None, revolutions: int = 15, n_fine: int = 576,
                   inflow: str | None = None) -> np.ndarray:
    """LQ cost ∫₀^{T_end} (x̄ᵀQx̄ + uᵀRu) dt of the linear periodic closed loop ẋ̄ = (A(ψ) − B(ψ)K(ψ)) x̄ from each
    initial deviation ``x0`` (n, 10) [SI], ψ = Ω t, with ``design``'s gain table interpolated as in
    :class:`PeriodicGainController` (no saturation, no forcing) and the design weights Q, R. A(ψ), B(ψ) are those
    of ``inflow`` (default: the design's own model; pass the other to evaluate a design on it).

    This is the criterion the three cyclic designs minimise (for the periodic design its exact value is
    x̄₀ᵀP(0)x̄₀). Integrated by RK4 with step 2T/``n_fine`` (T one revolution) over ``revolutions`` revolutions.

    Returns
    -------
    (n,) costs [-].

    Raises
    ------
    ConfigError
        ``x0`` not of shape (n, 10); ``n_fine`` not an even integer >= 8; ``revolutions`` < 1.
    """
    X = np.atleast_2d(np.asarray(x0, dtype=float))
    if X.ndim != 2 or X.shape[1] != 10 or not np.all(np.isfinite(X)):
        raise ConfigError(f"x0: expected finite initial deviations of shape (n, 10), found shape {X.shape}")
    if not (isinstance(n_fine, int) and n_fine >= 8 and n_fine % 2 == 0):
        raise ConfigError(f"n_fine: expected an even integer >= 8, found {n_fine!r}")
    if not (isinstance(revolutions, int) and revolutions >= 1):
        raise ConfigError(f"revolutions: expected an integer >= 1, found {revolutions!r}")
    A, B, _, _, w = linear_periodic(plant, turbine, design.wind, n_fine, design.inflow if inflow is None else inflow)
    Q, R = lq_weights(plant, weights)
    K = _gains_on_grid(design, n_fine)
    Acl = A - np.einsum("kij,kjl->kil", B, K)
    L = Q + np.einsum("kji,jl,klm->kim", K, R, K)
    h2 = 2.0 * (_TWO_PI / w) / n_fine  # RK4 step [s]; samples k, k+1, k+2 are its start, midpoint and end
    Xc, J = X.copy(), np.zeros(X.shape[0])
    cost = lambda xx, k: np.einsum("ni,ij,nj->n", xx, L[k % n_fine], xx)  # noqa: E731
    for _ in range(revolutions):
        for k in range(0, n_fine, 2):
            idx = {0.0: k, 0.5: (k + 1) % n_fine, 1.0: (k + 2) % n_fine}  # sample of each RK4 stage node
            # the cost integral rides along as a state (its rate does not depend on it): the stage quadrature
            Xc, J = rk4(lambda c, s, idx=idx: (s[0] @ Acl[idx[c]].T, cost(s[0], idx[c])), (Xc, J), h2)
    return J


def _gains_on_grid(design: IPCDesign, n_fine: int) -> np.ndarray:
    """The design's gains on ψ_k = 2πk/n_fine, shape (n_fine, 3, 10)."""
    return periodic_resample(design.K, n_fine)


def forced_lq_cost(design: IPCDesign, plant: Plant, turbine: Any, *, weights: dict[str, float] | None = None,
                   n_fine: int = 576) -> float:
    """Mean LQ cost rate [1/s] of the periodic steady state of the *forced* linear problem: the linear model about the
    periodic trim x̄*(ψ), β* in the sheared inflow (:func:`periodic_trim`), closed by ``design``'s law
    u = u_d + u_ff(ψ) − K(ψ)(x̄ − x̄_d), with the cost (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) about the
    constant set point x̄_ref (the trim's azimuth mean). The 1P/3P part of the trim, x̄*(ψ) − x̄_ref, is the
    forcing: this is the linear counterpart of the loads in the non-linear sheared-wind run. The Riccati gains alone
    do not minimise it (they minimise :func:`linear_lq_cost`); (a) with ``feedforward="trim"`` does (the
    closed-loop variant minimises the non-linear counterpart, :func:`orbit_metrics`). RK4 with step 2T/``n_fine``;
    the periodic state from the monodromy matrix.

    Raises
    ------
    ConfigError
        ``n_fine`` not an even integer >= 8.
    """
    if not (isinstance(n_fine, int) and n_fine >= 8 and n_fine % 2 == 0):
        raise ConfigError(f"n_fine: expected an even integer >= 8, found {n_fine!r}")
    A, B, x_ref, u_ref, w = linear_periodic(plant, turbine, design.wind, n_fine, "sheared")
    X = periodic_trim(plant, turbine, design.wind, n_fine)[0]
    Q, R = lq_weights(plant, weights)
    K = _gains_on_grid(design, n_fine)
    # δ = x̄ − x̄*(ψ): δ̇ = (A − BK) δ + B v(ψ),  v = u_d − β* − K (x̄* − x̄_d);  y = δ + x̄* − x̄_ref,  u − β* = v − Kδ
    v = ((design.u_trim - u_ref)[None] + periodic_resample(design.u_ff, n_fine)
         - np.einsum("kij,kj->ki", K, X - design.x_trim[None]))
    M = np.zeros((n_fine, 11, 11))  # augmented [δ; 1]
    M[:, :10, :10] = A - np.einsum("kij,kjl->kil", B, K)
    M[:, :10, 10] = np.einsum("kij,kj->ki", B, v)
    h2 = 2.0 * (_TWO_PI / w) / n_fine

    def sweep(z0, with_cost):
        z, J = z0, 0.0
        for k in range(0, n_fine, 2):
            idx = {0.0: k, 0.5: k + 1, 1.0: (k + 2) % n_fine}  # sample of each RK4 stage node
            # the cost integral rides along as a state (its rate does not depend on it): the stage quadrature
            z, J = rk4(lambda c, s, idx=idx: (M[idx[c]] @ s[0], _stage(s[0], idx[c]) if with_cost else 0.0),
                       (z, J), h2)
        return z, J

    def _stage(z, k):
        y = z[:10] + X[k] - x_ref
        du = v[k] - K[k] @ z[:10]
        return float(y @ Q @ y + du @ R @ du)

    Phi, _ = sweep(np.eye(11), False)  # monodromy of the augmented system
    d0 = np.linalg.solve(np.eye(10) - Phi[:10, :10], Phi[:10, 10])
    _, J = sweep(np.concatenate([d0, [1.0]]), True)
    return float(J / (_TWO_PI / w))


def orbit_metrics(design: IPCDesign, plant: Plant, turbine: Any, *, weights: dict[str, float] | None = None
                  ) -> dict[str, float]:
    """Loads and cost of the *periodic steady state* of the non-linear model in steady wind under ``design``'s law
    (continuous in time, unclipped, no rate limit): the closed-loop periodic orbit by Newton shooting (RK4 in
    azimuth, 1152 steps a revolution), then the metrics of :func:`blade_load_metrics` — 1P and total p2p of the
    root moments [N m], pitch duty mean|β̇| [rad/s] — and ``cost``, the time-mean of the design criterion
    (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) with ``weights`` [1/s] (the non-linear counterpart of
    :func:`forced_lq_cost`; (a) with ``feedforward="closed-loop"`` is a stationary point of it). Deterministic:
    no transient, no sampling; the discrete controller of :func:`windcontrol.tuning.cyclic.compare_cyclic` comes
    within ~1 % of it.

    Raises
    ------
    DesignError
        No periodic closed-loop orbit (the law does not stabilise the non-linear model).
    """
    p = plant.params
    x0 = design.x_trim if design.inflow == "uniform" else periodic_orbit(plant, turbine, design.wind)[0][0]
    X, U = closed_loop_orbit(p, design.wind, x0, (design.K, design.u_ff, design.x_trim, design.u_trim))
    wt = 1.0 / X[:, XB_OMEGA]  # dt = dψ/ω
    wt = wt / wt.sum()
    psi = _TWO_PI * np.arange(N_ORBIT) / N_ORBIT
    m = p.r_c * p.flap_stiffness * X[:, XB_FLAP]
    amp, p2p, duty = [], [], []
    for i in range(3):
        amp.append(_p2p_1p(m[:, i], psi + _TWO_PI * i / 3, wt))
        p2p.append(float(m[:, i].max() - m[:, i].min()))
        duty.append(float(np.sum(wt * np.abs(U[:, i] - X[:, XB_PITCH.start + i])) / p.pitch_tau))
    Q, R = lq_weights(plant, weights)
    cost = float(np.sum(wt * stage_cost(X - design.x_trim[None], U - design.u_trim[None], Q, R)))
    return {"p2p_1p": float(np.mean(amp)), "p2p": float(np.mean(p2p)), "pitch_duty": float(np.mean(duty)),
            "cost": cost}


def stage_cost(y: np.ndarray, v: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """yᵀQy + vᵀRv per sample of state deviations ``y`` (..., 10) and input deviations ``v`` (..., 3)."""
    return np.einsum("...i,ij,...j->...", y, Q, y) + np.einsum("...i,ij,...j->...", v, R, v)


def turbulent_loads(designs: dict[str, IPCDesign], plant: Plant, turbine: Any, *, duration: float = 200.0,
                    t_from: float = 20.0, seeds: tuple[int, ...] = (0, 1, 2, 3), turbulence_class: str = "C",
                    dt: float = 0.01, wohler: float = 10.0, rate_max: float = math.radians(10.0),
                    weights: dict[str, float] | None = None) -> dict[str, Any]:
    """The designs in turbulent sheared wind: every law runs on the same seeded Kaimal hub-wind records (common
    random numbers, one batched simulation) with the plant's shear, tower shadow and tilt on top.

    The hub wind of :func:`windcontrol.models.wind.kaimal_batch` (mean: the designs' wind; IEC class
    ``turbulence_class``) is uniform over the rotor: the blades see the shear's 1P plus the record, not the 1P of
    rotationally sampled turbulence, so the figures are for the feedback's turbulence response and the deterministic
    1P together. Controller as in :func:`compare_cyclic` (10 ms, pitch rate limited to ``rate_max``); every
    run starts from the first design's trim (ψ = 0).

    Returns
    -------
    dict: ``metrics`` {name: {``rms_moment`` [N m] (std of the out-of-plane root moment), ``del_moment`` [N m]
    (damage-equivalent load range, Wöhler exponent ``wohler``, 1 Hz equivalent cycles), ``pitch_duty`` mean|β̇|
    [rad/s], ``pitch_rms`` std of β [rad] (each averaged over the blades), ``speed_rms`` std of ω [rad/s],
    ``cost``: the time-mean of the design criterion (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) with
    ``weights`` (as :func:`orbit_metrics`, here along the turbulent run) [1/s]; each of shape (len(seeds),), over
    t ≥ ``t_from``}}, ``seeds``, ``wind`` (the records) and ``results`` (the batched
    SimResult, scenario index p·S + s for design p and seed s).

    Raises
    ------
    ConfigError
        No designs, or designs for different winds; ``t_from`` not in [0, duration); no seeds; a non-positive
        ``duration``, ``dt``, ``wohler`` or ``rate_max``; an unknown turbulence class (named).
    """
    if not designs:
        raise ConfigError("designs: expected at least one IPCDesign, found none")
    winds = {float(d.wind) for d in designs.values()}
    if len(winds) != 1:
        raise ConfigError(f"designs: expected designs for one mean wind, found {sorted(winds)} m/s")
    require_positive(SimpleNamespace(duration=duration, dt=dt, wohler=wohler, rate_max=rate_max),
                     ("duration", "dt", "wohler", "rate_max"))
    if not (isinstance(t_from, int | float) and 0.0 <= t_from < duration):
        raise ConfigError(f"t_from: expected a start of the evaluation in [0, duration = {duration:g}) s, "
                          f"found {t_from!r}")
    seeds = tuple(seeds)
    if not seeds:
        raise ConfigError("seeds: expected at least one wind seed, found none")
    mean = winds.pop()
    names = list(designs)
    ctrls = [PeriodicGainController.from_design(designs[k], plant, dt, rate_max) for k in names]
    wind = kaimal_batch(mean, duration, dt, seeds, hub_height=turbine.hub_height, turbulence_class=turbulence_class)
    x0, u0 = ctrls[0].initial_plant_state(plant, mean)
    log = [*STATE_NAMES[1:], *INPUT_NAMES, "root_moment_1", "root_moment_2", "root_moment_3"]
    Q, R = lq_weights(plant, weights)
    res = Scenario(turbine, ctrls[0], wind, duration, dt, plant=plant, actuators=None, x0=x0, u0=u0, log=log,
                   controller_params=[c.params for c in ctrls], common_random_numbers=True).run()
    sel = np.asarray(res.time) >= t_from
    window = float(np.sum(sel)) * dt
    n_s = len(seeds)
    metrics = {}
    for p, k in enumerate(names):
        rows = slice(p * n_s, (p + 1) * n_s)
        m = np.stack([np.asarray(res[f"root_moment_{i}"])[rows][:, sel] for i in (1, 2, 3)])  # (3, S, n)
        X = np.stack([np.asarray(res[n])[rows][:, sel] for n in STATE_NAMES[1:]], axis=-1)  # (S, n, 10)
        U = np.stack([np.asarray(res[n])[rows][:, sel] for n in INPUT_NAMES], axis=-1)  # (S, n, 3)
        b = np.moveaxis(X[..., XB_PITCH], -1, 0)  # (3, S, n)
        cost = stage_cost(X - designs[k].x_trim, U - designs[k].u_trim, Q, R)
        dels = np.array([[damage_equivalent_load(m[i, j], wohler, duration=window) for j in range(n_s)]
                         for i in range(3)])
        metrics[k] = {"rms_moment": m.std(axis=2).mean(axis=0), "del_moment": dels.mean(axis=0),
                      "pitch_duty": (np.abs(np.diff(b, axis=2)).mean(axis=2) / dt).mean(axis=0),
                      "pitch_rms": b.std(axis=2).mean(axis=0),
                      "speed_rms": X[..., XB_OMEGA].std(axis=1), "cost": cost.mean(axis=1)}
    return {"metrics": metrics, "seeds": seeds, "wind": wind, "results": res}


_DUTY_SCALES = (0.94, 1.0, 1.06)  # pitch-weight scales of the (a) designs that trace its load/duty trade-off


def compare_cyclic(turbine: Any, wind: float = 16.0, *, duration: float = 40.0, dt: float = 0.01,
                   weights: dict[str, float] | None = None, n_psi: int = 72, plant: Plant | None = None,
                   n_initial: int = 8, seed: int = 0, inflow: str = "sheared", feedforward: str = "closed-loop"
                   ) -> dict[str, Any]:
    """Collective vs cyclic (a) periodic, (b) sampled, (c) averaged LQR in steady sheared wind with tower shadow
    and rotor up-tilt (``plant``'s; default :func:`ipc_plant` with the turbine's or 5° tilt), all designed on the
    ``inflow`` model (:func:`linear_periodic`; the simulated plant is always the sheared one) with the same
    ``feedforward`` (see :func:`periodic_lqr`; ``"none"`` for ``inflow="uniform"``).

    Returns
    -------
    dict: ``metrics`` {method: blade_load_metrics over the second half of the non-linear run, plus ``lq_cost``:
    the mean of the design's quadratic criterion along that forced run (speed, root-moment and pitch deviations from
    trim, normalised) [-], ``linear_cost`` (n_initial,): :func:`linear_lq_cost` on the sheared linear model
    about the constant-pitch trim (the one the ``"none"``/``"trim"`` gains are designed on) from
    ``n_initial`` seeded initial deviations (normal, std 0.05 rad/s, 1°, 0.1 m, 0.2 m/s for speed, pitch, flap,
    flap rate) [-], and ``forced_cost``: :func:`forced_lq_cost` (on the sheared linear model) [1/s]},
    ``results`` {method: SimResult},
    ``orbit``: :func:`orbit_metrics` (the non-linear periodic steady state), and for (b) and (c)
    ``excess_1p_at_equal_duty``: their orbit's 1P p2p over that of (a) at the *same* pitch duty, minus 1 [-] —
    (a)'s load/duty trade-off traced by designs with the pitch weight scaled by 0.94, 1 and 1.06 and interpolated
    quadratically (the designs differ in aggressiveness at equal weights, so the raw p2p mixes load reduction and
    pitch effort); ``trade_off`` holds those (a) points},
    ``results`` {method: SimResult},
    ``designs``, ``shear_true`` (V_s, V_c) [m/s], ``shear_estimate`` (from the collective run) [m/s] and
    ``initial_deviations`` (n_initial, 10) [SI].
    """
    plant = plant or ipc_plant(turbine)
    kw = {"weights": weights, "n_psi": n_psi, "inflow": check_inflow(inflow),
          "feedforward": check_feedforward(feedforward, inflow)}
    designs = {"collective": collective_lqr(plant, turbine, wind, **kw),
               "periodic": periodic_lqr(plant, turbine, wind, **kw),
               "sampled": sampled_lqr(plant, turbine, wind, **kw),
               "averaged": averaged_lqr(plant, turbine, wind, **kw)}
    results, metrics = {}, {}
    ctrls = {k: PeriodicGainController.from_design(d, plant, dt) for k, d in designs.items()}
    x0, u0 = ctrls["collective"].initial_plant_state(plant, wind)
    log = ["azimuth", "omega_r", "pitch_1", "pitch_2", "pitch_3", "root_moment_1", "root_moment_2", "root_moment_3"]
    w = dict(IPC_WEIGHTS, **(weights or {}))
    kq = plant.params.r_c * plant.params.flap_stiffness
    xs = designs["collective"].x_trim
    for k, c in ctrls.items():
        r = Scenario(turbine, c, wind, duration, dt, plant=plant, actuators=None, x0=x0, u0=u0, log=log).run()
        results[k] = r
        metrics[k] = blade_load_metrics(r, 0.5 * duration)
        sel = r.time >= 0.5 * duration
        j = ((r["omega_r"][sel] - xs[XB_OMEGA]) / w["omega"]) ** 2
        for i in range(3):
            j = j + ((r[f"root_moment_{i + 1}"][sel] - kq * xs[XB_FLAP.start + i]) / w["moment"]) ** 2
            j = j + ((r[f"pitch_{i + 1}"][sel] - xs[XB_PITCH.start + i]) / w["pitch"]) ** 2
        metrics[k]["lq_cost"] = float(np.mean(j))
    scale = np.array([0.05, *[math.radians(1.0)] * 3, *[0.1] * 3, *[0.2] * 3])
    X0 = np.random.default_rng(seed).normal(size=(n_initial, 10)) * scale
    for k, d in designs.items():
        metrics[k]["linear_cost"] = linear_lq_cost(d, plant, turbine, X0, weights=weights)
        metrics[k]["forced_cost"] = forced_lq_cost(d, plant, turbine, weights=weights)
    for k, d in designs.items():
        metrics[k]["orbit"] = orbit_metrics(d, plant, turbine, weights=weights)
    trade = []
    for sc in _DUTY_SCALES:
        d = designs["periodic"] if sc == 1.0 else periodic_lqr(plant, turbine, wind, **dict(kw, weights=dict(
            w, pitch=w["pitch"] * sc)))
        trade.append(metrics["periodic"]["orbit"] if sc == 1.0 else orbit_metrics(d, plant, turbine, weights=weights))
    duties = np.array([t["pitch_duty"] for t in trade])
    coef = np.polyfit(duties, [t["p2p_1p"] for t in trade], 2)
    for k in ("sampled", "averaged"):
        o = metrics[k]["orbit"]
        if not duties.min() <= o["pitch_duty"] <= duties.max():
            _log.warning("compare_cyclic: the %s design's pitch duty %.4g rad/s lies outside (a)'s traced range "
                         "%.4g-%.4g rad/s; its equal-duty comparison is extrapolated", k, o["pitch_duty"],
                         duties.min(), duties.max())
        metrics[k]["excess_1p_at_equal_duty"] = float(o["p2p_1p"] / np.polyval(coef, o["pitch_duty"]) - 1.0)
    _, vs, vc = wind_harmonics(plant, wind)
    est = estimate_shear(results["collective"], plant, turbine, wind, 0.5 * duration)
    return {"metrics": metrics, "results": results, "designs": designs, "shear_true": (vs, vc),
            "shear_estimate": est, "initial_deviations": X0, "trade_off": trade}

"""Novak study stages that run the closed-loop simulator: identification experiment, the six controllers on
the non-linear plant (batched, common random numbers) and the stall run-away."""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import replace
from typing import Any

import numpy as np

from windcontrol.control.torque import (
    ExcitedPIController,
    LinearTorqueController,
    LQGTorqueController,
    OmegaSquaredController,
    TrackingSpeedController,
    TrackingTorqueController,
)
from windcontrol.errors import IdentificationError
from windcontrol.models import aero
from windcontrol.models import wind as windmod
from windcontrol.models.turbine import Turbine, load_turbine
from windcontrol.sim import Sensor, simulate, simulate_batch
from windcontrol.studies import novak_model as nm

__all__ = ["identification_study", "nonlinear_study", "runaway_study", "build_controllers", "metrics"]

log = logging.getLogger(__name__)


def _tacho_std(model: nm.NormalizedModel, dt_ctrl: float) -> float:
    """Sample std of the tachometer noise on ω_g [rad/s] equivalent to the density R2 at dt_ctrl."""
    return model.omega0 * math.sqrt(model.R2 / dt_ctrl)


def _x_op(turbine: Turbine, model: nm.NormalizedModel) -> np.ndarray:
    return np.array([model.omega0, model.omega0, model.torque0 / turbine.params.K_s])


# ======================================================================================================
# Identification experiment
# ======================================================================================================
def identification_study(turbine: Turbine, s: Any) -> dict[str, Any]:
    """Closed-loop experiment (PI + PRBS) on the simulated plant, then ARMAX(3,3,2), indirect spectral,
    grey-box and Novak's indirect physical parameters."""
    from windcontrol import ident
    from windcontrol.linear import linearize, modes

    model = nm.normalized_model(turbine, s.wind_mean, s.intensity, s.hub_height, pulses_per_rev=s.pulses_per_rev,
                                dt_ctrl=s.dt_ctrl)
    plant = turbine.plant("two_mass")
    n = int(round(s.id_duration / s.dt_ctrl))
    ex = ident.prbs(n, n_bits=10, clock_period=1, amplitude=s.prbs_amplitude, seed=s.seed)
    q0, w0 = model.torque0, model.omega0
    # PI speed loop (slow: bandwidth ≈ 1 rad/s, far below the 16.8 rad/s resonance), as in the experiment.
    J = turbine.params.J_t + turbine.params.J_g
    pi = ExcitedPIController(dt=s.dt_ctrl, omega_ref=w0, torque0=q0, kp=1.0 * J, ki=0.3 * J, excitation=ex,
                             torque_max=4 * q0)
    # Lower turbulence than the control study: the experiment is chosen in steady conditions.
    wind = windmod.first_order_turbulence(s.wind_mean, s.id_intensity * s.wind_mean, model.Tw, s.id_duration,
                                          s.dt_plant, seed=s.seed + 100)
    res = simulate(plant, pi, wind, duration=s.id_duration, dt_plant=s.dt_plant, x0=_x_op(turbine, model),
                   sensors={"omega_g": Sensor(noise_std=_tacho_std(model, s.dt_ctrl))},
                   log=("omega_g_meas", "torque_gen"), decimation=int(round(s.dt_ctrl / s.dt_plant)),
                   seed=s.seed + 200)
    # Logged at the controller rate: the measurement taken at k and the torque it produced, held over
    # [k, k+1) — so y[k] responds to u[k-1] (delay nk = 1).
    y = res["omega_g_meas"][:n]
    u = res["torque_gen"][:n]
    y = y - y.mean()
    du = u - u.mean()
    data = ident.IdData(y=y, u=-du, dt=s.dt_ctrl, input_names=("minus_torque_gen",), output_names=("omega_g",),
                        ux=-ex, closed_loop=True)
    armax = ident.ARMAX(na=3, nb=3, nc=2, nk=1).fit(data)
    # Box–Jenkins: the same plant order with an independent noise model. The turbulence reaches ωG through
    # the aero torque (another numerator) and is coloured by Tw, which ARMAX's C/A cannot represent, so ARMAX
    # is biased here; BJ is consistent in closed loop and gives the physical parameters.
    bj = ident.BJ(nb=3, nc=2, nd=2, nf=3, nk=1).fit(data)
    cont = ident.to_continuous(bj, "zoh")
    cont_armax = ident.to_continuous(armax, "zoh")
    import control

    tf = control.ss2tf(cont.ss.to_control())
    num = np.atleast_1d(np.squeeze(tf.num[0][0]))
    den = np.atleast_1d(np.squeeze(tf.den[0][0]))
    num, den = num / den[0], den / den[0]
    apriori = load_turbine("nwp400", variant="a-priori").params
    phys = ident.two_mass_from_tf(num[-3:], den, inertia_sum=apriori.J_t + apriori.J_g)
    # Truth: the simulated plant linearised at the operating point.
    true_ss = linearize(plant, _x_op(turbine, model), [q0], [s.wind_mean]).select(["torque_gen"], ["omega_g"])
    true_pair = modes(true_ss).oscillatory()
    id_pair = cont.modes.oscillatory()
    gamma_true, _ = aero.linearization_coefficients(turbine.cp_model, w0, s.wind_mean, 0.0, turbine.radius,
                                                    turbine.rho)
    # Indirect spectral estimate (closed loop, external PRBS) and the biased direct one.
    nper = 512
    ind = ident.indirect_tf(data, nperseg=nper)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ident.ClosedLoopBiasWarning)
        direct = ident.welch_tf(data, nperseg=nper)
    # Grey-box fit of JT, JG, Ks, Bs on the physical plant (input +QE).
    gdata = ident.IdData(y=y, u=du, dt=s.dt_ctrl, input_names=("torque_gen",), output_names=("omega_g",),
                         closed_loop=True)
    guess = plant.with_params(replace(turbine.params, J_t=apriori.J_t, J_g=apriori.J_g, K_s=apriori.K_s,
                                      B_s=apriori.B_s))
    try:
        grey = ident.GreyBox(plant=guess, free=("J_t", "J_g", "K_s", "B_s"), input="torque_gen", output="omega_g",
                             x0=_x_op(turbine, model), u0=[q0], d0=[s.wind_mean], n_starts=s.grey_box_starts,
                             seed=s.seed, max_iter=200).fit(gdata)
        grey_note = f"converged: {grey.n_iter_} iterations"
    except IdentificationError as exc:  # reported in the table and the report, not hidden
        log.warning("grey-box fit did not converge: %s", exc)
        grey, grey_note = None, f"did not converge: {exc}"
    w_grid = np.linspace(3.0, 30.0, 400)
    true_fr = true_ss.freqresp(w_grid)[:, 0, 0]
    p = turbine.params
    table = [
        {"parameter": "J_t [kg m²]", "a-priori": apriori.J_t, "true (simulated)": p.J_t, "indirect (BJ)": phys.JT,
         "grey-box": _grey(grey, "J_t")},
        {"parameter": "J_g [kg m²]", "a-priori": apriori.J_g, "true (simulated)": p.J_g, "indirect (BJ)": phys.JG,
         "grey-box": _grey(grey, "J_g")},
        {"parameter": "K_s [N m/rad]", "a-priori": apriori.K_s, "true (simulated)": p.K_s,
         "indirect (BJ)": phys.Ks, "grey-box": _grey(grey, "K_s")},
        {"parameter": "B_s [N m s/rad]", "a-priori": apriori.B_s, "true (simulated)": p.B_s,
         "indirect (BJ)": phys.Bs, "grey-box": _grey(grey, "B_s")},
        {"parameter": "gamma [N m s/rad]", "a-priori": float("nan"), "true (simulated)": gamma_true,
         "indirect (BJ)": phys.gamma, "grey-box": float("nan")},
    ]
    return {
        "n_samples": n, "dt": s.dt_ctrl,
        "fit_1step_percent": float(ident.compare(bj, data, k=1)),
        "fit_1step_percent_armax": float(ident.compare(armax, data, k=1)),
        "armax_modes": cont_armax.as_dict()["modes"],
        "armax_zeros": np.abs(cont_armax.zeros).tolist(), "bj_zeros": np.abs(cont.zeros).tolist(),
        "grey_box_note": grey_note,
        "armax": {"A": armax.A_.tolist(), "B": armax.B_.tolist(), "C": armax.C_.tolist()},
        "novak_armax": {"A": [1, -2.27, 2.19, -0.91], "B": [0, 0.26, -0.45, 0.24], "C": [1, -1.46, 0.78]},
        "continuous_num": num.tolist(), "continuous_den": den.tolist(),
        "modes_identified": cont.as_dict()["modes"],
        "resonance_identified": float(id_pair.wn[0]), "zeta_identified": float(id_pair.zeta[0]),
        "resonance_true": float(true_pair.wn[0]), "zeta_true": float(true_pair.zeta[0]),
        "physical": {"JT": phys.JT, "JG": phys.JG, "Ks": phys.Ks, "Bs": phys.Bs, "gamma": phys.gamma,
                     "scale": phys.scale},
        "grey_box": {k: [_grey(grey, k), _grey_std(grey, k)] for k in ("J_t", "J_g", "K_s", "B_s")},
        "table": table,
        "freq": {"omega": w_grid.tolist(), "true": np.abs(true_fr).tolist(),
                 "bj": np.abs(cont.ss.freqresp(w_grid)[:, 0, 0]).tolist(),
                 "armax": np.abs(cont_armax.ss.freqresp(w_grid)[:, 0, 0]).tolist(),
                 "grey_box": (np.full(w_grid.size, np.nan) if grey is None else np.abs(linearize(
                     plant.with_params(grey.params_), _x_op(turbine, model), [q0], [s.wind_mean]).select(
                     ["torque_gen"], ["omega_g"]).freqresp(w_grid)[:, 0, 0])).tolist(),
                 "indirect_omega": ind.omega.tolist(), "indirect": np.abs(ind.response).tolist(),
                 "direct_omega": direct.omega.tolist(), "direct": np.abs(direct.response).tolist()},
    }


def _grey(g: Any, name: str) -> float:
    return float("nan") if g is None else float(g.estimates_[name])


def _grey_std(g: Any, name: str) -> float:
    return float("nan") if g is None else float(g.std_[name])


# ======================================================================================================
# Non-linear study
# ======================================================================================================
def build_controllers(turbine: Turbine, model: nm.NormalizedModel, designs: dict, s: Any,
                      omega_min: float | None = None) -> dict[str, tuple[Any, list[Any], list[dict]]]:
    """The six controller families: for each, a static controller, its parameter sets and their labels."""
    om = turbine.operation.min_rotor_speed if omega_min is None else omega_min
    common = dict(dt=s.dt_ctrl, k_opt=turbine.k_opt, omega_min=om, torque_max=4 * model.torque0)
    fam: dict[str, tuple[Any, list[Any], list[dict]]] = {}
    d = nm.discretize(model, s.dt_ctrl)
    est = dict(Phi=d.Phi, Gamma=d.Gamma, C=d.C, M=d.M, eta=model.eta, omega0=model.omega0,
               torque0=model.torque0, **common)
    # LQG is designed in discrete time at dt_ctrl (its Kalman filter is far faster than 1/dt_ctrl, so the
    # continuous design cannot be sampled) and propagates its estimate with the applied torque.
    lqg = [LQGTorqueController(name="LQG", L=nm.discrete_lq_gain(model, a, s.dt_ctrl), **est) for a in s.nl_alphas]
    fam["LQG"] = (lqg[0], [c.params for c in lqg], [{"alpha": a} for a in s.nl_alphas])
    for kind in ("LP", "HPLP"):  # slow enough to be sampled by Tustin
        ctrls = [LinearTorqueController(kind, designs[(kind, a)].Ac, designs[(kind, a)].Bc, designs[(kind, a)].Cc,
                                        omega0=model.omega0, torque0=model.torque0, **common) for a in s.nl_alphas]
        fam[kind] = (ctrls[0], [c.params for c in ctrls], [{"alpha": a} for a in s.nl_alphas])
    for kind, cls, kp in (("TS", TrackingSpeedController, s.ts_kp), ("TQ", TrackingTorqueController, s.tq_kp)):
        ctrls = [cls(name=kind, kp=kp, T_filter=tf, **est) for tf in s.nl_filter_times]
        fam[kind] = (ctrls[0], [c.params for c in ctrls], [{"T_filter": tf, "kp": kp} for tf in s.nl_filter_times])
    w2 = [OmegaSquaredController(T_filter=tf, **common) for tf in (0.0, *s.nl_filter_times)]
    fam["omega2"] = (w2[0], [c.params for c in w2], [{"T_filter": c.T_filter} for c in w2])
    return fam


def metrics(turbine: Turbine, model: nm.NormalizedModel, res: Any, skip: float = 10.0) -> dict[str, np.ndarray]:
    """Per-scenario normalised mean power loss δP = 1 − ΣP/ΣP_ideal (P_ideal with cp_max at the same wind) and
    torque std √(var Q + var QE)/Q0, after ``skip`` seconds."""
    k = res.time >= skip
    p = turbine.params
    pa = res["power_aero"][..., k]
    w = res["wind"][..., k]
    ideal = 0.5 * p.rho * math.pi * p.radius**2 * turbine.cp_max * w**3
    loss = 1.0 - pa.mean(axis=-1) / ideal.mean(axis=-1)
    q = res["torque_shaft"][..., k]
    qe = res["torque_gen"][..., k]
    tstd = np.sqrt(q.var(axis=-1) + qe.var(axis=-1)) / model.torque0
    return {"power_loss": loss, "torque_std": tstd, "omega_min": res["omega_r"][..., k].min(axis=-1)}


def _winds(model: nm.NormalizedModel, s: Any, duration: float) -> list[Any]:
    sigma = s.intensity * s.wind_mean
    return [windmod.first_order_turbulence(s.wind_mean, sigma, model.Tw, duration, s.dt_plant, seed=s.seed + i)
            for i in range(s.nl_seeds)]


def nonlinear_study(turbine: Turbine, model: nm.NormalizedModel, designs: dict, s: Any) -> list[dict[str, Any]]:
    """All six controllers on the non-linear two-mass plant, every parameter set on the same wind and noise
    realisations (common random numbers), one ``vmap`` batch per controller family."""
    plant = turbine.plant("two_mass")
    winds = _winds(model, s, s.nl_duration)
    seeds = [s.seed + 1000 + i for i in range(s.nl_seeds)]
    sensors = {"omega_g": Sensor(noise_std=_tacho_std(model, s.dt_ctrl))}
    rows: list[dict[str, Any]] = []
    for kind, (ctrl, params, labels) in build_controllers(turbine, model, designs, s).items():
        res = simulate_batch(plant, ctrl, winds, duration=s.nl_duration, dt_plant=s.dt_plant, seeds=seeds,
                             controller_params=params, x0=_x_op(turbine, model), sensors=sensors,
                             log=("power_aero", "torque_shaft", "torque_gen", "wind", "omega_r"),
                             decimation=int(round(s.dt_ctrl / s.dt_plant)), common_random_numbers=True)
        m = metrics(turbine, model, res)
        n_s = len(seeds)
        for i, lab in enumerate(labels):
            sl = slice(i * n_s, (i + 1) * n_s)
            rows.append({"controller": kind, **lab, "power_loss_pct": 100 * float(m["power_loss"][sl].mean()),
                         "torque_std": float(m["torque_std"][sl].mean()),
                         "omega_r_min": float(m["omega_min"][sl].min())})
        log.info("non-linear study: %s done", kind)
    return rows


def runaway_study(turbine: Turbine, model: nm.NormalizedModel, s: Any, alpha: float = 0.01,
                  duration: float = 120.0) -> dict[str, Any]:
    """A too-low power-loss penalty (LP designed at a tiny α: almost constant torque) in a wind lull: without
    the lower speed limit the rotor decelerates into stall and does not come back (Novak Fig. 14); with it,
    the K ω² cap below ``min_rotor_speed`` brings it back."""
    lp, _ = nm.optimize_controller(model, "LP", alpha, [(0.05, 5.0), (0.2, 2.0)])
    t = np.arange(0.0, duration + s.dt_plant / 2, s.dt_plant)
    base = windmod.first_order_turbulence(s.wind_mean, 0.5 * s.intensity * s.wind_mean, model.Tw, duration,
                                          s.dt_plant, seed=s.seed + 500).values
    lull = -3.0 * np.clip((t - 20.0) / 10.0, 0, 1) * np.clip((80.0 - t) / 10.0, 0, 1)
    wind = base[: t.size] + lull
    plant = turbine.plant("two_mass")
    out: dict[str, Any] = {"alpha": alpha, "K": lp.params["K"], "T": lp.params["T"],
                           "omega_min_limit": turbine.operation.min_rotor_speed}
    dec = int(round(0.1 / s.dt_plant))
    for label, om in (("without limit", 0.0), ("with limit", turbine.operation.min_rotor_speed)):
        c = LinearTorqueController("LP", lp.Ac, lp.Bc, lp.Cc, dt=s.dt_ctrl, omega0=model.omega0,
                                   torque0=model.torque0, k_opt=turbine.k_opt, omega_min=om,
                                   torque_max=4 * model.torque0)
        r = simulate(plant, c, wind, duration=duration, dt_plant=s.dt_plant, x0=_x_op(turbine, model),
                     log=("omega_r", "torque_gen", "wind", "tsr"), decimation=dec)
        out[label] = {"time": r.time.tolist(), "omega_r": r["omega_r"].tolist(), "torque_gen": r["torque_gen"].tolist(),
                      "wind": r["wind"].tolist(), "tsr": r["tsr"].tolist(),
                      "omega_r_end": float(r["omega_r"][-1]), "omega_r_min": float(r["omega_r"].min())}
    out["omega0"] = model.omega0
    return out

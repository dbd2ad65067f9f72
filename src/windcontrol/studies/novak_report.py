"""The Novak study's report: figures (matplotlib, Agg) and tables into a self-contained HTML file."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.report import Report
from windcontrol.studies import novak_model as nm

__all__ = ["write_report", "figures"]

_STYLE = {"LQ": ("k", "--", "."), "LQG": ("C0", "-", "o"), "LP": ("C1", ":", "s"), "HPLP": ("C2", "-.", "^"),
          "TS": ("C3", "-", "v"), "TQ": ("C4", "-", "D"), "omega2": ("C5", "-", "x")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_tradeoff(rows: list[dict[str, Any]], title: str):
    """Power loss [%] against torque std [-], one curve per controller (Fig. 12 / Fig. 15)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for kind in dict.fromkeys(r["controller"] for r in rows):
        pts = sorted(((r["power_loss_pct"], r["torque_std"]) for r in rows if r["controller"] == kind
                      and math.isfinite(r["power_loss_pct"])), key=lambda p: p[1])
        if not pts:
            continue
        c, ls, mk = _STYLE.get(kind, ("k", "-", "o"))
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=c, ls=ls, marker=mk, label=kind)
    ax.set_xlabel("mean power loss [% of optimal]")
    ax.set_ylabel("torque std (shaft + generator) [normalised]")
    ax.set_xscale("log")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return fig


def fig_identification(ident: dict[str, Any]):
    plt = _plt()
    f = ident["freq"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.semilogy(f["omega"], f["true"], "k-", lw=2, label="true (linearised simulated plant)")
    ax.semilogy(f["omega"], f["bj"], "C0--", label="BJ(3,2,2,3)")
    ax.semilogy(f["omega"], f["armax"], "C1:", label="ARMAX(3,3,2)")
    if np.all(np.isfinite(f["grey_box"])):
        ax.semilogy(f["omega"], f["grey_box"], "C4-.", label="grey box")
    w = np.asarray(f["indirect_omega"])
    k = (w >= f["omega"][0]) & (w <= f["omega"][-1])
    ax.semilogy(w[k], np.asarray(f["indirect"])[k], "C2.", ms=4, label="spectral, indirect (via PRBS)")
    wd = np.asarray(f["direct_omega"])
    kd = (wd >= f["omega"][0]) & (wd <= f["omega"][-1])
    ax.semilogy(wd[kd], np.asarray(f["direct"])[kd], "C3x", ms=3, label="spectral, direct (biased)")
    ax.set_xlabel("ω [rad/s]")
    ax.set_ylabel("|ωG / (−QE)| [rad/s per N m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Closed-loop identification (Novak Fig. 7–8)")
    return fig


def fig_coupling(c: dict[str, Any]):
    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(12, 3.8))
    w = c["frequency"]
    for label, cur in c["curves"].items():
        a1.loglog(w, cur["omega_g_over_torque_gen"], label=f"μ = {label}")
        a2.loglog(w, cur["shaft_over_aero"], label=f"μ = {label}")
    a1.set_title("|ωG/QE|")
    a2.set_title("|Q/QA|")
    for a in (a1, a2):
        a.set_xlabel("ω [rad/s]")
        a.grid(True, which="both", alpha=0.3)
        a.axvline(c["resonance_converter"], color="k", lw=0.5)
        a.axvline(c["resonance_stiff_grid"], color="k", lw=0.5, ls="--")
    a2.legend(fontsize=7)
    mus = np.array([r["mu"] for r in c["sweep"]][1:-1])
    zs = np.array([r["zeta"] for r in c["sweep"]][1:-1])
    a3.semilogx(mus, zs, "C0-")
    a3.axvline(c["mu_c"], color="C3", ls="--", label=f"μc = {c['mu_c']:.3g} N m s/rad")
    a3.set_xlabel("slip stiffness μ [N m s/rad]")
    a3.set_ylabel("damping ratio of the drive-train mode [-]")
    a3.legend(fontsize=8)
    a3.grid(True, which="both", alpha=0.3)
    fig.suptitle("Generator coupling (Novak Fig. 5): solid line √(Ks(JT+JG)/(JT JG)), dashed √(Ks/JT)")
    fig.tight_layout()
    return fig


def fig_step(step: dict[str, Any]):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    t = step["time"]
    for kind in ("LQG", "HPLP", "LP"):
        c, ls, _ = _STYLE[kind]
        ax.plot(t, step[kind]["torque_gen"], color=c, ls=ls, label=kind)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time after the wind step [s]")
    ax.set_ylabel("generator torque Q̄E [normalised]")
    ax.set_title(f"Response to a {100 * step['step']:.0f} % wind step (α = {step['alpha']:g}; Novak Fig. 13)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def fig_runaway(r: dict[str, Any]):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    for label, c in (("without limit", "C3"), ("with limit", "C0")):
        a1.plot(r[label]["time"], r[label]["omega_r"], color=c, label=label)
        a2.plot(r[label]["time"], np.asarray(r[label]["torque_gen"]) / 1e3, color=c, label=label)
    a1.axhline(r["omega_min_limit"], color="k", ls="--", lw=0.7, label="lower speed limit")
    a1.set_ylabel("rotor speed [rad/s]")
    a1.legend(fontsize=8)
    a1.grid(True, alpha=0.3)
    ax_w = a2.twinx()
    ax_w.plot(r["with limit"]["time"], r["with limit"]["wind"], color="0.6", lw=0.8)
    ax_w.set_ylabel("wind [m/s]", color="0.5")
    a2.set_ylabel("generator torque [kN m]")
    a2.set_xlabel("time [s]")
    a2.grid(True, alpha=0.3)
    fig.suptitle(f"Stall run-away with a too-low power-loss penalty (α = {r['alpha']:g}; Novak Fig. 14)")
    return fig


def figures(result: Any) -> dict[str, Any]:
    """All figures of the study as matplotlib figures, keyed by file name."""
    return {
        "identification": fig_identification(result.identification),
        "coupling": fig_coupling(result.coupling),
        "fig12_linear": fig_tradeoff(result.linear, "Linear analysis (exact, Lyapunov) — Novak Fig. 12"),
        "fig13_step": fig_step(result.step),
        "fig15_nonlinear": fig_tradeoff(result.nonlinear, "Non-linear simulations — Novak Fig. 15"),
        "fig14_runaway": fig_runaway(result.runaway),
    }


def write_report(result: Any, model: nm.NormalizedModel, out: Path) -> Path:
    """Write ``out/report.html`` with every figure embedded, the tables (also as CSV) and the settings."""
    s = result.settings
    rep = Report("Novak et al. (1995) — variable-speed drive-train identification and control, reproduced", out)
    figs = figures(result)
    rep.text("The whole chain of the 1995 IEEE Control Systems paper on the nwp400 turbine: a closed-loop "
             "identification experiment on the simulated plant, the physical parameters recovered from it, the "
             "generator-coupling analysis, the exact linear trade-off of LQ/LQG/LP/HPLP, the step response and the "
             "six controllers on the non-linear plant with common wind and noise realisations.")
    rep.heading("Operating point and normalised model")
    rep.table([{"quantity": k, "value": v} for k, v in (
        ("wind w0 [m/s]", model.wind0), ("tip-speed ratio λ0 [-]", model.tsr0),
        ("rotor speed ω0 [rad/s]", model.omega0),
        ("torque Q0 [N m]", model.torque0), ("η = λcq'/cq [-]", model.eta), ("kc (cp curvature) [-]", model.kc),
        ("Tw [s]", model.Tw), ("turbulence intensity [-]", model.intensity), ("Rw [1/Hz]", model.Rw),
        ("R2 (tachometer) [1/Hz]", model.R2), ("R2/Rw [-]", model.R2 / model.Rw), ("jT [s]", model.jT),
        ("jG [s]", model.jG), ("ks [1/s]", model.ks), ("bs [-]", model.bs))], float_format="{:.5g}")
    idr = result.identification
    rep.heading("1. Identification (closed loop: PI speed controller + PRBS)")
    rep.text(f"{idr['n_samples']} samples at T = {idr['dt']} s. Resonance identified {idr['resonance_identified']:.3f} "
             f"rad/s (ζ = {idr['zeta_identified']:.4f}) vs the simulated plant's {idr['resonance_true']:.3f} rad/s "
             f"(ζ = {idr['zeta_true']:.4f}). One-step prediction fit {idr['fit_1step_percent']:.1f} %. ARMAX(3,3,2) "
             f"(Novak's structure) is biased here: the turbulence reaches ωG through the aerodynamic torque and is "
             f"coloured by Tw, which its noise model C/A cannot represent — its modes are "
             f"{[(round(m['wn_rad_s'], 3), round(m['zeta'], 3)) for m in idr['armax_modes']]}. Box–Jenkins, with an "
             f"independent noise model, is consistent in closed loop and is used for the physical parameters. "
             f"Grey box: {idr['grey_box_note']}.")
    rep.table([{"polynomial": k, "identified ARMAX": " ".join(f"{v:.4g}" for v in idr["armax"][k]),
                "Novak (1995)": " ".join(f"{v:.4g}" for v in idr["novak_armax"][k])} for k in ("A", "B", "C")],
              caption="ARMAX(3,3,2) polynomials (B in rad/s per N m; Novak's in his unknown signal scaling)")
    rep.table(idr["table"], caption="Physical parameters: a-priori / true (simulated) / identified "
              "(inertia-sum scaling to the a-priori JT + JG)", csv_name="identification.csv", float_format="{:.4g}")
    rep.figure(figs["identification"], "identification", "Frequency functions of the identified models.")
    c = result.coupling
    rep.heading("2. Generator coupling")
    rep.text(f"Converter (μ = 0): resonance {c['resonance_converter']:.3f} rad/s; stiff grid (μ → ∞): "
             f"{c['resonance_stiff_grid']:.3f} rad/s. Damping-optimal slip stiffness μc = {c['mu_c']:.4g} N m s/rad "
             f"gives ζ = {c['zeta_max']:.3f}. A converter with generator-speed feedback k = μc has the same poles "
             f"(largest difference {c['speed_feedback_pole_error']:.2e} rad/s).")
    rep.figure(figs["coupling"], "coupling", "Frequency functions and damping against the generator stiffness.")
    rep.heading("3. Linear study (exact criterion from the Lyapunov equation)")
    rep.figure(figs["fig12_linear"], "fig12_linear",
               "Power loss vs torque standard deviation, increasing α to the left.")
    rep.table(result.linear, caption="Optimised controllers", csv_name="linear_study.csv")
    rep.heading("4. Step response")
    rep.text("Initial torque dip (minimum of Q̄E in the first two seconds): " + ", ".join(
        f"{k} {result.step[k]['dip']:.3f}" for k in ("LQG", "HPLP", "LP")) + ". LQG and HPLP first reduce the "
        "generator torque so the rotor can accelerate towards the new optimal speed; LP cannot.")
    rep.figure(figs["fig13_step"], "fig13_step", "Generator torque after a wind step.")
    rep.heading("5. Non-linear study (six controllers, common random numbers)")
    rep.text(f"{s.nl_seeds} wind/noise realisation(s) of {s.nl_duration:g} s, first-order turbulence "
             f"(intensity {s.intensity}, Tw = {model.Tw:.1f} s), tachometer noise, non-linear cp curve, lower speed "
             f"limit {result.runaway['omega_min_limit']:.2f} rad/s; one vmap batch per controller family.")
    rep.figure(figs["fig15_nonlinear"], "fig15_nonlinear", "Power loss vs torque std on the non-linear plant.")
    rep.table(result.nonlinear, caption="Non-linear runs (mean over realisations)", csv_name="nonlinear_study.csv")
    r = result.runaway
    rep.heading("6. Stall run-away and the lower speed limit")
    rep.text(f"LP designed with α = {r['alpha']:g} (K = {r['K']:.3g}, T = {r['T']:.3g} s) in a 3 m/s wind lull: "
             f"without the limit the rotor ends at {r['without limit']['omega_r_end']:.2f} rad/s (min "
             f"{r['without limit']['omega_r_min']:.2f}); with it at {r['with limit']['omega_r_end']:.2f} rad/s (min "
             f"{r['with limit']['omega_r_min']:.2f}), O.P. speed {r['omega0']:.2f} rad/s.")
    rep.figure(figs["fig14_runaway"], "fig14_runaway", "Rotor speed and generator torque during a lull.")
    settings = {k: (", ".join(f"{x:g}" for x in v) if isinstance(v, tuple) else v) for k, v in asdict(s).items()}
    settings["seeds used"] = (f"PRBS {s.seed}, identification wind {s.seed + 100}, "
                              f"identification noise {s.seed + 200}, "
                              f"non-linear winds {s.seed}…{s.seed + s.nl_seeds - 1}, non-linear noise "
                              f"{s.seed + 1000}…{s.seed + 1000 + s.nl_seeds - 1}, run-away wind {s.seed + 500}")
    rep.settings(settings)
    return rep.write()

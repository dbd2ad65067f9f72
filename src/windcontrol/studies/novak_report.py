"""The Novak study's report: figures (:mod:`windcontrol.plotting.novak`) and tables into a self-contained HTML
file."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from windcontrol.plotting.novak import figures
from windcontrol.report import Report
from windcontrol.studies import novak_model as nm

__all__ = ["write_report", "figures"]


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

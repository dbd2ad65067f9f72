"""The crane study's findings (Andersson & Majuri 2012): each result of the source judged on the study's numbers,
in the shared shape of :mod:`windcontrol.studies.findings` (claim, source, quantity, value, criterion, holds,
reason). Rows that do not hold stay in the table with their numbers and a one-line reason; rows whose claim
starts with ``caveat:`` report a shortcoming of this implementation, not a claim of the source.
"""

from __future__ import annotations

import math
from typing import Any

from windcontrol.studies.findings import finding

__all__ = ["LPV_REF", "L90", "SRC", "findings", "fixed_lqireset_verdicts", "l90_comparison", "pick"]

LPV_REF = "LPV (no x5)"  # the stabilising-only LPV without the lowest-pressure state, kept as a reference row
L90 = "L90 (open loop)"  # the original system of the source's Fig. 7.8: lever → valve openings, no feedback
SRC = "Andersson & Majuri 2012"


def pick(rows: list[dict[str, Any]], **kw: Any) -> dict[str, Any]:
    """The one row of ``rows`` whose keys equal ``kw`` (KeyError otherwise)."""
    hits = [r for r in rows if all(r.get(k) == v for k, v in kw.items())]
    if len(hits) != 1:
        raise KeyError(f"rows: expected one row with {kw}, found {len(hits)}")
    return hits[0]


def fixed_lqireset_verdicts(res: Any) -> list[dict[str, Any]]:
    """The fixed LQIreset at the minimum mass, linear (design model, gains as simulated and without the x5
    blend) and non-linear (simulated plant, damping estimated from the decay after the release) side by side."""
    des, inr = res.design, res.inertia["rows"]
    lo = min(r["mass_kg"] for r in inr)
    f = pick(inr, controller="fixed LQIreset", mass_kg=lo)
    pf, pn = des["poles"]["fixed LQIreset"][0], des["poles"]["fixed LQIreset (no x5)"][0]

    def verdict(stable: bool, zeta: float) -> str:
        return "unstable" if not stable else "badly damped" if zeta < 0.1 else "well damped"

    z_nl = f["osc_zeta"]
    return [
        {"model": "linear design model, gains as simulated (x5 blend)", "mass_kg": pf["m"],
         "spectral_radius": pf["radius"], "zeta": pf["zeta_min"], "f_hz": pf["f_zeta_min_hz"],
         "verdict": verdict(pf["radius"] < 1.0, pf["zeta_min"])},
        {"model": "linear design model, same LQI without the x5 blend", "mass_kg": pn["m"],
         "spectral_radius": pn["radius"], "zeta": pn["zeta_min"], "f_hz": pn["f_zeta_min_hz"],
         "verdict": verdict(pn["radius"] < 1.0, pn["zeta_min"])},
        {"model": "non-linear plant (decay after the release)", "mass_kg": lo, "spectral_radius": math.nan,
         "zeta": z_nl, "f_hz": f["osc_hz"],
         "verdict": "no free decay seen" if not math.isfinite(z_nl) else verdict(z_nl > 0.0, z_nl)},
    ]


def l90_comparison(res: Any) -> list[dict[str, Any]]:
    """Per mass: the open-loop L90's residual swing after the release (RMS angular velocity from 1 s after it, the
    quantity of the source's Fig. 7.8) and its rise time against the gain-scheduled LQIreset's and the LPV's
    (the source's comparison is an experiment with the estimated mass; here simulated at known masses)."""
    inr = res.inertia["rows"]
    out = []
    for m in sorted({r["mass_kg"] for r in inr}):
        ol = pick(inr, controller=L90, mass_kg=m)
        row: dict[str, Any] = {"mass_kg": m, "L90 residual_deg_s": ol["residual_deg_s"], "L90 rise_s": ol["rise_s"]}
        for k in ("GS LQIreset", "LPV"):
            c = pick(inr, controller=k, mass_kg=m)
            row[f"{k} residual_deg_s"] = c["residual_deg_s"]
            row[f"{k} residual / L90"] = c["residual_deg_s"] / ol["residual_deg_s"]
            row[f"{k} rise / L90"] = c["rise_s"] / ol["rise_s"]
        out.append(row)
    return out


def findings(res: Any) -> list[dict[str, Any]]:
    """The source's results (SPEC §7) as inequalities on the computed numbers, one :func:`finding` row each."""
    out: list[dict[str, Any]] = []

    def add(claim: str, source: str, quantity: str, value: str, criterion: str, holds: Any, reason: str = ""):
        out.append(finding(claim, f"{SRC}, {source}", quantity, value, criterion, holds,
                           reason if not bool(holds) else ""))

    fx, inr, des = res.fixed["rows"], res.inertia["rows"], res.design
    lq, lqp = pick(fx, controller="LQ"), pick(fx, controller="LQpmin")
    ok = lq["cavitation_s"] > 0.0 and lqp["cavitation_s"] == 0.0 and lqp["p_min_bar"] > 1.0
    add("LQpmin avoids the cavitation of plain LQ (design mass, same step)", "§7.1, Fig. 7.2",
        "min pressure [bar], cavitation time [s]",
        f"LQ {lq['p_min_bar']:.3g} bar / {lq['cavitation_s']:.3g} s; LQpmin {lqp['p_min_bar']:.3g} bar / "
        f"{lqp['cavitation_s']:.3g} s", "LQ cavitates (> 0 s) and LQpmin stays above 1 bar", ok,
        "the pressures do not separate the two designs on this run")
    masses = sorted({r["mass_kg"] for r in inr})
    lo, hi, md = masses[0], masses[-1], des["m_design"]
    f, g = pick(inr, controller="fixed LQIreset", mass_kg=lo), pick(inr, controller="GS LQIreset", mass_kg=lo)
    ratio = f["osc_first_bar"] / g["osc_first_bar"]
    add("fixed LQIreset is badly damped at minimum inertia (lever released, non-linear plant)", "§7.4, Fig. 7.7",
        "load-pressure oscillation 0.5–1 s after release, fixed / GS; damping ratio estimated from the decay",
        f"{f['osc_first_bar']:.3g} / {g['osc_first_bar']:.3g} bar = {ratio:.3g}x; ζ_est {f['osc_zeta']:.3g} at "
        f"{f['osc_hz']:.3g} Hz", "ratio > 10 and ζ_est < 0.1", ratio > 10.0 and f["osc_zeta"] < 0.1,
        "the fixed gain's ringing is not distinctly worse than the scheduled gain's here")
    lin, nolin_x5, nl = fixed_lqireset_verdicts(res)
    add("fixed LQIreset becomes unstable at minimum inertia — linear design model, gains as simulated",
        "§7.4, Fig. 7.7", "closed-loop spectral radius, least damping ratio at the minimum mass",
        f"radius {lin['spectral_radius']:.4g}, ζ {lin['zeta']:.3g} at {lin['f_hz']:.3g} Hz ({lin['verdict']}); "
        f"the same LQI without the x5 blend: radius {nolin_x5['spectral_radius']:.4g} ({nolin_x5['verdict']})",
        "radius > 1", lin["spectral_radius"] > 1.0,
        f"stable but {lin['verdict']} with the x5 blend; only the design without x5 is unstable")
    add("fixed LQIreset becomes unstable at minimum inertia — non-linear plant", "§7.4, Fig. 7.7",
        "damping ratio of the load-pressure decay after the release at the minimum mass",
        f"ζ_est {nl['zeta']:.3g} at {nl['f_hz']:.3g} Hz ({nl['verdict']})", "ζ_est < 0 (a growing oscillation)",
        math.isfinite(nl["zeta"]) and nl["zeta"] < 0.0,
        f"the oscillation decays (ζ ≈ {nl['zeta']:.2g}): {nl['verdict']}, not unstable")
    lp, lr = des["lpv"], des["lpv_ref"]
    lpv = {m: pick(inr, controller="LPV", mass_kg=m) for m in masses}
    ref = {m: pick(inr, controller=LPV_REF, mass_kg=m) for m in masses}
    gs = {m: pick(inr, controller="GS LQIreset", mass_kg=m) for m in masses}
    fixed = {m: pick(inr, controller="fixed LQIreset", mass_kg=m) for m in masses}
    add("LPV is stable over the whole range", "§7.4, Fig. 7.7", "smallest vertex-LMI eigenvalue; worst spectral "
        "radius (affine grid, exact grid; LPV with x5: both designs and their blends); settling time at each "
        "simulated mass (LPV with x5 / LPV without)",
        f"with x5: {min(lp['lmi_min_eig']):.3g}; {lp['affine_grid_worst_radius']:.5f}, "
        f"{lp['exact_grid_worst_radius']:.5f}; without: {min(lr['lmi_min_eig']):.3g}; "
        f"{lr['affine_grid_worst_radius']:.5f}, {lr['exact_grid_worst_radius']:.5f}; settling "
        + ", ".join(f"{lpv[m]['settling_s']:.3g} / {ref[m]['settling_s']:.3g} s" for m in masses),
        "LMI eig > 0, radii < 1, every settling time finite (both LPV designs)",
        all(min(x["lmi_min_eig"]) > 0 and x["exact_grid_worst_radius"] < 1.0 and x["affine_grid_worst_radius"] < 1.0
            for x in (lp, lr))
        and all(math.isfinite(x[m]["settling_s"]) for m in masses for x in (lpv, ref)),
        "a certificate or a grid check fails, or a step does not settle")
    sx = [lpv[m]["settling_s"] / gs[m]["settling_s"] for m in masses]
    sr = [ref[m]["settling_s"] / gs[m]["settling_s"] for m in masses]
    at = " at " + ", ".join(f"{m:.3g}" for m in masses) + " kg"
    add("LPV is stable but slightly slower than the gain-scheduled LQIreset — the study's LPV (with x5)",
        "§7.4, Fig. 7.7; §7.5", "settling time LPV / GS" + at, ", ".join(f"{x:.3g}" for x in sx),
        "every ratio > 1.1 (slower), none above 3 (slightly)", min(sx) > 1.1 and max(sx) < 3.0,
        f"the study's LPV settles as fast as the GS LQIreset (ratios {min(sx):.2f}–{max(sx):.2f})")
    add("LPV is slower than the gain-scheduled LQIreset — the stabilising-only LPV without x5 (a reference design, "
        "the source's LMI construction)", "§7.4, Fig. 7.7", "settling time LPV (no x5) / GS" + at,
        ", ".join(f"{x:.3g}" for x in sr), "every ratio > 1.1", min(sr) > 1.1,
        "the reference LPV is not slower at every mass")
    gr = max(p["radius"] for p in des["poles"]["GS LQIreset"])
    add("the gain-scheduled LQIreset is stable and fast over the range", "§7.4, Fig. 7.7",
        "worst design-model spectral radius; settling time / acceleration limit t90 at each mass",
        f"{gr:.4f}; " + ", ".join(f"{gs[m]['settling_s'] / gs[m]['t90_limit_s']:.3g}" for m in masses),
        "radius < 1 and every settling time finite", gr < 1.0 and all(math.isfinite(gs[m]["settling_s"])
                                                                       for m in masses),
        "unstable somewhere on the design grid, or a step does not settle")
    cmp = l90_comparison(res)
    osc = [max(r["GS LQIreset residual / L90"], r["LPV residual / L90"]) for r in cmp]
    rise = [max(r["GS LQIreset rise / L90"], r["LPV rise / L90"]) for r in cmp]
    add("the controllers damp the swing much better than the original open-loop system L90", "§7.4, Fig. 7.8",
        "residual swing after the release (RMS angular velocity from 1 s after it), worse of GS / LPV over L90,"
        + at, ", ".join(f"{x:.3g}" for x in osc) + " (L90 " + ", ".join(f"{r['L90 residual_deg_s']:.3g}"
                                                                    for r in cmp) + " deg/s)",
        "every ratio < 1/3", max(osc) < 1 / 3, "a controller leaves at least a third of the open loop's swing")
    add("the response to the driver is not affected (against L90)", "§7.4, Fig. 7.8; §7.5",
        "rise time 10–90 %, slower of GS / LPV over L90," + at, ", ".join(f"{x:.3g}" for x in rise)
        + " (L90 " + ", ".join(f"{r['L90 rise_s']:.3g}" for r in cmp) + " s)", "every ratio < 1.5",
        max(rise) < 1.5, "a controller rises over 1.5x slower than the open loop at some mass")
    add("the LPV with the lowest-pressure state x5 does not cavitate over the range (implementation result, "
        "not a claim of the source)", "§4.1 (the x5 state), Fig. 7.7", "min pressure [bar] and cavitation "
        "time [s] at each mass, LPV with x5",
        "; ".join(f"{m:.3g} kg: {lpv[m]['p_min_bar']:.3g} bar, {lpv[m]['cavitation_s']:.3g} s" for m in masses),
        "every min pressure > 1 bar, no cavitation",
        all(lpv[m]["p_min_bar"] > 1.0 and lpv[m]["cavitation_s"] == 0.0 for m in masses),
        "the LPV with x5 cavitates at some mass")
    cav = [m for m in masses if ref[m]["cavitation_s"] > 0.0]
    add("caveat: the LPV without x5 (reference) cavitates", "§4.1 (the x5 state), Fig. 7.7 (implementation check)",
        "LPV (no x5) cavitation time [s] and min pressure [bar] at each mass",
        "; ".join(f"{m:.3g} kg: {ref[m]['cavitation_s']:.3g} s, {ref[m]['p_min_bar']:.3g} bar" for m in masses),
        "reported, not claimed: LPV (no x5) cavitates at " + (", ".join(f"{m:.3g}" for m in cav) or "no") + " kg",
        not cav, "nothing in the stabilising-only LMIs keeps the expanding chamber's pressure up")
    ring = lpv[lo]["osc_first_bar"] / gs[lo]["osc_first_bar"]
    add("caveat: the LPV with x5 is as fast as the GS LQIreset, and rings at minimum inertia after the release",
        "§7.4, Fig. 7.7 (implementation check)", "load-pressure oscillation 0.5–1 s after release at the minimum "
        "mass, LPV with x5 / GS", f"{lpv[lo]['osc_first_bar']:.3g} / {gs[lo]['osc_first_bar']:.3g} bar = "
        f"{ring:.3g}x (ζ_est {lpv[lo]['osc_zeta']:.3g} at {lpv[lo]['osc_hz']:.3g} Hz)",
        "reported, not claimed: fine if the ratio < 3", ring < 3.0,
        "the x5 LPV's fast gains ring at the lightest mass")
    small = res.inertia.get("small_step_rows", [])
    big = fixed[hi]["settling_s"] / gs[hi]["settling_s"]
    txt = (f"{res.settings.step_deg_s:g} deg/s at {hi:.3g} kg: fixed {fixed[hi]['settling_s']:.3g} s, GS "
           f"{gs[hi]['settling_s']:.3g} s (ratio {big:.3g}), acceleration limit t90 {gs[hi]['t90_limit_s']:.3g} s")
    ratios = []
    for m in [m for m in masses if m > md]:
        a = pick(small, controller="fixed LQIreset", mass_kg=m)
        b = pick(small, controller="GS LQIreset", mass_kg=m)
        ratios.append(a["settling_s"] / b["settling_s"])
        txt += (f"; {res.settings.small_step_deg_s:g} deg/s at {m:.3g} kg: fixed {a['settling_s']:.3g} s, GS "
                f"{b['settling_s']:.3g} s")
    add("fixed LQIreset is a bit slow above the design mass", "§7.4, Fig. 7.7",
        "settling time fixed / GS above the design mass", txt,
        "small step: every ratio > 1 (the large step is limited by the supply pressure for both)",
        bool(ratios) and min(ratios) > 1.0, "the fixed gain settles as fast as the scheduled one above the design")
    if res.mass.get("rows"):
        ekf = pick(res.mass["rows"], estimator="EKF (mass state)")
        rls = pick(res.mass["rows"], estimator="RLS (variable forgetting)")
        add("the EKF mass estimate converges and stays bounded where RLS drifts (poorly excited stretch)",
            "§7.3, Fig. 7.6", "mass error RMS while operated / max in the quiet stretch (EKF); quiet RMS RLS / EKF",
            f"EKF {ekf['rms_active_pct']:.3g} % / {ekf['max_abs_quiet_pct']:.3g} %; RLS {rls['rms_quiet_pct']:.3g} % "
            f"vs EKF {ekf['rms_quiet_pct']:.3g} %", "EKF < 20 % and < 20 %; RLS > 3x EKF",
            ekf["rms_active_pct"] < 20.0 and ekf["max_abs_quiet_pct"] < 20.0
            and rls["rms_quiet_pct"] > 3.0 * ekf["rms_quiet_pct"], "the estimators do not separate on this run")
    return out

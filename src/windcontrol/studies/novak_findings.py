"""The Novak study's findings table: each claim of Novak et al. (1995) that the study tests, judged on the
study's own numbers (`windcontrol.studies.findings`), including the ones that do not hold or were not
attempted."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from windcontrol.studies.findings import NOT_ATTEMPTED, finding

__all__ = ["novak_findings", "loss_at", "margins_study", "margins_findings"]

SRC = "Novak 1995"


def loss_at(rows: list[dict[str, Any]], kind: str, torque_std: float) -> float:
    """Power loss [%] of a controller family at a torque std [-], log–log interpolated along its curve
    (NaN outside the curve)."""
    pts = sorted((r["torque_std"], r["power_loss_pct"]) for r in rows if r["controller"] == kind
                 and r["torque_std"] > 0 and r["power_loss_pct"] > 0)
    if len(pts) < 2:
        return float("nan")
    t = np.log([p[0] for p in pts])
    loss = np.log([p[1] for p in pts])
    x = math.log(torque_std)
    if not t[0] <= x <= t[-1]:
        return float("nan")
    return float(np.exp(np.interp(x, t, loss)))


def _linear(res: Any) -> list[dict[str, Any]]:
    a_max = max(r["alpha"] for r in res.linear)
    lp = next(r for r in res.linear if r["controller"] == "LP" and r["alpha"] == a_max)
    l_h, l_q = (loss_at(res.linear, k, lp["torque_std"]) for k in ("HPLP", "LQG"))
    ok = all(math.isfinite(v) and v < 0.9 * lp["power_loss_pct"] for v in (l_h, l_q))
    lq_bound = all(next(r for r in res.linear if r["controller"] == "LQ" and r["alpha"] == a)["J"]
                   <= next(r for r in res.linear if r["controller"] == "LQG" and r["alpha"] == a)["J"] * (1 + 1e-9)
                   for a in {r["alpha"] for r in res.linear})
    return [
        finding("HPLP and LQG reach a lower power loss than LP at the same torque variation (high penalty)",
                f"{SRC}, Fig. 12", "power loss at LP's torque std, highest α [%]",
                f"LP {lp['power_loss_pct']:.3g}, HPLP {l_h:.3g}, LQG {l_q:.3g}", "HPLP, LQG < 0.9 × LP", ok,
                "" if ok else "the interpolated losses do not undercut LP by 10 %"),
        finding("The ideal noise-free LQ bounds LQG at every penalty", f"{SRC}, Fig. 12", "criterion J [-]",
                "LQ ≤ LQG at all α" if lq_bound else "LQ > LQG somewhere", "J_LQ ≤ J_LQG", lq_bound,
                "" if lq_bound else "the LQ criterion exceeds the LQG one"),
    ]


def _nonlinear(res: Any) -> list[dict[str, Any]]:
    rows = res.nonlinear
    lo = max(min(r["torque_std"] for r in rows if r["controller"] == k) for k in ("TS", "TQ", "LQG"))
    hi = min(max(r["torque_std"] for r in rows if r["controller"] == k) for k in ("TS", "TQ", "LQG"))
    out = []
    if lo < hi:
        t_mid = math.sqrt(lo * hi)
        losses = [loss_at(rows, k, t_mid) for k in ("TS", "TQ", "LQG")]
        ratio = max(losses) / min(losses)
        out.append(finding("TS, TQ and LQG perform alike on the non-linear plant", f"{SRC}, Fig. 15",
                           f"power loss at torque std {t_mid:.3g} [%]",
                           ", ".join(f"{k} {v:.3g}" for k, v in zip(("TS", "TQ", "LQG"), losses, strict=True)),
                           "max/min < 1.5", ratio < 1.5, "" if ratio < 1.5 else f"ratio {ratio:.2f}"))
    else:
        out.append(finding("TS, TQ and LQG perform alike on the non-linear plant", f"{SRC}, Fig. 15",
                           "power loss at a common torque std [%]", "curves do not overlap", "max/min < 1.5",
                           False, "the three torque-std ranges do not overlap at these penalties"))
    w2 = [r for r in rows if r["controller"] == "omega2"]
    best_w2 = min(r["power_loss_pct"] for r in w2)
    best_other = min(r["power_loss_pct"] for r in rows if r["controller"] in ("LQG", "TQ"))
    ok = best_other < 0.5 * best_w2
    out.append(finding("ω² control is competitive only at a low penalty on power loss", f"{SRC}, Fig. 15",
                       "lowest power loss [%]", f"ω² {best_w2:.3g}, best of LQG/TQ {best_other:.3g}",
                       "LQG/TQ < 0.5 × ω²", ok, "" if ok else "ω² is not clearly beaten at high penalty"))
    out.append(finding("LQ (full state, wind known) on the non-linear plant", f"{SRC}, Fig. 15", "power loss vs "
                       "torque std", "not run", "on the LQ curve of Fig. 12", NOT_ATTEMPTED,
                       "no full-state (wind-measuring) torque controller for the non-linear simulator yet; LQ is "
                       "evaluated on the linear model only (Fig. 12)"))
    return out


def _step(res: Any) -> list[dict[str, Any]]:
    st = res.step
    ok = st["LQG"]["dip"] < -0.01 and st["HPLP"]["dip"] < -0.01 and st["LP"]["dip"] >= -1e-9
    total = 1.0 + st["LQG"]["dip"]  # total generator torque at the dip in units of Q0 (Q = Q0 (1 + ū))
    motoring = total < 0
    return [
        finding("After a wind increase LQG and HPLP first reduce the generator torque; LP does not",
                f"{SRC}, Fig. 13", "initial torque dip ū_min [-]",
                f"LQG {st['LQG']['dip']:.3f}, HPLP {st['HPLP']['dip']:.3f}, LP {st['LP']['dip']:.3f}",
                "LQG, HPLP < −0.01; LP ≥ 0", ok, "" if ok else "the dip pattern differs"),
        finding("The LQG dip is so deep that the generator runs as a motor, about −1.5 Q0", f"{SRC}, Fig. 13",
                f"total generator torque at the dip [Q0] (wind step {st['step']:g} normalised)", f"{total:.2f} Q0",
                "< 0 (motoring); ≈ −1.5", motoring, "" if motoring else
                f"the dip leaves {total:.2f} Q0, the generator keeps generating at this step size"),
    ]


def _ident(res: Any) -> list[dict[str, Any]]:
    idr = res.identification
    eq = idr["novak_eq20"]
    dev = {k: eq["reproduced"][k] / eq["paper"][k] - 1 for k in eq["paper"]}
    ok20 = all(abs(v) < 0.05 for v in dev.values())
    out = [finding("Eq. 20 (indirect physical parameters) follows from the published transfer function",
                   f"{SRC}, eq. 20", "two_mass_from_tf of (5.39s²+5.46s+464)/(s³+1.91s²+281s+98.9) vs eq. 20 [%]",
                   ", ".join(f"{k} {100 * v:+.1f}" for k, v in dev.items()), "each within 5 %", ok20,
                   "" if ok20 else "a parameter differs by more than 5 % (rounding of the published TF)")]
    wn_err = idr["resonance_identified"] / idr["resonance_true"] - 1
    out.append(finding("The closed-loop experiment identifies the drive-train resonance", f"{SRC}, Figs. 7–8",
                       "resonance identified vs simulated plant [rad/s]",
                       f"{idr['resonance_identified']:.3f} vs {idr['resonance_true']:.3f} ({100 * wn_err:+.2f} %)",
                       "within 2 %", abs(wn_err) < 0.02, "" if abs(wn_err) < 0.02 else "off by more than 2 %"))
    g, i = idr.get("grey_box_rows", []), idr.get("indirect_rows", [])
    if g and i:
        gd, idd = ({r["parameter"]: r["estimate"] for r in rows} for rows in (g, i))
        diffs = {k: gd[k] / idd[k] - 1 for k in ("J_t", "J_g", "K_s")}
        ok = all(abs(v) < 0.10 for v in diffs.values())
        out.append(finding("The direct (eq. 21) and indirect (eq. 20) estimates are in good accordance",
                           f"{SRC}, eqs. 20–21", "grey box vs indirect (BJ) [%]",
                           ", ".join(f"{k} {100 * v:+.1f}" for k, v in diffs.items()), "J_t, J_g, K_s within 10 %",
                           ok, "" if ok else "the two methods differ by more than 10 %"))
        inside = all(r.get("truth_inside_ci95", False) for r in g if r["parameter"] in ("J_t", "J_g", "K_s"))
        out.append(finding("The direct method gives the physical parameters with ±σ", f"{SRC}, eq. 21",
                           "grey box J_t, J_g, K_s: truth inside the 95 % interval",
                           ", ".join(f"{r['parameter']} {r['estimate']:.4g}±{r['std']:.2g}" for r in g[:3]),
                           "truth inside every interval", inside,
                           "" if inside else "a simulated truth lies outside its 95 % interval"))
    gc = idr["gamma_recheck"]
    gg = next((r for r in g if r["parameter"] == "gamma"), None)
    if gg is not None:
        rel = gg["std"] / abs(gg["estimate"])
        limited = rel > 0.25 or bool(gg["flag"])
        out.append(finding("The aerodynamic damping γ from the identification is of limited use", f"{SRC}, "
                           "Identification section", "grey-box γ relative std [-] (and with a 4× slower PRBS)",
                           f"{rel:.2f}" + (f" ({gc['rel_std']:.2f})" if "rel_std" in gc else ""),
                           "relative std > 0.25 or flagged", limited,
                           "" if limited else "γ is determined to better than 25 % in this simulated experiment"))
    ap = _apriori_resonance(res)
    err = ap / idr["resonance_identified"] - 1
    out.append(finding("The a-priori model's resonance is wrong; identification corrects it", f"{SRC}, Table/eqs. "
                       "19–20", "a-priori vs identified (BJ) resonance [rad/s]",
                       f"{ap:.2f} vs {idr['resonance_identified']:.2f} ({100 * err:+.0f} %)",
                       "differs by more than 10 %", abs(err) > 0.10, "" if abs(err) > 0.10 else
                       "a-priori already within 10 %"))
    return out


def _apriori_resonance(res: Any) -> float:
    from windcontrol.models.turbine import load_turbine

    p = load_turbine("nwp400", variant="a-priori").params
    return math.sqrt(p.K_s * (p.J_t + p.J_g) / (p.J_t * p.J_g))


def novak_findings(res: Any) -> list[dict[str, Any]]:
    """Every source claim the study tests, with its number and verdict."""
    c = res.coupling
    rows = _ident(res) + [
        finding("A converter with generator-speed feedback k = μ has the poles of an induction generator of slip "
                "stiffness μ", f"{SRC}, Fig. 5", "largest pole difference [rad/s]",
                f"{c['speed_feedback_pole_error']:.2e}", "< 1e-9", c["speed_feedback_pole_error"] < 1e-9,
                "" if c["speed_feedback_pole_error"] < 1e-9 else "poles differ"),
    ] + _linear(res) + _step(res) + _nonlinear(res)
    r = res.runaway
    ok = r["without limit"]["omega_r_end"] < 0.2 * r["omega0"] and r["with limit"]["omega_r_min"] > 0.95 * \
        r["omega_min_limit"]
    rows.append(finding("A too-low power-loss penalty stalls the rotor in a lull; the lower speed limit prevents it",
                        f"{SRC}, Fig. 14", "rotor speed at the end without / minimum with the limit [rad/s]",
                        f"{r['without limit']['omega_r_end']:.2f} / {r['with limit']['omega_r_min']:.2f}",
                        "< 0.2 ω0 without; > 0.95 ω_min with", ok, "" if ok else "the run-away pattern differs"))
    rows.append(finding("TS with its filter placed inside the tracking loop (the filter-placement result)",
                        f"{SRC}, TS discussion", "TS power loss / torque std with the filter inside vs outside",
                        "not computed", "—", NOT_ATTEMPTED, "only the outside placement is simulated yet"))
    return rows


def margins_study(model: Any, alpha: float, ltr_q2: tuple[float, ...] = (1e-2, 1.0, 1e2)) -> dict[str, Any]:
    """Stability margins at the plant input (loop broken at Q̄E) of LQ (state feedback), LQG and LQG with loop
    transfer recovery (process noise + q² B Bᵀ in the Kalman design) at penalty ``alpha`` [-]: gain margin
    [-], phase margin [deg] and the stability margin (smallest distance of the loop gain to −1) [-]."""
    import control

    from windcontrol.studies import novak_model as nm

    A, B, C = model.A, model.B, model.C
    Lg = nm.lq_gain(model, alpha)

    def margins(sys) -> dict[str, float]:
        gm, pm, sm, _, wgc, _ = control.stability_margins(sys)
        return {"gain_margin": float(gm), "phase_margin_deg": float(pm), "stability_margin": float(sm),
                "crossover_rad_s": float(wgc)}

    out = {"alpha": alpha, "LQ": margins(control.ss(A, B, Lg, 0))}
    for q2 in (0.0, *ltr_q2):
        c = nm.lqg_controller(model, alpha, ltr_q2=q2)
        ctrl = control.ss(c.Ac, c.Bc, -c.Cc, 0)  # ū = Cc x_c is positive feedback: loop gain −C(s)P(s)
        out["LQG" if q2 == 0 else f"LQG+LTR q²={q2:g}"] = margins(control.series(control.ss(A, B, C, 0), ctrl))
    return out


def margins_findings(m: dict[str, Any]) -> list[dict[str, Any]]:
    """LQ's guaranteed margins, LQG's loss of them and the LTR recovery as findings rows."""
    lq, lqg = m["LQ"], m["LQG"]
    ltr = [v for k, v in m.items() if k.startswith("LQG+LTR")]
    lq_ok = lq["phase_margin_deg"] >= 60 - 1e-6
    worse = lqg["stability_margin"] < lq["stability_margin"]
    rec = bool(ltr) and ltr[-1]["stability_margin"] > lqg["stability_margin"]
    fmt = lambda v: f"PM {v['phase_margin_deg']:.0f}°, s.m. {v['stability_margin']:.2f}"  # noqa: E731
    return [
        finding("LQ state feedback has the guaranteed margins (phase margin ≥ 60°)", f"{SRC}, LQG/LTR discussion",
                f"LQ loop at the plant input, α = {m['alpha']:g}", fmt(lq), "phase margin ≥ 60°", lq_ok,
                "" if lq_ok else "phase margin below 60°"),
        finding("LQG loses LQ's robustness; loop transfer recovery brings it back", f"{SRC}, LQG/LTR discussion",
                "stability margin min|1 + L(jω)| [-]",
                f"LQ {lq['stability_margin']:.2f}, LQG {lqg['stability_margin']:.2f}, LTR "
                + ", ".join(f"{v['stability_margin']:.2f}" for v in ltr), "LQG < LQ and LTR (largest q²) > LQG",
                worse and rec, "" if worse and rec else
                ("LQG keeps LQ's margin here" if not worse else "LTR does not improve the margin")),
    ]

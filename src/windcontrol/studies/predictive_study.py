"""The predictive and cyclic-pitch study (issue 13, SPEC §4.3, Bottasso) end to end: PID, the reference LQR, NMPC
and RAPC on two consecutive extreme operating gusts (the source's case), RAPC vs the reference LQR and the tuned PID
on an iced and on the nominal rotor, and collective vs cyclic pitch (a) periodic, (b) sampled, (c) averaged
Riccati in steady sheared wind — with the source's claims as a findings table (``windcontrol study predictive``).

The PID is Bottasso's wind-scheduled PID optimised with the package's optimiser
(:func:`windcontrol.studies.predictive.optimised_pid`: differential evolution and gradient refinement on the
regulation criterion the comparison uses), on other turbulence records than the evaluation's.

The building blocks are :mod:`windcontrol.studies.predictive` and :func:`windcontrol.tuning.cyclic.compare_cyclic`;
this module runs them at one size, judges the claims on the numbers, and writes ``report.html`` (figures from
:mod:`windcontrol.plotting.predictive`), ``findings.csv``, the tables as CSV and ``results.json``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, require_positive
from windcontrol.studies.findings import finding

__all__ = ["PredictiveSettings", "PredictiveResult", "STAGES", "run", "findings"]

_log = logging.getLogger(__name__)
STAGES = ("PID tuning", "two consecutive EOGs", "RAPC, iced rotor", "RAPC, nominal rotor", "cyclic pitch",
          "report")
SRC = "Bottasso 2007, Part II"


@dataclass(frozen=True)
class PredictiveSettings:
    """Settings of the study (SI units except where the name says deg). Defaults are the full size.

    Attributes
    ----------
    seed : seed of the turbulent records (the PID is tuned on ``seed + 100``, ``seed + 101`` …) [-]
    turbine : shipped turbine name or TOML path
    eog_wind : hub wind of the two consecutive EOGs (class I B) [m/s];  eog_duration : [s] (gusts from 5 s and
        15.5 s);  pitch_rate_deg_s : the pitch-rate bound every EOG controller respects [deg/s] (tighter than the
        actuator's, so that it is active in the gust)
    rapc_wind : mean wind of the turbulent runs [m/s];  rapc_duration : [s];  cp_factor, ct_factor : the iced rotor
    pid_seeds : number of PID tuning records (of ``rapc_duration``) [-];  pid_de_popsize, pid_de_maxiter : sizes
        of the optimiser's differential evolution [-];  pid_local_maxiter : its gradient (L-BFGS-B) iterations [-]
    cyclic_wind : steady wind of the cyclic comparison [m/s];  cyclic_duration : [s]
    turbulent_duration : length of each turbulent record of the cyclic designs (evaluated from 20 s on) [s]
    turbulent_seeds : number of those records (Kaimal class C at ``cyclic_wind``, seeds ``seed`` … ) [-]
    """

    seed: int = 1
    turbine: str = "nrel5mw"
    eog_wind: float = 15.0
    eog_duration: float = 40.0
    pitch_rate_deg_s: float = 4.0
    rapc_wind: float = 16.0
    rapc_duration: float = 60.0
    cp_factor: float = 0.8
    ct_factor: float = 0.9
    pid_seeds: int = 2
    pid_de_popsize: int = 5
    pid_de_maxiter: int = 6
    pid_local_maxiter: int = 15
    cyclic_wind: float = 16.0
    cyclic_duration: float = 40.0
    turbulent_duration: float = 200.0
    turbulent_seeds: int = 4

    def __post_init__(self) -> None:
        require_positive(self, ("eog_wind", "eog_duration", "pitch_rate_deg_s", "rapc_wind", "rapc_duration",
                                "cp_factor", "ct_factor", "cyclic_wind", "cyclic_duration", "turbulent_duration"),
                         "settings.")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"settings.seed: expected a non-negative integer, found {self.seed!r}")
        for name in ("pid_seeds", "turbulent_seeds", "pid_de_popsize", "pid_de_maxiter", "pid_local_maxiter"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(f"settings.{name}: expected an integer >= 1, found {v!r}")
        if self.eog_duration < 27.0:  # the gusts start at 5 s and 15.5 s and last 10.5 s each
            raise ConfigError(f"settings.eog_duration: expected at least 27 s (gusts from 5 s to 26 s), found "
                              f"{self.eog_duration} s")
        if self.cyclic_duration < 12.0:  # metrics over the second half: at least ~1 revolution (5 s at 12 rpm)
            raise ConfigError(f"settings.cyclic_duration: expected at least 12 s, found {self.cyclic_duration} s")
        if self.turbulent_duration < 40.0:  # evaluated from 20 s on
            raise ConfigError(f"settings.turbulent_duration: expected at least 40 s (evaluated from 20 s on), found "
                              f"{self.turbulent_duration} s")
        if self.rapc_duration < 10.0:
            raise ConfigError(f"settings.rapc_duration: expected at least 10 s, found {self.rapc_duration} s")

    @classmethod
    def quick(cls, seed: int = 1) -> PredictiveSettings:
        """Reduced size for tests: shorter runs, a smaller PID optimisation on one record."""
        return cls(seed=seed, eog_duration=30.0, rapc_duration=30.0, pid_seeds=1, pid_de_popsize=3,
                   pid_de_maxiter=3, pid_local_maxiter=5, cyclic_duration=20.0, turbulent_duration=100.0,
                   turbulent_seeds=2)


@dataclass
class PredictiveResult:
    """Numbers of every stage (plain dicts; time series in ``traces``, not in ``results.json``)."""

    settings: PredictiveSettings
    eog: dict[str, Any] = field(default_factory=dict)
    pid: dict[str, Any] = field(default_factory=dict)
    rapc: dict[str, dict[str, Any]] = field(default_factory=dict)
    cyclic: dict[str, Any] = field(default_factory=dict)
    findings: list[dict[str, Any]] = field(default_factory=list)
    traces: dict[str, Any] = field(default_factory=dict, repr=False)
    report_path: Path | None = None

    def to_json(self) -> dict[str, Any]:
        return {"settings": asdict(self.settings), "eog": self.eog, "pid": self.pid, "rapc": self.rapc,
                "cyclic": self.cyclic, "findings": self.findings}


def _eog(turbine: Any, s: PredictiveSettings, pid: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    from windcontrol.control import mpc
    from windcontrol.studies import predictive as pr

    b = mpc.InputBounds.for_turbine(turbine)
    b = mpc.InputBounds(b.lower, b.upper, (b.rate[0], math.radians(s.pitch_rate_deg_s)))
    out = pr.double_eog_comparison(turbine, pid, v_hub=s.eog_wind, duration=s.eog_duration, bounds=b)
    ctrl = out["controller"]
    m = round(ctrl.dt / 0.01)
    lo, hi, rate = (np.asarray(a) for a in (b.lower, b.upper, b.rate))
    viol = {}
    for k in ("nmpc", "lqr"):
        r = out[k]
        u = np.stack([r["torque_gen_cmd"][::m], r["pitch_cmd"][::m]], axis=1)  # one sample per controller step
        du = np.abs(np.diff(u, axis=0))
        viol[k] = {"bound_violation": float(max(np.max(lo - u), np.max(u - hi), 0.0) / np.max(hi - lo)),
                   "rate_violation": float(max(np.max(du / (rate * ctrl.dt)) - 1.0, 0.0)),
                   "rate_use": float(np.max(du[:, 1]) / (rate[1] * ctrl.dt))}
    nums = {f"cost_{k}": out["cost"][k] for k in ("pid", "lqr", "nmpc", "rapc")}
    nums.update({"regulation": out["regulation"], "checks": viol, "pitch_rate_bound_deg_s": s.pitch_rate_deg_s,
                 "case": "two consecutive EOGs (class I B), gusts from 5 s and 15.5 s"})
    return nums, {k: out[k] for k in ("pid", "lqr", "nmpc", "rapc")} | {"rate": float(rate[1])}


def _rapc(turbine: Any, s: PredictiveSettings, pid: Any, off_design: Any) -> tuple[dict, dict]:
    from windcontrol.studies import predictive as pr

    out = pr.rapc_comparison(turbine, off_design=off_design, v_mean=s.rapc_wind, duration=s.rapc_duration,
                             seed=s.seed, pid_controller=pid)
    ea, er = np.asarray(out["pred_err_aug"]), np.asarray(out["pred_err_ref"])
    late = slice(len(ea) // 2, None)
    nums = {"err_rapc": out["err_rapc"], "err_lqr": out["err_lqr"], "err_pid": out["err_pid"],
            "pred_ratio_first": float(ea[1] / er[1]), "pred_ratio_late": float(ea[late].mean() / er[late].mean())}
    tr = {k: out[k] for k in ("rapc", "lqr", "pid", "pred_err_aug", "pred_err_ref")}
    return nums, dict(tr, omega_rated=turbine.operation.rated_rotor_speed)


def _cyclic(turbine: Any, s: PredictiveSettings) -> tuple[dict[str, Any], dict[str, Any]]:
    from windcontrol.control import ipc
    from windcontrol.models.rotor import ipc_plant
    from windcontrol.tuning import cyclic

    plant = ipc_plant(turbine)
    out = cyclic.compare_cyclic(turbine, s.cyclic_wind, duration=s.cyclic_duration, plant=plant)
    m = out["metrics"]
    rows = []
    for k in ("collective", "periodic", "sampled", "averaged"):
        v, o = m[k], m[k]["orbit"]
        rows.append({"design": k, "1P p2p run [MN m]": v["p2p_1p"] / 1e6, "p2p run [MN m]": v["p2p"] / 1e6,
                     "pitch duty run [deg/s]": math.degrees(v["pitch_duty"]),
                     "1P p2p orbit [MN m]": o["p2p_1p"] / 1e6, "orbit cost [1/s]": o["cost"],
                     "1P p2p at equal duty vs (a) [%]": 100 * v.get("excess_1p_at_equal_duty", 0.0),
                     "feed-forward iterations": out["designs"][k].ff_iterations})
    seeds = tuple(s.seed + k for k in range(s.turbulent_seeds))
    variants = {"feedback only": {k: getattr(ipc, f"{k}_lqr")(plant, turbine, s.cyclic_wind, feedforward="none")
                                  for k in ("collective", "periodic", "sampled", "averaged")},
                "closed-loop feed-forward": out["designs"]}
    turb = []
    for variant, designs in variants.items():
        tm = cyclic.turbulent_loads(designs, plant, turbine, duration=s.turbulent_duration, seeds=seeds)["metrics"]
        a = tm["periodic"]
        for k, v in tm.items():
            row = {"variant": variant, "design": k, "RMS M [MN m]": float(v["rms_moment"].mean()) / 1e6,
                   "DEL10 M [MN m]": float(v["del_moment"].mean()) / 1e6,
                   "pitch duty [deg/s]": math.degrees(float(v["pitch_duty"].mean())),
                   "cost [1/s]": float(v["cost"].mean())}
            for q, name in (("rms_moment", "RMS"), ("del_moment", "DEL10"), ("cost", "cost")):
                row[f"{name} vs (a) [%]"] = 100 * (float(v[q].mean()) / float(a[q].mean()) - 1)
            row["records with RMS above (a)"] = int(np.sum(v["rms_moment"] > a["rms_moment"]))
            turb.append(row)
    nums = {"rows": rows, "shear_true": list(out["shear_true"]), "shear_estimate": list(out["shear_estimate"]),
            "trade_off": [{"pitch_duty_deg_s": math.degrees(t["pitch_duty"]), "p2p_1p_MNm": t["p2p_1p"] / 1e6,
                           "cost": t["cost"]} for t in out["trade_off"]],
            "turbulent": turb, "turbulent_seeds": list(seeds)}
    return nums, {"results": out["results"], "metrics": m, "trade_off": out["trade_off"],
                  "duration": s.cyclic_duration, "turbulent": turb}


def _row(rows: list[dict[str, Any]], design: str, variant: str | None = None) -> dict[str, Any]:
    return next(r for r in rows if r["design"] == design and (variant is None or r["variant"] == variant))


_S_EOG = "'Results': two consecutive EOG1-13 in nominal conditions; 'Observations'"
_S_ICE = "'Results': normalized total regulation error in 600 s turbulent wind, cold air & ice accretion"
_S_OBS = "'Results': 'Observations' (nominal conditions, collective pitch)"
_S_CYC = "'Cyclic Pitch Control' (periodic, sampled and averaged Riccati gains)"


def findings(res: PredictiveResult) -> list[dict[str, Any]]:
    """The source's claims (Bottasso, SPEC §4.3) judged on the study's numbers: one :func:`~windcontrol.studies.
    findings.finding` row each (claim, source, quantity, value, criterion, holds, reason)."""
    e, ri, rn, cy = res.eog, res.rapc["iced"], res.rapc["nominal"], res.cyclic
    ch = e["checks"]["nmpc"]
    a, b, c, col = (_row(cy["rows"], k) for k in ("periodic", "sampled", "averaged", "collective"))
    (vs, vc), (es, ec) = cy["shear_true"], cy["shear_estimate"]
    tf = {k: _row(cy["turbulent"], k, "feedback only") for k in ("periodic", "sampled", "averaged", "collective")}
    tc = {k: _row(cy["turbulent"], k, "closed-loop feed-forward") for k in ("periodic", "sampled", "averaged")}
    n_rec = len(cy["turbulent_seeds"])
    a_rms = tf["periodic"]["RMS M [MN m]"]
    ct = {k: e[f"cost_{k}"]["total"] for k in ("pid", "lqr", "nmpc", "rapc")}
    eog_txt = ", ".join(f"{k.upper()} {v:.4g}" for k, v in ct.items())
    best_n = min(rn["err_lqr"], rn["err_rapc"])
    best_i = min(ri["err_lqr"], ri["err_rapc"])
    rows = [
        ("NMPC respects input and rate bounds in every step", "'Control Laws: NonLinear Adaptive Ctrl.' "
         "(predictive control can handle constraints)", "largest bound and rate excess of the NMPC's commands, two "
         "consecutive EOGs", f"bound excess {ch['bound_violation']:.2g}, rate excess {ch['rate_violation']:.2g}; "
         f"rate bound used to {100 * ch['rate_use']:.0f} %", "both excesses 0 (1e-9)",
         ch["bound_violation"] <= 1e-9 and ch["rate_violation"] <= 1e-9, "the NMPC's commands leave its bounds"),
        ("Strong gusts: NMPC lowers the tracking cost against the LQR", _S_EOG,
         "tracking cost (LQR weights and trims) over two consecutive EOGs",
         f"{ct['nmpc']:.4g} vs {ct['lqr']:.4g} ({100 * (ct['nmpc'] / ct['lqr'] - 1):+.2f} %)", "NMPC < LQR",
         ct["nmpc"] < ct["lqr"], "the NMPC's prediction does not pay off on this gust"),
        ("Strong gusts: significant advantage of the model-based controllers (LQR, NMPC, RAPC) over the PID", _S_EOG,
         "tracking cost over two consecutive EOGs", eog_txt, "LQR, NMPC and RAPC each < PID",
         max(ct["lqr"], ct["nmpc"], ct["rapc"]) < ct["pid"],
         "the tuned PID's cost is not above every model-based controller's on the gusts"),
        ("Strong gusts: the non-linear and adaptive controllers (NMPC, RAPC) beat the reference LQR", _S_EOG,
         "tracking cost over two consecutive EOGs", eog_txt, "NMPC and RAPC each < LQR",
         max(ct["nmpc"], ct["rapc"]) < ct["lqr"], "RAPC (or NMPC) does not lower the LQR's cost on the gusts"),
        ("RAPC's model-prediction error falls (online learning), iced rotor", "'RAPC: Reduced Model Identification'",
         "one-step prediction error, augmented / reference model", f"{ri['pred_ratio_first']:.3f} at the start, "
         f"{ri['pred_ratio_late']:.3f} over the second half", "second half < 0.6 × start",
         ri["pred_ratio_late"] < 0.6 * ri["pred_ratio_first"], "the network does not learn the model error here"),
        ("RAPC beats the reference LQR off-design (iced rotor)", _S_ICE, "regulation error (second half)",
         f"RAPC {ri['err_rapc']:.3g} vs LQR {ri['err_lqr']:.3g}", "RAPC < LQR", ri["err_rapc"] < ri["err_lqr"],
         "the adaptive element does not correct the iced rotor's model error here"),
        ("RAPC beats a tuned PID off-design (iced rotor)", _S_ICE, "regulation error (second half)",
         f"RAPC {ri['err_rapc']:.3g} vs PID {ri['err_pid']:.3g}", "RAPC < PID", ri["err_rapc"] < ri["err_pid"],
         "the optimised PID regulates the iced rotor better"),
        ("Nominal rotor: the difference RAPC vs LQR is small", _S_OBS, "regulation error (second half)",
         f"RAPC {rn['err_rapc']:.3g} vs LQR {rn['err_lqr']:.3g} ({100 * (rn['err_rapc'] / rn['err_lqr'] - 1):+.1f} %)",
         "within 10 %", abs(rn["err_rapc"] / rn["err_lqr"] - 1) < 0.1, "RAPC and LQR differ by more than 10 %"),
        ("Nominal rotor: a well-tuned PID is hard to beat — neither LQR nor RAPC very significantly outperforms it",
         _S_OBS, "regulation error (second half), PID tuned on the same criterion (optimize_pid)",
         f"PID {rn['err_pid']:.3g}, LQR {rn['err_lqr']:.3g}, RAPC {rn['err_rapc']:.3g} (best model-based / PID "
         f"{best_n / rn['err_pid']:.3g})", "best of LQR, RAPC ≥ 0.5 × PID (not halved)", best_n >= 0.5 * rn["err_pid"],
         "the LQR (which also uses the generator torque for speed regulation) more than halves the PID's error"),
        ("Nominal rotor: the differences between PID, LQR and RAPC are less pronounced than off-design", _S_OBS,
         "PID / best model-based regulation error, nominal vs iced rotor",
         f"nominal {rn['err_pid'] / best_n:.3g}, iced {ri['err_pid'] / best_i:.3g}", "nominal ratio < iced ratio",
         rn["err_pid"] / best_n < ri["err_pid"] / best_i, "the PID's gap is not smaller on the nominal rotor"),
        ("Cyclic pitch: (a) and (b) near-identical", _S_CYC, "orbit cost [1/s]; 1P p2p root moment [MN m]",
         f"orbit cost {a['orbit cost [1/s]']:.5g} vs {b['orbit cost [1/s]']:.5g}; 1P p2p "
         f"{a['1P p2p run [MN m]']:.4g} vs {b['1P p2p run [MN m]']:.4g} MN m", "cost within 0.5 %, 1P within 3 %",
         abs(b["orbit cost [1/s]"] / a["orbit cost [1/s]"] - 1) < 5e-3
         and abs(b["1P p2p run [MN m]"] / a["1P p2p run [MN m]"] - 1) < 0.03, "(b) differs from (a) beyond the bound"),
        ("Cyclic pitch: (c) slightly worse — on the designs' criterion (load + pitch, non-linear orbit)", _S_CYC,
         "orbit cost [1/s]", f"(c) {c['orbit cost [1/s]']:.5g} vs (a) {a['orbit cost [1/s]']:.5g} "
         f"({100 * (c['orbit cost [1/s]'] / a['orbit cost [1/s]'] - 1):+.3f} %)", "(a) < (c) < 1.01 × (a)",
         a["orbit cost [1/s]"] < c["orbit cost [1/s]"] < 1.01 * a["orbit cost [1/s]"],
         "(c) is not slightly above (a) on the orbit cost"),
        ("Cyclic pitch: (c) slightly worse — 1P loads at equal pitch duty", _S_CYC,
         "1P p2p at (a)'s pitch duty vs (a), on (a)'s traced load/duty trade-off",
         f"(c) {c['1P p2p at equal duty vs (a) [%]']:+.2f} %, (b) {b['1P p2p at equal duty vs (a) [%]']:+.2f} %",
         "(c) above (a), by < 2 %", 0.0 < c["1P p2p at equal duty vs (a) [%]"] < 2.0,
         "(c) is not slightly above (a) at equal duty"),
        ("Cyclic pitch: (c) slightly worse — 1P loads at equal weights", _S_CYC, "1P p2p root moment [MN m], pitch "
         "duty [deg/s]", f"(c) {c['1P p2p run [MN m]']:.4g} vs (a) {a['1P p2p run [MN m]']:.4g} MN m at "
         f"{c['pitch duty run [deg/s]']:.4g} vs {a['pitch duty run [deg/s]']:.4g} deg/s", "(c) above (a)",
         c["1P p2p run [MN m]"] > a["1P p2p run [MN m]"], "(c) is not above (a) at equal weights"),
        ("Cyclic pitch: clear 1P reduction against collective, at more pitch duty", _S_CYC,
         "1P p2p root moment [MN m], pitch duty [deg/s]",
         f"1P p2p (a) {a['1P p2p run [MN m]']:.4g} vs collective {col['1P p2p run [MN m]']:.4g} MN m; duty "
         f"{a['pitch duty run [deg/s]']:.3g} vs {col['pitch duty run [deg/s]']:.3g} deg/s",
         "below 0.5×, duty above 1×", a["1P p2p run [MN m]"] < 0.5 * col["1P p2p run [MN m]"]
         and a["pitch duty run [deg/s]"] > col["pitch duty run [deg/s]"], "no clear 1P reduction here"),
        ("Cyclic pitch in turbulence: (a) and (b) alike, (c) slightly worse — the source's feedback-only designs, "
         "RMS root moment and criterion", _S_CYC, "RMS root moment and criterion vs (a), mean over the records",
         "RMS (b) " + f"{tf['sampled']['RMS vs (a) [%]']:+.3f} %, (c) "
         f"{tf['averaged']['RMS vs (a) [%]']:+.3f} %; criterion (b) {tf['sampled']['cost vs (a) [%]']:+.3f} %, (c) "
         f"{tf['averaged']['cost vs (a) [%]']:+.3f} % (mean of {n_rec} records); not judged: DEL10 (b) "
         f"{tf['sampled']['DEL10 vs (a) [%]']:+.3f} %, (c) {tf['averaged']['DEL10 vs (a) [%]']:+.3f} %",
         "(a) < (b) < (c) < 1.02 × (a) for the RMS and the criterion",
         all(0.0 < tf["sampled"][f"{q} vs (a) [%]"] < tf["averaged"][f"{q} vs (a) [%]"] < 2.0
             for q in ("RMS", "cost")), "the ordering (a) < (b) < (c) is not resolved on these records"),
        ("Cyclic pitch in turbulence, with the feed-forward: (c) slightly worse on the RMS root moment, (b) alike",
         _S_CYC, "RMS root moment vs (a)",
         f"(b) {tc['sampled']['RMS vs (a) [%]']:+.3f} %, (c) {tc['averaged']['RMS vs (a) [%]']:+.3f} % "
         f"((c) above (a) on {tc['averaged']['records with RMS above (a)']}/{n_rec} records); DEL10 (c) "
         f"{tc['averaged']['DEL10 vs (a) [%]']:+.3f} %", "(c) above (a) on every record, by < 2 %; |(b)| < ½ (c)",
         tc["averaged"]["records with RMS above (a)"] == n_rec and 0.0 < tc["averaged"]["RMS vs (a) [%]"] < 2.0
         and abs(tc["sampled"]["RMS vs (a) [%]"]) < 0.5 * tc["averaged"]["RMS vs (a) [%]"],
         "the ordering is not resolved on these records"),
        ("Cyclic pitch in turbulence: clear load reduction against collective", _S_CYC,
         "RMS and DEL10 root moment, collective over (a), feedback only",
         f"RMS ×{tf['collective']['RMS M [MN m]'] / a_rms:.2f}, DEL10 "
         f"×{tf['collective']['DEL10 M [MN m]'] / tf['periodic']['DEL10 M [MN m]']:.2f}", "both above 1.3×",
         tf["collective"]["RMS M [MN m]"] > 1.3 * tf["periodic"]["RMS M [MN m]"]
         and tf["collective"]["DEL10 M [MN m]"] > 1.3 * tf["periodic"]["DEL10 M [MN m]"], "no clear reduction here"),
        ("The rotor as a sensor: vertical and horizontal shear from the blade loads", "'Wind Observer' (the rotor "
         "system is a sensor; V = V0 + Vs sin ψ + Vc cos ψ)", "estimated shear components [m/s]",
         f"V_s {es:.3f} (true {vs:.3f}), V_c {ec:.3f} (true {vc:.3f}) m/s", "both within 10 %",
         abs(es / vs - 1) < 0.1 and abs(ec / vc - 1) < 0.1, "an estimate is off by more than 10 %"),
    ]
    return [finding(r[0], f"{SRC}, {r[1]}", r[2], r[3], r[4], bool(r[5]), "" if r[5] else r[6]) for r in rows]


def run(settings: PredictiveSettings, out: str | Path, progress: Callable[[str], None] | None = None
        ) -> PredictiveResult:
    """Run the study and write ``out/report.html`` plus PNG/CSV files and ``results.json``.

    Parameters
    ----------
    settings : PredictiveSettings
    out : output folder (created; must be writable)
    progress : called with each stage name once it has finished

    Raises
    ------
    ConfigError
        Bad settings, turbine or output folder (the message names the field).
    """
    from windcontrol.models.turbine import load_turbine
    from windcontrol.report import writable_folder
    from windcontrol.studies import predictive as pr

    if not isinstance(settings, PredictiveSettings):
        raise ConfigError(f"settings: expected PredictiveSettings, found {type(settings).__name__}")
    out = writable_folder(out)
    done = progress or (lambda name: None)
    s = settings
    turbine = load_turbine(s.turbine)
    res = PredictiveResult(s)
    pid, opt = pr.optimised_pid(turbine, v_mean=s.rapc_wind, duration=s.rapc_duration,
                                seeds=tuple(s.seed + 100 + k for k in range(s.pid_seeds)), de_popsize=s.pid_de_popsize,
                                de_maxiter=s.pid_de_maxiter, local_maxiter=s.pid_local_maxiter)
    st = opt.stages[0]
    res.pid = {"method": "tuning.pid.optimize_pid (differential evolution, then L-BFGS-B on exact gradients)",
               "weights": opt.weights._asdict(), "tuning_seeds": list(opt.seeds), "wind": float(opt.winds[0]),
               "factors_kp_ki_kd": opt.factors[0].tolist(), "cost": float(opt.cost[0]),
               "cost_pole_placement": float(opt.cost_reference[0]),
               "evaluations": {k: st[k]["evaluations"] for k in ("global", "gradient") if k in st}}
    done(STAGES[0])
    res.eog, res.traces["eog"] = _eog(turbine, s, pid)
    done(STAGES[1])
    iced = pr.degraded_turbine(turbine, s.cp_factor, s.ct_factor)
    res.rapc["iced"], res.traces["rapc_iced"] = _rapc(turbine, s, pid, iced)
    done(STAGES[2])
    res.rapc["nominal"], _ = _rapc(turbine, s, pid, None)
    done(STAGES[3])
    res.cyclic, res.traces["cyclic"] = _cyclic(turbine, s)
    done(STAGES[4])
    res.findings = findings(res)
    (out / "results.json").write_text(json.dumps(res.to_json(), default=float, indent=1))
    res.report_path = _write_report(res, turbine, out)
    done(STAGES[5])
    failed = [f["claim"] for f in res.findings if f["holds"] is not True]
    if failed:
        _log.info("predictive study: %d of %d claims do not hold here: %s", len(failed), len(res.findings),
                  "; ".join(failed))
    return res


def _write_report(res: PredictiveResult, turbine: Any, out: Path) -> Path:
    from windcontrol.plotting import predictive as P
    from windcontrol.report import Report
    from windcontrol.studies.findings import add_findings_table

    s = res.settings
    rep = Report("Predictive, adaptive and cyclic-pitch control (Bottasso) — reproduced", out)
    rep.text(f"Turbine {turbine.name}. NMPC and RAPC on the six-state reduced collective-pitch model (the "
             "reference law is the wind-scheduled MIMO LQR); cyclic pitch on the individual-pitch model with "
             "power-law and horizontal shear, tower shadow and rotor up-tilt, every design with the closed-loop "
             "periodic feed-forward (see windcontrol.control.ipc).")
    rep.text("The three rows on '(c) slightly worse' judge the same claim three ways; see the cyclic-pitch "
             "section for why they can disagree.")
    add_findings_table(rep, res.findings)
    rep.heading("PID, LQR, NMPC and RAPC on two consecutive extreme operating gusts")
    e = res.eog
    rep.text("The source's case: two consecutive EOGs (class I B) in nominal conditions. Cost: the NMPC's stage "
             "cost on the reference LQR's weights and trims, over the whole run, for every controller. NMPC and LQR "
             f"respect the {s.pitch_rate_deg_s:g} deg/s pitch-rate bound by design; PID and RAPC run through the "
             "turbine's actuator limits with the same rate bound.")
    rep.table([{"controller": k.upper(), **{f"{n} cost": v for n, v in e[f"cost_{k}"].items()},
                "regulation error": e["regulation"][k],
                "largest rate use [%]": 100 * e["checks"][k]["rate_use"] if k in e["checks"] else float("nan")}
               for k in ("pid", "lqr", "nmpc", "rapc")],
              f"Two consecutive EOGs at {s.eog_wind:g} m/s", "eog.csv")
    rep.figure(P.fig_eog(res.traces["eog"]), "eog", "Two consecutive EOGs: wind, rotor speed, pitch and pitch rate "
               "(bound dotted).")
    rep.heading("RAPC vs the reference LQR and a tuned PID")
    p = res.pid
    rep.text(f"The PID is Bottasso's wind-scheduled PID with its gains optimised by {p['method']} on the nominal "
             f"turbine at {p['wind']:g} m/s, on {len(p['tuning_seeds'])} record(s) other than the evaluation's, "
             f"for the regulation criterion (speed error and tower motion; weights {p['weights']}): factors "
             f"(Kp, Ki, Kd/Kp0) {[round(x, 3) for x in p['factors_kp_ki_kd']]} on the pole-placement PI, cost "
             f"{p['cost']:.3g} against its {p['cost_pole_placement']:.3g}. "
             f"Iced rotor: cp × {s.cp_factor:g}, ct × {s.ct_factor:g}; the controllers keep the nominal model.")
    rep.table([{"rotor": k, **{n: v for n, v in r.items()}} for k, r in res.rapc.items()],
              f"Regulation error (second half), Kaimal class B at {s.rapc_wind:g} m/s, seed {s.seed}", "rapc.csv")
    rep.figure(P.fig_rapc(res.traces["rapc_iced"]), "rapc", "Iced rotor: rotor speed of the three controllers, and "
               "the one-step prediction error of RAPC's augmented model against the reference model's.")
    rep.heading("Collective vs cyclic pitch")
    rep.text("Steady wind with shear, tower shadow and up-tilt. 'run': the simulation with the sampled, "
             "rate-limited controller, metrics over its second half; 'orbit': the non-linear closed-loop periodic "
             "steady state (orbit_metrics). At equal weights the designs differ in aggressiveness, so the 1P loads "
             "are also compared at (a)'s pitch duty, on (a)'s traced load/duty trade-off. The model's periodic "
             "content is small (A(ψ) varies by ~5 % of its largest entry), so all three cyclic designs lie within "
             "about 1 % of each other by every measure.")
    rep.table(res.cyclic["rows"], f"Cyclic pitch at {s.cyclic_wind:g} m/s", "cyclic.csv")
    rep.figure(P.fig_cyclic(res.traces["cyclic"]), "cyclic", "Blade 1 root moment and pitch over the last two "
               "revolutions: collective, (a) periodic and (c) averaged.")
    rep.figure(P.fig_tradeoff(res.traces["cyclic"]), "tradeoff", "1P p2p against pitch duty on the orbit: (a)'s "
               "trade-off traced by the pitch weight, and (b), (c) at the design weights.")
    rep.heading("Cyclic pitch in turbulent sheared wind")
    rep.text(f"The same designs, and the source's feedback-only ones, on {s.turbulent_seeds} seeded Kaimal class C "
             f"records of {s.turbulent_duration:g} s at {s.cyclic_wind:g} m/s (uniform over the rotor, the shear, "
             "shadow and tilt on top; common records for all designs; evaluated from 20 s on). Here the feedback "
             "gains matter: the LQR gains are optimal against broadband disturbances, not against the steady 1P. "
             "The differences between the cyclic designs are a few tenths of a per cent; they are consistent over "
             "records only for long ones (about 200 s).")
    rep.table(res.cyclic["turbulent"], "Cyclic pitch in turbulence (means over the records)", "cyclic_turbulent.csv")
    rep.figure(P.fig_turbulent(res.cyclic["turbulent"]), "turbulent", "Turbulent sheared wind: (b) and (c) "
               "relative to (a) on the RMS and DEL (m = 10) of the root moment and on the design criterion.")
    rep.settings({k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(s).items()})
    return rep.write()

"""Novak, Ekelund, Jovik & Schmidtbauer (1995) end to end on the embedded ``nwp400`` turbine.

Stages (each reports progress through a callback):

1. **identification** — closed-loop experiment (PI speed controller + external PRBS, T = 0.05 s, tachometer
   noise, turbulent wind) on the simulated plant; ARMAX(3,3,2), indirect spectral and grey-box fits; d2c;
   Novak's indirect physical parameters; the table "a-priori / true (simulated) / identified".
2. **generator coupling** — ωG/QE and Q/QA for a sweep of the slip stiffness μ (0 = converter … ∞), the
   damping-optimal μc, and the same poles from generator-speed feedback with a converter (Fig. 5).
3. **linear study** — LQ (noise-free), LQG, LP, HPLP optimised on the exact Lyapunov criterion over a sweep of
   α → power loss vs torque standard deviation (Fig. 12).
4. **step response** — closed-loop response to a wind step: LQG/HPLP's initial torque dip (Fig. 13).
5. **non-linear study** — the six controllers on the non-linear two-mass plant with the cp curve, common wind
   and noise realisations, batched under ``vmap`` (Fig. 15).
6. **stall run-away** — a too-low power-loss penalty without and with the lower speed limit (Fig. 14).
7. **report** — ``report.html`` (self-contained), PNG figures, CSV/JSON numbers.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, require_positive
from windcontrol.models.turbine import Turbine, load_turbine
from windcontrol.studies import novak_model as nm

__all__ = ["NovakSettings", "NovakResult", "STAGES", "run"]

log = logging.getLogger(__name__)

STAGES = ("identification", "generator coupling", "linear study", "step response", "non-linear study",
          "stall run-away", "report")


@dataclass(frozen=True)
class NovakSettings:
    """Settings of the study (SI units). Defaults are the demo size (< 3 min on 2 cores).

    Attributes
    ----------
    seed : seed of every random draw (wind, noise, PRBS, grey-box restarts) [-]
    wind_mean [m/s], intensity [-], hub_height [m] : O.P. and turbulence (Novak: 10.5 m/s, 0.15, 40 m)
    pulses_per_rev : generator-shaft tachometer pulses per revolution (Novak: 5000) [-]
    dt_ctrl [s], dt_plant [s] : controller and integration steps
    alphas : power-loss penalties of the linear sweep [-]
    nl_alphas : penalties used for LQG/LP/HPLP in the non-linear runs [-]
    nl_duration [s] : length of each non-linear run (Novak: 5 minutes)
    nl_filter_times [s] : low-pass time constants swept for TS, TQ and ω²
    id_duration [s] : identification experiment length
    prbs_amplitude [N m] : external excitation amplitude added to the PI output
    id_intensity [-] : turbulence intensity during the identification experiment (a calm 10-minute period)
    ts_kp, tq_kp : fixed inner-loop gains of TS and TQ [-]
    grey_box_starts : starts of the grey-box fit [-]
    prbs_clock : PRBS clock period [samples]; None chooses it so the PRBS period covers the a-priori model's
        real pole (`windcontrol.studies.novak_ident.prbs_clock_for`)
    """

    seed: int = 1
    wind_mean: float = 10.5
    intensity: float = 0.15
    hub_height: float = 40.0
    pulses_per_rev: int = 5000
    dt_ctrl: float = 0.05
    dt_plant: float = 0.01
    alphas: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 1e4)
    nl_alphas: tuple[float, ...] = (3.0, 10.0, 30.0, 100.0, 300.0, 1e3)
    nl_duration: float = 300.0
    nl_filter_times: tuple[float, ...] = (0.3, 1.0, 3.0, 8.0)
    nl_seeds: int = 3
    id_duration: float = 600.0
    prbs_amplitude: float = 2.0e4
    id_intensity: float = 0.05
    ts_kp: float = 4.0
    tq_kp: float = 4.0
    grey_box_starts: int = 3
    prbs_clock: int | None = None

    def __post_init__(self) -> None:
        require_positive(self, ("wind_mean", "hub_height", "dt_ctrl", "dt_plant", "nl_duration", "id_duration",
                                "prbs_amplitude", "ts_kp", "tq_kp"))
        if not 0 < self.intensity < 1:
            raise ConfigError(f"intensity: expected a turbulence intensity in (0, 1), found {self.intensity}")
        for name in ("alphas", "nl_alphas", "nl_filter_times"):
            vals = getattr(self, name)
            if not vals or any(not (math.isfinite(a) and a > 0) for a in vals):
                raise ConfigError(f"{name}: expected positive values, found {list(vals)}")
        ratio = self.dt_ctrl / self.dt_plant
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(f"dt_ctrl: expected a multiple of dt_plant={self.dt_plant} s, found {self.dt_ctrl} s")
        tw = nm.turbulence_time_constant(self.hub_height, self.wind_mean)
        if self.nl_duration < tw:
            raise ConfigError(f"nl_duration: expected at least the turbulence time constant Tw = {tw:.1f} s, "
                              f"found {self.nl_duration} s")
        if self.nl_seeds < 1 or self.grey_box_starts < 1:
            raise ConfigError(f"nl_seeds, grey_box_starts: expected ≥ 1, found {self.nl_seeds}, "
                              f"{self.grey_box_starts}")

    @classmethod
    def quick(cls, seed: int = 1) -> NovakSettings:
        """A reduced size for tests (seconds): fewer α values, shorter runs, one seed."""
        return cls(seed=seed, alphas=(1.0, 10.0, 100.0, 1e3), nl_alphas=(3.0, 10.0, 30.0, 100.0, 1e3),
                   nl_duration=150.0, nl_filter_times=(0.5, 2.0, 6.0), nl_seeds=2, id_duration=300.0,
                   grey_box_starts=1)


@dataclass
class NovakResult:
    """Numbers of every stage (JSON-ready dicts and lists) and the report path."""

    settings: NovakSettings
    identification: dict[str, Any] = field(default_factory=dict)
    coupling: dict[str, Any] = field(default_factory=dict)
    linear: list[dict[str, Any]] = field(default_factory=list)
    step: dict[str, Any] = field(default_factory=dict)
    nonlinear: list[dict[str, Any]] = field(default_factory=list)
    runaway: dict[str, Any] = field(default_factory=dict)
    findings: list[dict[str, Any]] = field(default_factory=list)
    margins: dict[str, Any] = field(default_factory=dict)
    report_path: Path | None = None

    def to_json(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in ("findings", "identification", "coupling", "linear", "step", "nonlinear",
                                           "runaway", "margins")}
        d["settings"] = asdict(self.settings)
        return d


# ======================================================================================================
# Stage 3/4: linear study and step response
# ======================================================================================================
def _model(turbine: Turbine, s: NovakSettings) -> nm.NormalizedModel:
    return nm.normalized_model(turbine, s.wind_mean, s.intensity, s.hub_height, pulses_per_rev=s.pulses_per_rev,
                               dt_ctrl=s.dt_ctrl)


def linear_study(model: nm.NormalizedModel, alphas: tuple[float, ...]) -> tuple[list[dict], dict]:
    """Optimise LQG (Riccati), LP and HPLP (Nelder–Mead on the Lyapunov criterion) for each α.

    Returns the table rows (one per controller and α) and the designs keyed by (kind, α).
    """
    rows: list[dict[str, Any]] = []
    designs: dict[tuple[str, float], nm.LTIController] = {}
    lp_start, hp_start = (1.0, 1.0), (1.0, 0.5, 0.3)
    for a in alphas:
        ev = nm.evaluate_lq(model, a)
        rows.append(_row("LQ", a, ev, {}))
        c = nm.lqg_controller(model, a)
        designs[("LQG", a)] = c
        rows.append(_row("LQG", a, nm.evaluate(model, c, a), {}))
        # Warm starts from the previous α plus fixed ones (the criterion is not convex in the parameters).
        lp, ev_lp = nm.optimize_controller(model, "LP", a, [lp_start, (1.0, 1.0), (3.0, 3.0)])
        hp, ev_hp = nm.optimize_controller(model, "HPLP", a, [hp_start, (1.0, 0.5, 0.3), (2.0, 3.0, 0.2)])
        lp_start = tuple(lp.params.values())
        hp_start = tuple(hp.params.values())
        designs[("LP", a)] = lp
        designs[("HPLP", a)] = hp
        rows.append(_row("LP", a, ev_lp, lp.params))
        rows.append(_row("HPLP", a, ev_hp, hp.params))
    return rows, designs


def _row(kind: str, alpha: float, ev: nm.Evaluation, params: dict) -> dict[str, Any]:
    r = {"controller": kind, "alpha": float(alpha), "power_loss_pct": 100 * ev.power_loss,
         "torque_std": ev.torque_std, "J": ev.J}
    r.update({k: float(v) for k, v in params.items()})
    return r


def step_response(model: nm.NormalizedModel, designs: dict, alpha: float, duration: float = 12.0,
                  step: float = 0.1, n: int = 601) -> dict[str, Any]:
    """Generator-torque response ū(t) of each linear controller to a wind step of ``step`` (normalised),
    noise-free, the wind state held constant after the step (exact, by matrix exponentials)."""
    import scipy.linalg

    t = np.linspace(0.0, duration, n)
    out: dict[str, Any] = {"time": t.tolist(), "alpha": alpha, "step": step}
    A = model.A.copy()
    A[3, 3] = 0.0  # a held wind step
    for kind in ("LQG", "HPLP", "LP"):
        c = designs[(kind, alpha)]
        nc = c.Ac.shape[0]
        Acl = np.block([[A, model.B @ c.Cc], [c.Bc @ model.C, c.Ac]])
        x0 = np.zeros(4 + nc)
        x0[3] = step
        E = scipy.linalg.expm(Acl * (t[1] - t[0]))
        xs = [x0]
        for _ in range(n - 1):
            xs.append(E @ xs[-1])
        X = np.array(xs)
        u = X[:, 4:] @ c.Cc[0]
        out[kind] = {"torque_gen": u.tolist(), "omega_r": X[:, 0].tolist(), "dip": float(u[: n // 6].min())}
    return out


# ======================================================================================================
# Stage 2: generator coupling
# ======================================================================================================
def coupling_study(turbine: Turbine, n_mu: int = 41) -> dict[str, Any]:
    """Slip stiffness sweep μ ∈ [0, ∞): poles of the two-mass train (γ = 0), the μ maximising the smallest
    damping ratio (μc), frequency functions ωG/QE and Q/QA, and the converter with speed feedback k = μ."""
    import scipy.optimize

    from windcontrol.linear import linearize, modes

    p = turbine.params
    base = turbine.plant("two_mass", aero=False)
    z3, z1 = np.zeros(3), np.zeros(1)

    def ss_for(mu: float):
        return linearize(base.with_params(replace(p, slip_stiffness=float(mu))), z3, z1, z1)

    def min_zeta(mu: float) -> float:
        m = modes(ss_for(mu)).oscillatory()
        return float(m.zeta.min()) if m.zeta.size else 1.0

    mu_scale = p.K_s / math.sqrt(p.K_s * (p.J_t + p.J_g) / (p.J_t * p.J_g))  # Ks/ω_res [N m s/rad]
    mus = np.concatenate([[0.0], np.logspace(-3, 3, n_mu - 2) * mu_scale, [1e9 * mu_scale]])
    res = scipy.optimize.minimize_scalar(lambda lg: -min_zeta(10**lg * mu_scale), bounds=(-3, 3), method="bounded")
    mu_c = float(10**res.x * mu_scale)
    w = np.logspace(0, 2, 300)
    curves = {}
    for label, mu in (("0 (converter)", 0.0), ("0.1 μc", 0.1 * mu_c), ("μc", mu_c), ("10 μc", 10 * mu_c),
                      ("∞", 1e9 * mu_scale)):
        ss = ss_for(mu)
        g_wq = ss.select(["torque_gen"], ["omega_g"]).freqresp(w)[:, 0, 0]
        g_qq = ss.select(["torque_aero"], ["torque_shaft"]).freqresp(w)[:, 0, 0]
        curves[label] = {"mu": mu, "omega_g_over_torque_gen": np.abs(g_wq).tolist(),
                         "shaft_over_aero": np.abs(g_qq).tolist()}
    sweep = []
    for mu in mus:
        m = modes(ss_for(mu)).oscillatory()
        sweep.append({"mu": float(mu), "wn_rad_s": float(m.wn[0]) if m.wn.size else float("nan"),
                      "zeta": float(m.zeta[0]) if m.zeta.size else float("nan")})
    # Converter (μ = 0) with generator-speed feedback u = +k ωG, k = μc: identical poles.
    ss0 = ss_for(0.0)
    Afb = ss0.A + ss0.B @ (mu_c * ss0.C[[ss0.output_names.index("omega_g")], :])
    fb_poles = np.sort_complex(np.linalg.eigvals(Afb))
    mu_poles = np.sort_complex(ss_for(mu_c).poles())
    return {"mu_c": mu_c, "zeta_max": -float(res.fun), "frequency": w.tolist(), "curves": curves, "sweep": sweep,
            "resonance_converter": math.sqrt(p.K_s * (p.J_t + p.J_g) / (p.J_t * p.J_g)),
            "resonance_stiff_grid": math.sqrt(p.K_s / p.J_t),
            "speed_feedback_pole_error": float(np.max(np.abs(fb_poles - mu_poles)))}


# ======================================================================================================
# Driver
# ======================================================================================================
def run(settings: NovakSettings, out: str | Path, progress: Callable[[str], None] | None = None,
        turbine: Turbine | None = None) -> NovakResult:
    """Run the whole study and write ``out/report.html`` plus PNG/CSV/JSON files.

    Parameters
    ----------
    settings : NovakSettings
    out : output folder (created; must be writable)
    progress : called with each stage name once it has finished
    turbine : the plant (default: ``nwp400``, identified variant)
    """
    from windcontrol.report import writable_folder
    from windcontrol.studies import novak_nonlinear, novak_report

    out = writable_folder(out)
    done = progress or (lambda name: None)
    turbine = turbine or load_turbine("nwp400")
    result = NovakResult(settings)

    log.info("Novak study: identification")
    result.identification = novak_nonlinear.identification_study(turbine, settings)
    done(STAGES[0])
    result.coupling = coupling_study(turbine)
    done(STAGES[1])
    model = _model(turbine, settings)
    result.linear, designs = linear_study(model, tuple(sorted(set(settings.alphas) | set(settings.nl_alphas))))
    done(STAGES[2])
    result.step = step_response(model, designs, max(settings.nl_alphas))
    done(STAGES[3])
    result.nonlinear = novak_nonlinear.nonlinear_study(turbine, model, designs, settings)
    done(STAGES[4])
    result.runaway = novak_nonlinear.runaway_study(turbine, model, settings)
    done(STAGES[5])
    from windcontrol.studies.novak_findings import margins_findings, margins_study, novak_findings

    result.margins = margins_study(model, max(settings.nl_alphas))
    result.findings = novak_findings(result) + margins_findings(result.margins)
    (out / "results.json").write_text(json.dumps(result.to_json(), default=float, indent=1))
    result.report_path = novak_report.write_report(result, model, out)
    done(STAGES[6])
    return result

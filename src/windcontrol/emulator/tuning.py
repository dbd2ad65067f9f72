"""Tuning assistant of the compensation PI (issue 10 item 3): an ultimate-gain (Ziegler–Nichols) experiment on the
rig, reached only through its serial ports like the emulation loop itself.

Procedure (:func:`tune_compensation`):

1. **Kp ramp** — proportional-only trials (Ki = 0) at geometrically increasing Kp, each a loop run of
   ``trial_time`` seconds at the operating point (wind, load) with small disturbances: the wind steps by
   ``+wind_step`` and back (a step of the required aero torque, ≈ 0.3 N m at 9 m/s), on top of the rig's own
   meter and speed-quantisation noise. The signal watched is the torque error the PI acts on,
   e = Q_req − (Q_gen + J_rig dω/dt), as the loop computed it.
2. **Oscillation detector** (:func:`detect_oscillation`) — content slower than ``max_period`` (the disturbance
   steps, drift) is removed by subtracting a moving median, then the normalised autocorrelation r(τ) (unbiased
   estimate) is computed; the period T is the lag of the peak of its first positive lobe after the first zero
   crossing (parabolic refinement), and the *periodicity* is the smallest r(k T) for k = 1 … ``cycles`` (2).
   A narrow-band but damped response (noise through a resonance, a decaying ring-down) has an autocorrelation
   envelope that decays like exp(−2π ζ k); a sustained oscillation keeps r(k T) near its power fraction
   S/(S + N) at every k. The trial oscillates when the periodicity reaches ``threshold`` (0.4: damping below
   ζ ≈ 0.07, or an oscillation carrying at least 2/3 of the noise power, at both checked cycles) and its
   amplitude does not decay (RMS of the second half of the window ≥ ``min_growth`` × the first half). On the
   rig the error near Ku is a limit cycle bounded by the PI and slew limits, in bursts at first; the detector
   fires once it is steady; an oscillation that builds up during a trial is caught on the second half of its
   window. Periodicity alone does not separate a limit cycle from coloured noise: the lightly damped loop's
   error near the onset is narrow-band (period ≈ 40–60 ms on the virtual rig) at a small amplitude, and its
   periodicity scatters around the threshold from trial to trial. So from the second trial on an oscillation
   must also stand above the noise floor: its RMS at least ``noise_factor`` (3) × that of the ramp's first trial
   (a limit cycle is bounded by the PI and slew limits, 5–9× the floor on the virtual rig; coloured noise
   below the onset is 1–3×).
3. **Back-off** — the ramp brackets the ultimate gain between the last stable and the first oscillating trial;
   Ku is the bracket's geometric middle (the first oscillating gain if it is the first trial) and Tu the period
   of the oscillating trial. The PI gains follow from a rule: Ziegler–Nichols PI (Kp = 0.45 Ku, Ti = Tu/1.2,
   gain margin ≈ 2.2) or Tyreus–Luyben (Kp = Ku/3.2, Ti = 2.2 Tu, gain margin ≈ 3.2, far less ringing; the
   default: on the virtual rig the Ziegler–Nichols PI rang with periodicity ≈ 0.5 in its verification run,
   Tyreus–Luyben ≈ 0.2). Ki = Kp/Ti.
4. **Verification** (optional) — a run with the tuned PI and the same disturbances; its metrics go beside the
   trials' in the result.

The procedure logs each trial through :mod:`logging` (logger ``windcontrol.emulator.tuning``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, require_positive

__all__ = ["OscillationMetrics", "detect_oscillation", "TuningSettings", "Trial", "TuningResult", "RULES",
           "pi_from_ultimate", "tune_compensation", "torque_error", "above_noise_floor"]

log = logging.getLogger(__name__)

#: back-off rules: name → (Kp / Ku, Ti / Tu)
RULES: dict[str, tuple[float, float]] = {"ziegler-nichols": (0.45, 1.0 / 1.2), "tyreus-luyben": (1.0 / 3.2, 2.2)}


@dataclass(frozen=True)
class OscillationMetrics:
    """What :func:`detect_oscillation` found in one signal.

    Attributes
    ----------
    rms : RMS of the detrended signal [unit of the signal]
    period : oscillation period [s] (NaN when the autocorrelation has no peak after its first zero crossing)
    periodicity : smallest normalised autocorrelation at 1 … ``cycles`` periods [-] (0 without a period)
    growth : RMS of the second half over RMS of the first half of the window [-]
    crossings : zero crossings of the detrended signal [-]
    oscillating : the verdict
    """

    rms: float
    period: float
    periodicity: float
    growth: float
    crossings: int
    oscillating: bool


def _autocorr(x: np.ndarray) -> np.ndarray:
    """Unbiased normalised autocorrelation r(τ), τ = 0 … n − 1 (r(0) = 1)."""
    n = x.size
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f), 2 * n)[:n]
    acf = acf / (n - np.arange(n))
    return acf / acf[0]


def _interp(r: np.ndarray, lag: float) -> float:
    i = int(math.floor(lag))
    if i + 1 >= r.size:
        return float(r[-1])
    w = lag - i
    return float(r[i] * (1.0 - w) + r[i + 1] * w)


def _highpass(a: np.ndarray, width: int) -> np.ndarray:
    """``a`` minus its centred moving median over ``width`` samples: steps and drift go (a median keeps an edge
    sharp, where a moving mean would leave a ramp as long as its window), an oscillation of period ≤ width/2
    stays (its median over ≥ 2 periods is ≈ 0)."""
    import scipy.ndimage

    return a - scipy.ndimage.median_filter(a, size=width, mode="nearest")


def detect_oscillation(x: Sequence[float] | np.ndarray, dt: float, *, threshold: float = 0.4, cycles: int = 2,
                       min_growth: float = 0.6, min_rms: float = 0.0,
                       max_period: float | None = None) -> OscillationMetrics:
    """Detect a sustained oscillation in the uniformly sampled signal ``x`` (see the module docstring).

    Parameters
    ----------
    x : samples (at least 16) [any unit];  dt : sample interval [s]
    threshold : smallest periodicity of a sustained oscillation [-] (0–1)
    cycles : periods at which the autocorrelation is checked [-] (the window must hold 2 × cycles periods)
    min_growth : smallest RMS ratio second half / first half of a sustained oscillation [-]
    min_rms : smallest RMS of an oscillation worth reporting [unit of x] (0: any)
    max_period : longest period looked for [s]; when given, slower content (drift, the steps of a disturbance) is
        removed first by subtracting a centred moving median over 2 × max_period (always: a fitted straight line)

    Returns
    -------
    OscillationMetrics
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size < 16:
        raise ConfigError(f"signal: expected a 1-D series of at least 16 samples, found shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError("signal: expected finite samples, found NaN or inf")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: expected a positive sample interval [s], found {dt!r}")
    if not isinstance(cycles, int) or cycles < 1:
        raise ConfigError(f"cycles: expected an integer ≥ 1, found {cycles!r}")
    n = a.size
    k = np.arange(n)
    a = a - np.polyval(np.polyfit(k, a, 1), k)
    max_lag = n // (2 * cycles)
    if max_period is not None:
        if not (math.isfinite(max_period) and max_period > 0):
            raise ConfigError(f"max_period: expected a positive period [s], found {max_period!r}")
        max_lag = min(max_lag, int(max_period / dt))
        a = _highpass(a, max(3, 2 * int(round(max_period / dt)) + 1))
    rms = float(np.sqrt(np.mean(a * a)))
    half = n // 2
    first = float(np.sqrt(np.mean(a[:half] ** 2)))
    growth = float(np.sqrt(np.mean(a[half:] ** 2)) / first) if first > 0 else 0.0
    crossings = int(np.count_nonzero(np.signbit(a[1:]) != np.signbit(a[:-1])))
    nan = OscillationMetrics(rms, math.nan, 0.0, growth, crossings, False)
    if rms == 0.0:
        return nan
    r = _autocorr(a)
    neg = np.nonzero(r[1:] < 0.0)[0]
    if neg.size == 0 or neg[0] + 2 > max_lag:
        return nan
    lo = int(neg[0]) + 1
    pos = np.nonzero(r[lo:max_lag + 1] > 0.0)[0]
    if pos.size == 0:
        return nan
    start = lo + int(pos[0])  # the first positive lobe after the first zero crossing holds the first period
    after = np.nonzero(r[start:max_lag + 1] <= 0.0)[0]
    stop = start + int(after[0]) if after.size else max_lag + 1
    j = start + int(np.argmax(r[start:stop]))
    if j >= max_lag:
        return nan
    lag = float(j)
    den = r[j - 1] - 2.0 * r[j] + r[j + 1]
    if den < 0.0:  # parabolic refinement of the peak
        lag += 0.5 * (r[j - 1] - r[j + 1]) / den
    periodicity = min(_interp(r, c * lag) for c in range(1, cycles + 1))
    osc = periodicity >= threshold and growth >= min_growth and rms >= min_rms
    return OscillationMetrics(rms, float(lag * dt), float(periodicity), growth, crossings, bool(osc))


def above_noise_floor(metrics: OscillationMetrics, floor: OscillationMetrics, factor: float) -> bool:
    """Whether ``metrics``' oscillation verdict stands: it oscillates and its RMS is at least ``factor`` × that of
    ``floor`` (a trial at low gain, whose error is the noise of the loop; see the module docstring, step 2)."""
    return bool(metrics.oscillating and metrics.rms >= factor * floor.rms)


def pi_from_ultimate(ku: float, tu: float, rule: str = "tyreus-luyben") -> tuple[float, float]:
    """(Kp [-], Ki [1/s]) from the ultimate gain ``ku`` [-] and period ``tu`` [s] by one of :data:`RULES`."""
    if rule not in RULES:
        raise ConfigError(f"rule: expected one of {sorted(RULES)}, found {rule!r}")
    if not (math.isfinite(ku) and ku > 0 and math.isfinite(tu) and tu > 0):
        raise ConfigError(f"ultimate gain and period: expected positive numbers, found Ku = {ku!r}, Tu = {tu!r} s")
    a, b = RULES[rule]
    kp = a * ku
    return float(kp), float(kp / (b * tu))


@dataclass(frozen=True)
class TuningSettings:
    """Settings of the tuning experiment (SI units).

    Attributes
    ----------
    wind : wind speed of the operating point [m/s];  load : rig load per phase [Ω] (virtual rig: from its bank)
    kp_start [-], kp_factor [-] (> 1), kp_max [-] : the geometric Kp ramp
    trial_time : length of one trial [s];  analyse_from : start of the analysed window in a trial [s]
    wind_step : disturbance: wind step up at ``analyse_from`` and back at the window's middle [m/s] (0: none)
    rule : back-off rule, one of :data:`RULES`
    inertia_emulation : the loop's inertia emulation during the experiment (it changes the loop gain: the PI then
        acts on J_t dω/dt instead of J_rig dω/dt)
    period : loop period [s];  threshold, cycles, min_growth, max_period : of :func:`detect_oscillation`
    noise_factor : smallest ratio of an oscillating trial's error RMS to the first trial's (the noise floor) [-]
        (≥ 1; see the module docstring, step 2)
    verify_time : length of the verification run with the tuned gains [s] (0: none)
    pi_limit : output bound of the PI during the experiment [N m] (bounds the oscillation's torque)
    io_timeout : reply deadline of one device exchange [s] (None: the loop's default, 0.4 period ≤ 20 ms; a longer
        one lets a loaded host run the experiment with overruns instead of communication trips)
    """

    wind: float = 9.0
    load: float = 2.0
    kp_start: float = 0.5
    kp_factor: float = 1.4
    kp_max: float = 40.0
    trial_time: float = 1.6
    analyse_from: float = 0.3
    wind_step: float = 0.5
    rule: str = "tyreus-luyben"
    inertia_emulation: bool = True
    period: float = 0.01
    threshold: float = 0.4
    cycles: int = 2
    min_growth: float = 0.6
    max_period: float = 0.25
    noise_factor: float = 3.0
    verify_time: float = 2.0
    pi_limit: float = 5.0
    io_timeout: float | None = None

    def __post_init__(self) -> None:
        require_positive(self, ("wind", "load", "kp_start", "kp_max", "trial_time", "period", "pi_limit"))
        if not (math.isfinite(self.kp_factor) and 1.05 <= self.kp_factor <= 4.0):
            raise ConfigError(f"kp_factor: expected 1.05–4, found {self.kp_factor!r}")
        if self.kp_max < self.kp_start:
            raise ConfigError(f"kp_max: expected ≥ kp_start = {self.kp_start:g}, found {self.kp_max!r}")
        if not 0 <= self.analyse_from < self.trial_time / 2:
            raise ConfigError(f"analyse_from: expected 0 ≤ it < trial_time/2 = {self.trial_time / 2:g} s, "
                              f"found {self.analyse_from!r}")
        if not (math.isfinite(self.wind_step) and 0 <= self.wind_step <= 2):
            raise ConfigError(f"wind_step: expected 0–2 m/s, found {self.wind_step!r}")
        if not (math.isfinite(self.verify_time) and 0 <= self.verify_time <= 60):
            raise ConfigError(f"verify_time: expected 0–60 s, found {self.verify_time!r}")
        if self.rule not in RULES:
            raise ConfigError(f"rule: expected one of {sorted(RULES)}, found {self.rule!r}")
        if isinstance(self.noise_factor, bool) or not (isinstance(self.noise_factor, int | float)
                                                         and math.isfinite(self.noise_factor)
                                                         and self.noise_factor >= 1.0):
            raise ConfigError(f"noise_factor: expected a finite ratio ≥ 1, found {self.noise_factor!r}")
        if not 0 < self.threshold < 1:
            raise ConfigError(f"threshold: expected 0–1, found {self.threshold!r}")
        if not (math.isfinite(self.max_period) and 2 * self.period <= self.max_period <= self.trial_time / 4):
            raise ConfigError(f"max_period: expected 2 periods – trial_time/4 = {self.trial_time / 4:g} s, "
                              f"found {self.max_period!r}")

    @property
    def kp_ramp(self) -> list[float]:
        """The Kp values of the ramp [-]."""
        n = int(math.floor(math.log(self.kp_max / self.kp_start) / math.log(self.kp_factor) + 1e-9)) + 1
        return [self.kp_start * self.kp_factor**i for i in range(n)]


@dataclass
class Trial:
    """One loop run of the experiment: its gains, the detector's metrics and the torque-error statistics.

    Attributes
    ----------
    kp [-], ki [1/s] : gains;  metrics : OscillationMetrics of the torque error in the analysed window
    error_mean : mean torque error over the last third of the window [N m]
    error_std : standard deviation of the torque error in the window [N m];  error_std_tail : in its last third
    ticks [-], overruns [-] : of the loop;  tripped : a safety trip happened;  trip_cause : its cause ('' if none)
    t, error : the analysed window's times [s] and torque error [N m] (for plots)
    """

    kp: float
    ki: float
    metrics: OscillationMetrics
    error_mean: float
    error_std: float
    error_std_tail: float
    ticks: int
    overruns: int
    tripped: bool
    trip_cause: str = ""
    t: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    error: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def row(self) -> dict[str, Any]:
        """A flat dict of the numbers (for tables and JSON)."""
        return {"kp": self.kp, "ki": self.ki, **asdict(self.metrics), "error_mean": self.error_mean,
                "error_std": self.error_std, "error_std_tail": self.error_std_tail, "ticks": self.ticks,
                "overruns": self.overruns, "tripped": self.tripped,
                "trip_cause": self.trip_cause}


@dataclass
class TuningResult:
    """Outcome of :func:`tune_compensation`: the tuned gains, the ultimate gain and period, every trial."""

    kp: float
    ki: float
    ku: float
    tu: float
    rule: str
    settings: TuningSettings
    trials: list[Trial]
    verification: Trial | None = None

    @property
    def ultimate(self) -> Trial:
        """The first oscillating trial (at Ku)."""
        return next(t for t in self.trials if t.metrics.oscillating)

    def summary(self) -> dict[str, Any]:
        """Gains and the trials as plain numbers (JSON-ready)."""
        return {"kp": self.kp, "ki": self.ki, "ku": self.ku, "tu": self.tu, "rule": self.rule,
                "trials": [t.row() for t in self.trials],
                "verification": self.verification.row() if self.verification else None}


def torque_error(sample: dict[str, Any], j_rig: float, accel_in_measured: bool = True) -> float:
    """The PI's input in one loop sample [N m]: Q_req − (Q_gen + J_rig dω/dt)."""
    return sample["torque_req"] - sample["torque_gen"] - (j_rig * sample["dwdt"] if accel_in_measured else 0.0)


def _run_trial(turbine: str, ports: dict[str, str], rig_control: Any, s: TuningSettings, omega0: float,
               kp: float, ki: float, seconds: float) -> Trial:
    from windcontrol.emulator.loop import EmulatorConfig, LoopProcessSpec, record_run

    if rig_control is not None:
        rig_control.reset()
        rig_control.set("load", s.load)
    cfg = EmulatorConfig(period=s.period, wind=s.wind, kp=kp, ki=ki, pi_limit=s.pi_limit,
                         inertia_emulation=s.inertia_emulation, compensation=True, io_timeout=s.io_timeout)
    back_at = s.analyse_from + 0.5 * (seconds - s.analyse_from)
    state = {"up": False, "down": False}

    def tick(e: Any, sample: dict) -> None:
        if s.wind_step > 0 and not state["up"] and sample["t"] >= s.analyse_from:
            e.set_wind(s.wind + s.wind_step)
            state["up"] = True
        elif state["up"] and not state["down"] and sample["t"] >= back_at:
            e.set_wind(s.wind)
            state["down"] = True

    place = (lambda: rig_control.set("omega", omega0)) if rig_control is not None else None
    out, emu = record_run(LoopProcessSpec(turbine, ports, cfg), seconds, on_tick=tick, after_setup=place)
    t = np.array([x["t"] for x in out])
    err = np.array([torque_error(x, emu.J_rig, cfg.accel_in_measured) for x in out])
    m = t >= s.analyse_from
    if m.sum() < 16:
        raise ConfigError(f"trial_time: expected ≥ 16 loop samples after analyse_from, found {int(m.sum())} "
                          f"(trial of {seconds:g} s at {s.period:g} s)")
    opts = {"threshold": s.threshold, "cycles": s.cycles, "min_growth": s.min_growth, "max_period": s.max_period}
    metrics = detect_oscillation(err[m], s.period, **opts)
    if not metrics.oscillating:  # an oscillation that builds up during the trial: its second half alone
        late = detect_oscillation(err[m][m.sum() // 2:], s.period, **opts)
        if late.oscillating:
            metrics = late
    tail = t >= t[-1] - (t[-1] - s.analyse_from) / 3.0
    cause = next((x["trip_cause"] for x in out if x["tripped"]), "")
    return Trial(kp, ki, metrics, float(np.mean(err[tail])), float(np.std(err[m])), float(np.std(err[tail])),
                 emu.stats.ticks,
                 emu.stats.overruns, bool(cause), cause, t[m], err[m])


def _trial_with_retry(turbine: str, ports: dict[str, str], rig_control: Any, s: TuningSettings, omega0: float,
                      kp: float, ki: float, seconds: float) -> Trial:
    """A trial; up to two repeats when it tripped on communication (a loaded host can miss a reply deadline) and
    the rig can be reset; any other trip, or a third one, is a SafetyTrip."""
    from windcontrol.errors import SafetyTrip

    for attempt in (1, 2, 3):
        tr = _run_trial(turbine, ports, rig_control, s, omega0, kp, ki, seconds)
        if not tr.tripped:
            return tr
        log.warning("tuning: trial at Kp = %.3g tripped (%s), attempt %d", kp, tr.trip_cause, attempt)
        if tr.trip_cause != "communication" or rig_control is None:
            break
    raise SafetyTrip(f"tuning: expected the trial at Kp = {kp:.3g} to run without a trip, found a "
                     f"{tr.trip_cause!r} trip")


def tune_compensation(turbine: str, ports: dict[str, str], settings: TuningSettings | None = None, *,
                      rig_control: Any = None,
                      progress: Callable[[str], None] | None = None) -> TuningResult:
    """Tune the compensation PI by the ultimate-gain experiment (see the module docstring).

    Parameters
    ----------
    turbine : shipped turbine name or TOML path
    ports : device paths: 'drive', 'current_meter', 'voltage_meter' (and 'framing'), as ``windcontrol rig`` writes
    settings : TuningSettings (default: 9 m/s, 2 Ω, Tyreus–Luyben)
    rig_control : a :class:`~windcontrol.emulator.rig.RigControl` of the virtual rig, optional: each trial then
        starts from a reset rig at the model's equilibrium speed; without it (real hardware) the first trial
        starts from whatever the rig does (the stiction kick and the feed-forward spin it up) and a spin-up run
        of one trial length precedes the ramp
    progress : called with a one-line description after each trial (the library never prints)

    Returns
    -------
    TuningResult

    Raises
    ------
    ConfigError  bad settings, or no oscillation up to ``kp_max`` (the message names it);
    SafetyTrip   a trial tripped the rig's safety (the experiment stops there);  DeviceError  the devices.
    """
    from windcontrol.emulator.reference import steady_state
    from windcontrol.models.turbine import load_turbine

    s = settings if settings is not None else TuningSettings()
    if not isinstance(s, TuningSettings):
        raise ConfigError(f"settings: expected TuningSettings, found {type(s).__name__}")
    done = progress or (lambda text: None)
    omega0 = float(steady_state(load_turbine(turbine), s.wind, s.load)["omega"])
    if rig_control is None:
        _trial_with_retry(turbine, ports, None, s, omega0, s.kp_start, 0.0, s.trial_time)
        done("spin-up")
    trials: list[Trial] = []
    for kp in s.kp_ramp:
        tr = _trial_with_retry(turbine, ports, rig_control, s, omega0, kp, 0.0, s.trial_time)
        noise = bool(trials) and not above_noise_floor(tr.metrics, trials[0].metrics, s.noise_factor)
        if noise:
            tr = replace(tr, metrics=replace(tr.metrics, oscillating=False))
        trials.append(tr)
        m = tr.metrics
        text = (f"Kp = {kp:.3g}: periodicity {m.periodicity:.2f}, period {m.period * 1e3:.1f} ms, growth "
                f"{m.growth:.2f}, error std {tr.error_std:.3f} N m → {'oscillates' if m.oscillating else 'stable'}"
                + (f" (RMS {m.rms:.3f} below {s.noise_factor:g} × the first trial's: noise)" if noise else ""))
        log.info("tuning: %s", text)
        done(text)
        if m.oscillating:
            break
    else:
        raise ConfigError(f"kp_max: expected a sustained oscillation of the torque error below Kp = {s.kp_max:g}, "
                          f"found none (largest periodicity {max(t.metrics.periodicity for t in trials):.2f} < "
                          f"threshold {s.threshold:g}); raise kp_max")
    # the ramp brackets Ku between the last stable and the first oscillating gain: take the bracket's geometric
    # middle (the first oscillating gain alone overstates Ku by up to the ramp factor)
    ku = math.sqrt(trials[-2].kp * trials[-1].kp) if len(trials) > 1 else trials[-1].kp
    tu = trials[-1].metrics.period
    kp, ki = pi_from_ultimate(ku, tu, s.rule)
    log.info("tuning: Ku = %.3g, Tu = %.1f ms → %s: Kp = %.3g, Ki = %.3g 1/s", ku, tu * 1e3, s.rule, kp, ki)
    result = TuningResult(kp, ki, ku, tu, s.rule, s, trials)
    if s.verify_time > 0:
        result.verification = _trial_with_retry(turbine, ports, rig_control, s, omega0, kp, ki,
                                         max(s.verify_time, 2.0 * s.analyse_from + 0.5))
        v = result.verification
        log.info("tuning: verification: error mean %.3f N m, std %.3f N m, periodicity %.2f",
                 v.error_mean, v.error_std, v.metrics.periodicity)
        done(f"verification: error mean {v.error_mean:.3f} N m, std {v.error_std:.3f} N m")
    return result

"""The PI tuning assistant: its oscillation detector on synthetic signals with known content, the back-off rules
by hand, and one small ultimate-gain experiment on the virtual rig process (over its ptys)."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import scipy.signal

from windcontrol.emulator.tuning import (
    RULES,
    TuningSettings,
    above_noise_floor,
    detect_oscillation,
    pi_from_ultimate,
    tune_compensation,
)
from windcontrol.errors import ConfigError

DT = 0.01  # the loop's default period [s]
N = 130  # samples of one analysed trial window (1.3 s at 100 Hz)


def _t(n=N):
    return DT * np.arange(n)


def _noise(seed, n=N, sigma=1.0):
    return sigma * np.random.default_rng(seed).standard_normal(n)


@pytest.mark.parametrize("period, seed", [(0.07, 1), (0.045, 2), (0.12, 3)])
def test_detector_finds_a_sustained_sine_in_noise_and_its_period(period, seed):
    """A sine of amplitude 1 in white noise of σ = 0.4 (signal power 0.5 vs noise 0.16: r(kT) ≈ 0.76) is found;
    the period within 5 % (parabolic peak refinement of a lag sampled every 10 ms; 4.5 samples per period is the
    hardest case)."""
    x = np.sin(2 * np.pi * _t() / period + 0.3) + _noise(seed, sigma=0.4)
    m = detect_oscillation(x, DT, max_period=0.25)
    assert m.oscillating, m
    assert m.period == pytest.approx(period, rel=0.05)
    assert m.periodicity > 0.5
    assert 0.7 < m.growth < 1.4


def test_detector_finds_a_growing_oscillation():
    t = _t()
    x = np.exp(t / 1.0) * np.sin(2 * np.pi * t / 0.07) + _noise(4, sigma=0.2)
    m = detect_oscillation(x, DT, max_period=0.25)
    assert m.oscillating and m.growth > 1.5


def test_detector_rejects_a_decaying_ring_down():
    """ζ = 0.1 at 14 Hz: the envelope halves every 0.08 s — a damped transient, not a sustained oscillation."""
    t = _t()
    w = 2 * np.pi / 0.07
    x = np.exp(-0.1 * w * t) * np.sin(w * t) + _noise(5, sigma=0.01)
    m = detect_oscillation(x, DT, max_period=0.25)
    assert not m.oscillating
    assert m.growth < 0.6


def test_detector_rejects_noise_through_a_damped_resonance():
    """White noise through a resonance at 70 ms with ζ = 0.15 (narrow-band, r(2T) ≈ exp(−4π ζ) ≈ 0.15): no
    sustained oscillation, though every window of it rings at the resonance."""
    w0 = 2 * np.pi / 0.07
    sysd = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * 0.15 * w0, w0**2]), DT)
    x = scipy.signal.lfilter(sysd[0].ravel(), sysd[1], _noise(6, n=N + 200))[200:]
    m = detect_oscillation(x, DT, max_period=0.25)
    assert not m.oscillating, m
    assert m.periodicity < 0.4


@pytest.mark.parametrize("kind", ["white", "red"])
def test_detector_rejects_broadband_noise(kind):
    e = _noise(7, n=N + 100)
    x = e[100:] if kind == "white" else scipy.signal.lfilter([1.0], [1.0, -0.9], e)[100:]
    m = detect_oscillation(x, DT, max_period=0.25)
    assert not m.oscillating, m


def test_detector_ignores_disturbance_steps_but_sees_an_oscillation_on_them():
    """The wind steps of a trial make a square wave in the error (period 1.3 s here): removed by the high-pass of
    ``max_period``; a 70 ms sine riding on it is still found. Without ``max_period`` (straight-line detrend only)
    the square wave itself passes for a slow 'oscillation' at the window's scale or spoils the period."""
    t = _t()
    square = np.where((t >= 0.35) & (t < 0.95), 1.0, 0.0)
    base = 2.0 * square + _noise(8, sigma=0.05)
    assert not detect_oscillation(base, DT, max_period=0.25).oscillating
    x = base + 0.5 * np.sin(2 * np.pi * t / 0.07)
    m = detect_oscillation(x, DT, max_period=0.25)
    assert m.oscillating and m.period == pytest.approx(0.07, rel=0.05)


def test_detector_bad_input():
    with pytest.raises(ConfigError, match="at least 16 samples"):
        detect_oscillation(np.zeros(5), DT)
    with pytest.raises(ConfigError, match="finite samples"):
        detect_oscillation(np.r_[np.zeros(20), np.nan], DT)
    with pytest.raises(ConfigError, match="dt: expected a positive"):
        detect_oscillation(np.zeros(20), 0.0)
    assert not detect_oscillation(np.zeros(40), DT).oscillating  # a flat signal: nothing, no division by zero


def test_rules_by_hand():
    """Ziegler–Nichols PI: Kp = 0.45 Ku, Ti = Tu/1.2 → Ki = 0.54 Ku/Tu; Tyreus–Luyben: Kp = Ku/3.2, Ti = 2.2 Tu."""
    assert pi_from_ultimate(8.0, 0.07, "ziegler-nichols") == pytest.approx((3.6, 0.54 * 8.0 / 0.07))
    assert pi_from_ultimate(8.0, 0.07, "tyreus-luyben") == pytest.approx((2.5, 2.5 / (2.2 * 0.07)))
    assert sorted(RULES) == ["tyreus-luyben", "ziegler-nichols"]
    with pytest.raises(ConfigError, match="rule: expected one of"):
        pi_from_ultimate(8.0, 0.07, "cohen-coon")
    with pytest.raises(ConfigError, match="Ku = -1"):
        pi_from_ultimate(-1.0, 0.07)


@pytest.mark.parametrize("seed", range(5))
def test_noise_floor_separates_a_limit_cycle_from_a_weak_periodic_error(seed):
    """Periodicity alone passes a weak tone in noise (0.4 N m at 68 ms in σ = 0.2 N m white noise: periodicity
    ≈ 0.6 ≥ 0.4, the detector says it oscillates), though its RMS is < 2× the noise floor's; the ramp's floor test
    (RMS ≥ 3 × the first trial's) rejects it and keeps a limit cycle of 1.2 N m (RMS ≈ 4.5× the floor). Seeded
    noise; the numbers in brackets were seen on seeds 0–4."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    opts = {"threshold": 0.4, "cycles": 2, "min_growth": 0.6, "max_period": 0.25}
    floor = detect_oscillation(rng.normal(0.0, 0.2, N), DT, **opts)
    weak = detect_oscillation(rng.normal(0.0, 0.2, N) + 0.4 * np.sin(2 * np.pi * t / 0.068), DT, **opts)
    strong = detect_oscillation(rng.normal(0.0, 0.2, N) + 1.2 * np.sin(2 * np.pi * t / 0.068), DT, **opts)
    assert not floor.oscillating and weak.oscillating and strong.oscillating
    assert not above_noise_floor(weak, floor, 3.0) and above_noise_floor(strong, floor, 3.0)
    assert above_noise_floor(weak, floor, 1.0)  # the factor is what rejects it
    assert not above_noise_floor(floor, weak, 1.0)  # and a non-oscillating trial never stands

def test_settings_validated_and_ramp_is_geometric():
    s = TuningSettings(kp_start=2.0, kp_factor=1.6, kp_max=30.0)
    assert s.kp_ramp == pytest.approx([2.0 * 1.6**i for i in range(6)])  # 2 … 20.97 ≤ 30 < 33.6
    for bad in (0.5, float("nan"), True):
        with pytest.raises(ConfigError, match="noise_factor: expected a finite ratio ≥ 1"):
            TuningSettings(noise_factor=bad)
    with pytest.raises(ConfigError, match="kp_factor: expected 1.05–4, found 1.0"):
        TuningSettings(kp_factor=1.0)
    with pytest.raises(ConfigError, match="rule: expected one of"):
        TuningSettings(rule="magic")
    with pytest.raises(ConfigError, match="kp_max: expected ≥ kp_start"):
        TuningSettings(kp_start=5.0, kp_max=1.0)


def test_tuning_on_the_virtual_rig(rig, caplog):
    """Kp ramp 2 → ×1.6 (≈ 4 trials of 1.6 s) with inertia emulation on at 9 m/s, 2 Ω, Tyreus–Luyben back-off.

    Checks, each able to fail: the ramp stops at the first oscillating trial and every earlier one is stable; Ku
    is the geometric middle of the last stable and the first oscillating gain;
    Tu is a plausible loop oscillation (30–150 ms: 3–15 loop periods; the loop delay, 40 ms derivative filter and
    20 ms meter lag put it near 50–70 ms); the gains follow the rule; the ultimate trial's error is a large limit
    cycle. The tuned PI then (a) removes the steady torque error that friction leaves under P-only control
    (|mean| < 0.1 N m against > 0.3 N m at Kp = 2: the rig's running friction is 1.5–3 N m), and (b) does not
    oscillate: the detector says so and the error's steady spread is under half the ultimate run's (seen ≈ 0.2
    vs ≈ 1.4 N m; the bound leaves room for a loaded host, whose overruns add noise to both).
    """
    ports, ctl = rig
    # 8 ms reply deadline (default 4 ms): the rig process shares 2 loaded cores with the test suite
    s = TuningSettings(kp_start=2.0, kp_factor=1.6, kp_max=40.0, trial_time=1.6, verify_time=2.0, io_timeout=0.008)
    with caplog.at_level(logging.INFO, logger="windcontrol.emulator.tuning"):
        res = tune_compensation("small300w", ports, s, rig_control=ctl)
    assert any("Ku =" in r.message for r in caplog.records)
    assert res.trials[-1].metrics.oscillating
    assert not any(t.metrics.oscillating for t in res.trials[:-1])
    assert len(res.trials) >= 2  # Kp = 2 is far below the onset (≈ 5–10 on this rig)
    assert res.ku == pytest.approx(math.sqrt(res.trials[-2].kp * res.trials[-1].kp))
    assert res.trials[-1].kp in s.kp_ramp
    assert 0.03 < res.tu < 0.15
    assert (res.kp, res.ki) == pytest.approx(pi_from_ultimate(res.ku, res.tu, "tyreus-luyben"))
    ult, v = res.ultimate, res.verification
    assert ult.error_std > 2.0 * res.trials[0].error_std  # a limit cycle far above the noise at Kp = 2
    assert res.trials[0].error_mean > 0.3
    assert abs(v.error_mean) < 0.1
    assert not v.metrics.oscillating
    assert v.error_std_tail < 0.5 * ult.error_std_tail
    assert not v.tripped and math.isfinite(v.metrics.rms)
    assert res.summary()["trials"][0]["kp"] == 2.0

"""Excitation signals for identification experiments: PRBS, chirp and multisine.

Every generator takes its seed explicitly (DESIGN convention 9) and returns a float64 array.
"""

from __future__ import annotations

import numpy as np

from windcontrol.errors import DataError

__all__ = ["prbs", "chirp", "multisine", "crest_factor", "PRBS_TAPS"]

# Feedback taps (1-based, Fibonacci form) of maximum-length shift registers, x^n + x^k + 1 style.
PRBS_TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5),
    10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8), 14: (14, 13, 12, 2),
    15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
}


def prbs(n_samples: int, *, n_bits: int = 10, clock_period: int = 1, amplitude: float = 1.0,
         seed: int = 1) -> np.ndarray:
    """Maximum-length pseudo-random binary sequence from a linear feedback shift register.

    The sequence takes the values ±``amplitude`` and repeats after ``(2**n_bits - 1) * clock_period``
    samples. Spectrum: with clock period ``Nc`` samples of length ``T`` [s] the power spectral density is
    flat-topped, ``Φ(ω) ≈ a² Nc T · sinc²(ω Nc T / 2)`` (first zero at ``ω = 2π / (Nc T)``), so a longer
    clock period moves power to low frequencies; with ``Nc = 1`` it is white up to the Nyquist frequency.

    Parameters
    ----------
    n_samples : int
        Length of the returned signal [samples].
    n_bits : int
        Register length (2…18); period ``2**n_bits - 1`` bits.
    clock_period : int
        Samples each bit is held [samples].
    amplitude : float
        Level [input units].
    seed : int
        Non-zero initial register state (taken modulo ``2**n_bits - 1``, plus one).
    """
    if n_bits not in PRBS_TAPS:
        raise DataError(f"n_bits: expected an integer in 2…18, found {n_bits}")
    if int(clock_period) < 1:
        raise DataError(f"clock_period: expected a positive number of samples, found {clock_period}")
    if int(n_samples) < 1:
        raise DataError(f"n_samples: expected a positive integer, found {n_samples}")
    period = 2**n_bits - 1
    state = int(seed) % period + 1
    taps = PRBS_TAPS[n_bits]
    n_chips = -(-int(n_samples) // int(clock_period))
    bits = np.empty(min(n_chips, period), dtype=np.int8)
    for k in range(bits.size):
        bits[k] = state & 1
        fb = 0
        for t in taps:
            fb ^= (state >> (n_bits - t)) & 1
        state = (state >> 1) | (fb << (n_bits - 1))
    bits = np.resize(bits, n_chips)
    return amplitude * (2.0 * np.repeat(bits, int(clock_period))[: int(n_samples)] - 1.0)


def chirp(n_samples: int, dt: float, *, f0: float, f1: float, amplitude: float = 1.0,
          method: str = "linear", phase: float = 0.0) -> np.ndarray:
    """Swept sine from ``f0`` to ``f1`` [Hz] over the record.

    Spectrum: energy spread over [f0, f1]; a linear sweep gives a flat PSD ``≈ a²/(2 (f1 − f0))`` per Hz
    in the band, a logarithmic sweep a PSD falling as 1/f (equal energy per octave).

    Parameters
    ----------
    n_samples : int
        Length [samples].
    dt : float
        Sample time [s].
    f0, f1 : float
        Start and end frequency [Hz], below the Nyquist frequency ``1/(2 dt)``.
    amplitude : float
        Amplitude [input units].
    method : {"linear", "logarithmic"}
    phase : float
        Initial phase [rad].
    """
    if not dt > 0:
        raise DataError(f"dt: expected a positive sample time [s], found {dt}")
    nyq = 0.5 / dt
    for nm, f in (("f0", f0), ("f1", f1)):
        if not 0 < f < nyq:
            raise DataError(f"{nm}: expected a frequency in (0, {nyq:g}) Hz (Nyquist), found {f}")
    t = dt * np.arange(int(n_samples))
    T = t[-1] if n_samples > 1 else dt
    if method == "linear":
        ph = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / T * t**2)
    elif method == "logarithmic":
        if f0 == f1:
            ph = 2 * np.pi * f0 * t
        else:
            k = (f1 / f0) ** (1.0 / T)
            ph = 2 * np.pi * f0 * (k**t - 1.0) / np.log(k)
    else:
        raise DataError(f"method: expected 'linear' or 'logarithmic', found {method!r}")
    return amplitude * np.sin(ph + phase)


def crest_factor(x: np.ndarray) -> float:
    """Peak over RMS value [-] (√2 for a sine)."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x**2)))


def multisine(n_samples: int, dt: float, *, f_min: float, f_max: float, rms: float = 1.0,
              n_iter: int = 100, seed: int = 0) -> np.ndarray:
    """Periodic multisine with equal-amplitude lines on the DFT grid in [f_min, f_max] [Hz].

    Phases start from Schroeder's formula and are improved by the clipping iteration of Van der Ouderaa
    et al. (alternate clipping in time and restoring the amplitude spectrum), which lowers the crest
    factor (typically to ≈1.4–1.7) without changing the spectrum. Spectrum: exactly flat amplitude
    ``rms·√(2/K)`` at each of the K excited lines ``k / (n_samples dt)``, zero elsewhere, so one period
    gives leakage-free spectral estimates.

    Parameters
    ----------
    n_samples : int
        Period length [samples].
    dt : float
        Sample time [s].
    f_min, f_max : float
        Band [Hz].
    rms : float
        RMS value of the signal [input units].
    n_iter : int
        Crest-factor iterations.
    seed : int
        Seed of the small random phase perturbation added to Schroeder's phases.
    """
    n = int(n_samples)
    if n < 4:
        raise DataError(f"n_samples: expected at least 4, found {n_samples}")
    if not dt > 0:
        raise DataError(f"dt: expected a positive sample time [s], found {dt}")
    df = 1.0 / (n * dt)
    lines = np.arange(max(1, int(np.ceil(f_min / df))), int(np.floor(f_max / df)) + 1)
    lines = lines[lines < n // 2 + (n % 2)]
    if lines.size == 0:
        raise DataError(f"f_min, f_max: band [{f_min}, {f_max}] Hz holds no line of the {df:.4g} Hz grid "
                        f"below Nyquist")
    K = lines.size
    rng = np.random.default_rng(seed)
    k = np.arange(1, K + 1)
    phases = -np.pi * k * (k - 1) / K + 0.01 * rng.standard_normal(K)

    def synth(ph: np.ndarray) -> np.ndarray:
        X = np.zeros(n // 2 + 1, dtype=complex)
        X[lines] = np.exp(1j * ph)
        return np.fft.irfft(X, n)

    x = synth(phases)
    best, best_cf = x, crest_factor(x)
    for it in range(int(n_iter)):
        clip = np.max(np.abs(x)) * (0.9 - 0.3 * it / max(int(n_iter), 1))
        xc = np.clip(x, -clip, clip)
        phases = np.angle(np.fft.rfft(xc)[lines])
        x = synth(phases)
        cf = crest_factor(x)
        if cf < best_cf:
            best, best_cf = x, cf
    return rms * best / np.sqrt(np.mean(best**2))

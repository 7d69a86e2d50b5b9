"""Vibration identification: Welch peaks and a sinusoid fit.

Identification (paper §4.4: "the frequency content is first examined"): the Welch power spectral
density of a static target's measured positions, summed over the axes; peaks standing
``threshold`` times above the median level are candidates, located to a fraction of a bin by a
parabola through the log-PSD, then refined with their amplitudes and phases by a non-linear
least-squares fit of sinusoids (:func:`fit_sinusoids`), whose covariance gives the frequency
uncertainty.

Suppression, the notch cascade that runs on every sample, is in :mod:`~trackerpose_ros.core.notch`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import signal
from scipy.optimize import least_squares


def welch_spectrum(x: np.ndarray, sample_rate_hz: float,
                   segment_s: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """``(frequencies_hz, psd)`` of ``x`` (n,) or (n, m), detrended, summed over columns."""
    data = np.asarray(x, dtype=float)
    data = data[:, None] if data.ndim == 1 else data
    nperseg = min(data.shape[0], int(round(segment_s * sample_rate_hz)))
    freqs, psd = signal.welch(data, fs=sample_rate_hz, nperseg=nperseg, detrend='linear',
                              axis=0)
    return freqs, psd.sum(axis=1)


def welch_peaks(x: np.ndarray, sample_rate_hz: float, max_peaks: int = 4,
                min_frequency_hz: float = 1.0, threshold: float = 20.0,
                segment_s: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Dominant spectral peaks of ``x``: ``(frequencies_hz, psd_at_peak)``, strongest first.

    A peak counts if its PSD exceeds ``threshold`` × the median PSD above ``min_frequency_hz``.
    """
    freqs, psd = welch_spectrum(x, sample_rate_hz, segment_s)
    band = freqs >= min_frequency_hz
    floor = np.median(psd[band])
    index, _ = signal.find_peaks(np.where(band, psd, 0.0), height=threshold * floor)
    index = index[np.argsort(psd[index])[::-1]][:max_peaks]
    step = freqs[1] - freqs[0]
    located = []
    for i in index:
        a, b, c = np.log(psd[i - 1:i + 2]) if 0 < i < len(psd) - 1 else (0.0, 0.0, 0.0)
        denominator = a - 2.0 * b + c
        located.append(freqs[i] + (0.5 * (a - c) / denominator * step if denominator else 0.0))
    return np.array(located), psd[index]


class SinusoidFit(NamedTuple):
    """``x(t) ≈ offset + Σ_k (s_k sin 2πf_k t + c_k cos 2πf_k t)`` per column."""

    frequencies_hz: np.ndarray   # (K,)
    frequency_sigma_hz: np.ndarray  # (K,)
    amplitudes: np.ndarray       # (K, m): sqrt(s² + c²)
    phases_rad: np.ndarray       # (K, m): x = A sin(2πf t + φ)
    offset: np.ndarray           # (m,)
    residual_rms: float


def _design(t_s: np.ndarray, frequencies_hz: np.ndarray) -> np.ndarray:
    phase = 2.0 * np.pi * t_s[:, None] * frequencies_hz[None, :]
    return np.column_stack([np.ones_like(t_s), np.sin(phase), np.cos(phase)])


def fit_sinusoids(t_s: np.ndarray, x: np.ndarray, frequencies_hz: np.ndarray) -> SinusoidFit:
    """Refine frequencies, amplitudes and phases of sinusoids in ``x`` (n,) or (n, m).

    Variable projection: for given frequencies the offsets and amplitudes are linear and solved
    exactly; the frequencies are found by ``least_squares`` on the projected residual. The
    frequency uncertainty comes from the Jacobian of the full model at the solution, with the
    residual variance as the noise.
    """
    t = np.asarray(t_s, dtype=float) - float(np.mean(t_s))
    data = np.asarray(x, dtype=float)
    data = data[:, None] if data.ndim == 1 else data
    f0 = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    k = f0.size

    def projected(f: np.ndarray) -> np.ndarray:
        design = _design(t, f)
        coef, *_ = np.linalg.lstsq(design, data, rcond=None)
        return (data - design @ coef).ravel()

    step = 1.0 / (t[-1] - t[0])
    solution = least_squares(projected, f0, x_scale=np.full(k, 0.01 * step),
                             diff_step=np.full(k, 1e-6))
    f = solution.x
    design = _design(t, f)
    coef, *_ = np.linalg.lstsq(design, data, rcond=None)
    residual = data - design @ coef
    variance = float(np.mean(residual ** 2))
    sin_c, cos_c = coef[1:1 + k], coef[1 + k:]
    # Jacobian of the full model per column: d/df_k = 2π t (s_k cos − c_k sin); the other
    # parameters enter linearly through the design matrix.
    phase = 2.0 * np.pi * t[:, None] * f[None, :]
    blocks = []
    for column in range(data.shape[1]):
        dfreq = 2.0 * np.pi * t[:, None] * (sin_c[:, column] * np.cos(phase)
                                            - cos_c[:, column] * np.sin(phase))
        blocks.append(np.column_stack([dfreq, np.zeros((t.size, (2 * k + 1) * column)), design,
                                       np.zeros((t.size, (2 * k + 1)
                                                 * (data.shape[1] - 1 - column)))]))
    jac = np.vstack(blocks)
    covariance = variance * np.linalg.pinv(jac.T @ jac)
    # Phases referred to t = 0 of the caller's time axis.
    phase0 = np.arctan2(cos_c, sin_c) - 2.0 * np.pi * f[:, None] * float(np.mean(t_s))
    return SinusoidFit(f, np.sqrt(np.diag(covariance)[:k]), np.hypot(sin_c, cos_c),
                       np.angle(np.exp(1j * phase0)), coef[0], float(np.sqrt(variance)))


def dwell_mean(t_s: np.ndarray, x: np.ndarray, frequencies_hz: np.ndarray) -> np.ndarray:
    """Mean of a static dwell with sinusoids at known frequencies regressed out (m,).

    A plain mean keeps up to ``A / (π f T)`` of a sinusoid of amplitude ``A`` over a dwell ``T``
    that is not a whole number of its periods; this intercept does not. Only frequencies with at
    least one whole period in the dwell are regressed: over a shorter dwell a sinusoid and the
    constant are nearly collinear and the intercept would be worse than the plain mean.
    """
    t = np.asarray(t_s, dtype=float) - float(np.mean(t_s))
    data = np.asarray(x, dtype=float)
    f = np.asarray(frequencies_hz, dtype=float)
    f = f[f * (t[-1] - t[0]) >= 1.0] if t.size > 1 else f[:0]
    coef, *_ = np.linalg.lstsq(_design(t, f), data, rcond=None)
    return coef[0]

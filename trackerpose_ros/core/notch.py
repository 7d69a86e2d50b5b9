"""Vibration suppression: a notch cascade that passes slow motion without delay.

The paper's suppression (§4.4, "targeted filtering, e.g. notch filtering around dominant
frequencies"): a plain second-order notch ``N = 1 − P`` (``P`` the complementary peak filter,
scipy ``iirnotch`` / ``iirpeak``) delays slow signals by ``1 / (Q ω₀)`` — 1.6 ms at 5 Hz for
Q = 20, i.e. 0.7 mm for an SMR moving at 0.43 m/s. Here each frequency gets
``1 − P² = N · (1 + P)``: the same null at ``f₀`` (``P(f₀) = 1``), but ``P`` vanishes at DC, so
``1 − P²`` has zero group delay at DC and passes a ramp exactly; slow motion leaks in only
through the acceleration, ``≈ a / (Q ω₀)²``. Two biquads per frequency (:func:`notch_sos`).

scipy.signal is imported only where a cascade is designed: it costs ~0.4 s of a node's start-up,
and the environment compensator needs it only when its calibration has vibration frequencies.
"""

from __future__ import annotations

import numpy as np

from trackerpose_ros.core.params import check_shape


def notch_sos(frequencies_hz: np.ndarray, q_factor: float, sample_rate_hz: float) -> np.ndarray:
    """Second-order sections (2K, 6) of ``Π_k (1 − P_k²)`` (module docstring)."""
    from scipy import signal

    sections = []
    for f in np.atleast_1d(frequencies_hz):
        if not 0.0 < f < 0.5 * sample_rate_hz:
            raise ValueError(f'notch frequency {f!r} Hz must lie in (0, {0.5 * sample_rate_hz:g})'
                             ' Hz (below Nyquist)')
        b_notch, a = signal.iirnotch(f, q_factor, sample_rate_hz)
        b_peak, _ = signal.iirpeak(f, q_factor, sample_rate_hz)
        sections.append(np.concatenate([b_notch, a]))
        sections.append(np.concatenate([a + b_peak, a]))
    return np.array(sections)


def dc_group_delay_samples(section: np.ndarray) -> float:
    """Group delay at DC of one biquad ``[b0, b1, b2, 1, a1, a2]`` [samples].

    For ``H = B/A``, ``τ(0) = Σ k b_k / Σ b_k − Σ k a_k / Σ a_k``.
    """
    b, a = section[:3], section[3:]
    k = np.arange(3)
    return float(k @ b / b.sum() - k @ a / a.sum())


class NotchFilter:
    """The notch cascade on an m-channel stream, one sample at a time (direct form II transposed).

    The cascade is linear in ``(state, input)``, so one sample is one matrix product with the
    ``(2S + 1)²`` map built from the sections (2 states per section; ≈3 µs for 3 channels).

    Parameters
    ----------
    sos : ndarray (S, 6)
        Sections from :func:`notch_sos` (unit DC gain each).
    channels : int
        Number of channels filtered in parallel (3 for a point).
    """

    def __init__(self, sos: np.ndarray, channels: int = 3) -> None:
        self.sos = check_shape('sos', sos, (-1, 6))
        self.channels = channels
        self._delays = np.array([dc_group_delay_samples(s) for s in self.sos])
        n = 2 * len(self.sos)
        self._map = np.column_stack([self._cascade(e) for e in np.eye(n + 1)])
        # Rows: z1, z2 of each section, then the input sample.
        self._buffer = np.zeros((n + 1, channels))

    def _cascade(self, vector: np.ndarray) -> np.ndarray:
        """One DF2T step of every section: ``(states, input) -> (new states, output)``."""
        out = np.empty_like(vector)
        u = vector[-1]
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            z1, z2 = vector[2 * i], vector[2 * i + 1]
            y = b0 * u + z1
            out[2 * i] = b1 * u - a1 * y + z2
            out[2 * i + 1] = b2 * u - a2 * y
            u = y
        out[-1] = u
        return out

    @property
    def state(self) -> np.ndarray:
        """The section states (2S, m): ``z1, z2`` of each section."""
        return self._buffer[:-1]

    def reset(self, x: np.ndarray, velocity_per_sample: np.ndarray | None = None) -> None:
        """Start in the steady state of the ramp ``x + v·n`` that reached ``x`` at this sample.

        For a ramp input each section (unit DC gain) outputs the same ramp delayed by its DC
        group delay ``τ``; the DF2T states after sample ``n`` are then
        ``z₂ = b₂ x[n] − a₂ y[n]`` and ``z₁ = b₁ x[n] − a₁ y[n] + b₂ x[n−1] − a₂ y[n−1]``.
        """
        x_now = check_shape('x', x, (self.channels,))
        v = np.zeros(self.channels) if velocity_per_sample is None else check_shape(
            'velocity_per_sample', velocity_per_sample, (self.channels,))
        u_now, u_prev = x_now, x_now - v
        for i, (section, tau) in enumerate(zip(self.sos, self._delays, strict=True)):
            _, b1, b2, _, a1, a2 = section
            y_now, y_prev = u_now - v * tau, u_prev - v * tau
            self._buffer[2 * i + 1] = b2 * u_now - a2 * y_now
            self._buffer[2 * i] = b1 * u_now - a1 * y_now + b2 * u_prev - a2 * y_prev
            u_now, u_prev = y_now, y_prev

    def step(self, x: np.ndarray) -> np.ndarray:
        """Filter one sample (m,) and return the output (m,)."""
        self._buffer[-1] = x
        out = self._map @ self._buffer
        self._buffer[:-1] = out[:-1]
        return out[-1]

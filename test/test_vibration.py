"""Vibration identification and the group-delay-free notch filters."""

import numpy as np
import pytest
from scipy import signal

from trackerpose_ros.core.notch import NotchFilter, dc_group_delay_samples, notch_sos
from trackerpose_ros.core.vibration import dwell_mean, fit_sinusoids, welch_peaks

FS = 1000.0


def record(seconds=10.0, noise=10e-6, seed=0):
    t = np.arange(0.0, seconds, 1.0 / FS)
    rng = np.random.default_rng(seed)
    x = (12e-6 * np.sin(2 * np.pi * 5.0 * t + 0.3) + 4.5e-6 * np.sin(2 * np.pi * 12.0 * t + 1.1)
         + noise * rng.standard_normal(t.size))
    return t, x


def test_welch_finds_the_two_components_strongest_first():
    t, x = record()
    freqs, _ = welch_peaks(np.column_stack([x, 0.3 * x]), FS)
    assert len(freqs) == 2
    np.testing.assert_allclose(freqs, [5.0, 12.0], atol=0.05)


def test_welch_finds_nothing_in_white_noise():
    rng = np.random.default_rng(1)
    freqs, _ = welch_peaks(10e-6 * rng.standard_normal((10000, 3)), FS)
    assert freqs.size == 0


def test_sinusoid_fit_recovers_frequency_amplitude_phase_within_uncertainty():
    t, x = record()
    fit = fit_sinusoids(t, x, [5.02, 11.97])
    assert np.all(np.abs(fit.frequencies_hz - [5.0, 12.0]) <= 3 * fit.frequency_sigma_hz)
    # Cramér–Rao for one sinusoid in white noise: σ_f = √(6 / N) σ / (π A T), N = T·fs.
    n = t.size
    crlb = np.sqrt(6.0 / n) * 10e-6 / (np.pi * np.array([12e-6, 4.5e-6]) * 10.0)
    np.testing.assert_allclose(fit.frequency_sigma_hz, crlb, rtol=0.15)
    np.testing.assert_allclose(fit.amplitudes[:, 0], [12e-6, 4.5e-6], atol=3 * 10e-6
                               * np.sqrt(2 / n))
    # Phase at t = 0, 5 s before the record's centre: σ² = σ_centre² + (2π · 5 s · σ_f)².
    sigma_phase = np.hypot(10e-6 / (np.array([12e-6, 4.5e-6]) * np.sqrt(n / 2)),
                           2 * np.pi * 5.0 * crlb)
    assert np.all(np.abs(fit.phases_rad[:, 0] - [0.3, 1.1]) <= 3 * sigma_phase)


def test_dwell_mean_removes_a_partial_period_sinusoid():
    t = np.arange(0.0, 0.3, 1.0 / FS)
    x = 2.0 + 12e-6 * np.sin(2 * np.pi * 5.0 * t + 0.3)
    assert abs(np.mean(x) - 2.0) > 2e-6
    assert dwell_mean(t, x, [5.0]) == pytest.approx(2.0, abs=1e-12)
    # Shorter than one period: not regressed (the plain mean).
    short = t < 0.15
    assert dwell_mean(t[short], x[short], [5.0]) == pytest.approx(np.mean(x[short]), abs=1e-15)


def test_notch_nulls_its_frequencies_and_passes_dc():
    sos = notch_sos([5.0, 12.0], 20.0, FS)
    f, h = signal.sosfreqz(sos, worN=[0.0, 5.0, 12.0], fs=FS)
    np.testing.assert_allclose(np.abs(h), [1.0, 0.0, 0.0], atol=1e-9)


def test_dc_group_delay_matches_scipy():
    for section in notch_sos([5.0], 20.0, FS):
        _, delay = signal.group_delay((section[:3], section[3:]), w=[1e-6], fs=FS)
        assert dc_group_delay_samples(section) == pytest.approx(delay[0], rel=1e-6, abs=1e-9)


def test_notch_passes_a_ramp_without_delay_where_a_plain_notch_lags():
    n = np.arange(12000)
    ramp = 4.0 + 0.4e-3 * n  # 0.4 m/s at 1 kHz; the plain notch settles in ≈ Q/(π f0) = 1.3 s
    x = np.column_stack([ramp, ramp, ramp])
    filt = NotchFilter(notch_sos([5.0], 20.0, FS))
    filt.reset(x[0], np.full(3, 0.4e-3))
    y = np.array([filt.step(xi) for xi in x[1:]])
    np.testing.assert_allclose(y, x[1:], rtol=0, atol=1e-9)
    # The plain second-order notch delays a ramp by 1 / (Q ω0) (≈1.59 samples here).
    b, a = signal.iirnotch(5.0, 20.0, FS)
    plain = signal.lfilter(b, a, ramp, zi=signal.lfilter_zi(b, a) * ramp[0])[0]
    lag = (ramp[-1] - plain[-1]) / 0.4e-3
    assert lag == pytest.approx(FS / (20.0 * 2 * np.pi * 5.0), rel=0.02)


def test_notch_filter_matches_scipy_sosfilt():
    sos = notch_sos([5.0, 12.0], 20.0, FS)
    x = np.random.default_rng(2).standard_normal((500, 3))
    filt = NotchFilter(sos)
    ours = np.array([filt.step(xi) for xi in x])
    np.testing.assert_allclose(ours, signal.sosfilt(sos, x, axis=0), atol=1e-12)
    # Steady state for a constant: scipy's sosfilt_zi.
    filt.reset(np.array([1.0, 2.0, 3.0]))
    zi = signal.sosfilt_zi(sos)
    np.testing.assert_allclose(filt.state.reshape(len(sos), 2, 3),
                               zi[:, :, None] * np.array([1.0, 2.0, 3.0]), atol=1e-12)


def test_notch_suppresses_vibration_on_a_moving_target():
    t, vib = record(seconds=8.0, noise=0.0)
    motion = 0.3 * np.sin(2 * np.pi * 0.2 * t)  # 0.38 m/s peak, 0.47 m/s² peak
    filt = NotchFilter(notch_sos([5.0, 12.0], 20.0, FS), channels=1)
    filt.reset(np.array([motion[0] + vib[0]]), np.array([motion[1] - motion[0]]))
    out = np.array([filt.step([m + v])[0] for m, v in zip(motion[1:], vib[1:], strict=True)])
    # The double poles of 1 − P² settle as (t/τ) e^(−t/τ), τ = Q/(π f0) = 1.3 s: 0.9 µm of the
    # 12 µm after 5 s. Leakage of the motion ≈ a / (Q ω0)² ≤ 0.47 / 628² = 1.2 µm.
    settled = t[1:] > 5.0
    residual = out[settled] - motion[1:][settled]
    assert np.max(np.abs(residual)) < 2.5e-6

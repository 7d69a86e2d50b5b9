"""PSD optics, photocurrents, front end and ADC, alone and through the FPGA centroid."""

import dataclasses
import math

import numpy as np
import pytest

from trackerpose_ros.core.centroid import CentroidParams, centroid
from trackerpose_ros.core.psd import (
    PsdAdc,
    PsdParams,
    adc_codes,
    ambient_current_a,
    channel_calibration,
    electrode_currents_a,
    quantise_rows,
    signal_current_a,
    spot_position_m,
)

LSB_V = 2.0 / 4096
# Quantisation-limited ADC, no analogue noise: the chain is deterministic.
NOISE_FREE = dict(noise_bandwidth_hz=0.0, adc_snr_db=74.01)


def hand_calibration(p):
    """channel_offsets [codes] and channel_gains that undo p's front end, from its parameters."""
    mismatch = np.array(p.channel_gain_mismatch)
    dark_v = p.transimpedance_v_per_a * (1 + mismatch) * p.dark_current_a / 4
    offsets = (np.array(p.channel_offsets_v) + dark_v) / (p.adc_span_v / 4096)
    return CentroidParams(channel_offsets=tuple(offsets), channel_gains=tuple(1 / (1 + mismatch)))


def spot_reading(adc, spot_m, illuminance_lx=0.0, params=None):
    """Centroid (x, y, z) of one block for a spot displacement (offset = spot / 2, gain 1)."""
    return centroid(adc.block(np.asarray(spot_m) / 2, illuminance_lx), params or CentroidParams())


def quantisation_bound_m(spot_m, p, centroid_params):
    """|δx|, |δy| for ±½ code per channel mean: first-order sum of |∂x/∂C_i| · ½ · gain_i."""
    x, y = spot_m
    half = p.effective_length_m / 2
    s_codes = signal_current_a(p) * p.transimpedance_v_per_a / (p.adc_span_v / 4096)
    sign_x, sign_y = np.array([-1, 1, 1, -1]), np.array([-1, 1, -1, 1])
    gains = np.array(centroid_params.channel_gains)
    bound_x = half / s_codes * np.sum(np.abs(sign_x - x / half) * 0.5 * gains)
    bound_y = half / s_codes * np.sum(np.abs(sign_y - y / half) * 0.5 * gains)
    return 1.01 * bound_x, 1.01 * bound_y


def test_spot_is_twice_the_offset_times_the_receiver_gain():
    p = PsdParams(nonlinearity=0.0, receiver_gain=1.5)
    np.testing.assert_allclose(spot_position_m(np.array([1e-3, -2e-3]), p), [3e-3, -6e-3],
                               rtol=1e-12)


def test_z_misalignment_shifts_y_by_z_tan_tilt_and_leaves_x():
    p = PsdParams(nonlinearity=0.0, z_offset_m=0.01, tilt_rad=0.005)
    np.testing.assert_allclose(spot_position_m(np.array([2e-4, 1e-4]), p),
                               [4e-4, 2e-4 + 0.01 * math.tan(0.005)], rtol=1e-12)


def test_pin_cushion_distortion_grows_with_the_square_of_the_radius():
    p = PsdParams(nonlinearity=0.008, tilt_rad=0.0)
    for radius_m in (1e-3, 4e-3, 8e-3):
        s = spot_position_m(np.array([radius_m / 2, 0.0]), p)
        np.testing.assert_allclose(s[0] / radius_m - 1, 0.008 * (radius_m / 8e-3) ** 2,
                                   rtol=1e-9)


def test_electrode_currents_are_the_bilinear_corner_split_plus_equal_shares():
    p = PsdParams()
    x, y, signal, ambient = 3e-3, -1.5e-3, 40e-6, 2e-6
    u, w = x / 0.01, y / 0.01
    share = (ambient + p.dark_current_a) / 4
    expected = share + signal / 4 * np.array([(1 - u) * (1 - w), (1 + u) * (1 + w),
                                              (1 + u) * (1 - w), (1 - u) * (1 + w)])
    currents = electrode_currents_a(np.array([x, y]), signal, ambient, p)
    np.testing.assert_allclose(currents, expected, rtol=1e-12)
    np.testing.assert_allclose(currents.sum(), signal + ambient + p.dark_current_a, rtol=1e-12)


def test_spot_at_the_x2_corner_puts_the_whole_signal_on_x2():
    p = PsdParams(dark_current_a=0.0)
    currents = electrode_currents_a(np.array([0.01, 0.01]), 40e-6, 0.0, p)
    np.testing.assert_allclose(currents, [0.0, 40e-6, 0.0, 0.0], atol=1e-18)


def test_spot_off_the_detector_leaves_only_ambient_and_dark_current():
    p = PsdParams()
    currents = electrode_currents_a(np.array([0.0101, 0.0]), 40e-6, 2e-6, p)
    np.testing.assert_allclose(currents, np.full(4, (2e-6 + p.dark_current_a) / 4), rtol=1e-12)


def test_saturation_caps_the_total_and_keeps_the_split():
    p = PsdParams(dark_current_a=0.0)
    spot = np.array([2e-3, 1e-3])
    weak = electrode_currents_a(spot, 40e-6, 0.0, p)
    strong = electrode_currents_a(spot, 2e-3, 0.0, p)
    np.testing.assert_allclose(strong.sum(), 0.5e-3, rtol=1e-12)
    np.testing.assert_allclose(strong / strong.sum(), weak / weak.sum(), rtol=1e-6)


def test_filter_passes_the_laser_and_blocks_most_ambient_light():
    bare, filtered = PsdParams(interference_filter=False), PsdParams(interference_filter=True)
    np.testing.assert_allclose(signal_current_a(bare), 100e-6 * 0.42, rtol=1e-12)
    np.testing.assert_allclose(signal_current_a(filtered), 100e-6 * 0.42 * 0.9, rtol=1e-12)
    # 1000 lx · 2e-3 A/(lx·m²) · (20 mm)² · 1e-3 coupling = 0.8 µA; the filter passes 2 %.
    np.testing.assert_allclose(ambient_current_a(1000.0, bare), 0.8e-6, rtol=1e-12)
    np.testing.assert_allclose(ambient_current_a(1000.0, filtered), 0.016e-6, rtol=1e-12)
    with pytest.raises(ValueError, match='illuminance_lx'):
        ambient_current_a(-1.0, bare)


def test_adc_quantises_to_the_nearest_code_and_clips_to_12_bits():
    p = PsdParams(**NOISE_FREE)
    codes = adc_codes(np.array([-0.1, 0.5, 1.0 + 0.4 * LSB_V, 2.5]), p,
                      np.random.default_rng(0), 8)
    assert codes.dtype == np.uint16 and codes.shape == (4, 8)
    np.testing.assert_array_equal(codes, np.repeat([[0], [1024], [2048], [4095]], 8, axis=1))


def test_adc_noise_reaches_the_specified_snr():
    p = PsdParams(adc_snr_db=60.0)
    codes = adc_codes(np.full(4, 1.0), p, np.random.default_rng(1), 20000)
    # Full-scale sine: 2 V p-p → 2/(2√2) V rms; 60 dB below it, in codes.
    expected_rms = 2 / (2 * math.sqrt(2)) * 1e-3 / LSB_V
    np.testing.assert_allclose(codes.std(axis=1), expected_rms, rtol=0.03)


def test_channel_calibration_matches_the_front_end_parameters():
    p = PsdParams()
    offsets, gains = channel_calibration(p)
    hand = hand_calibration(p)
    np.testing.assert_allclose(offsets, hand.channel_offsets, rtol=1e-12)
    np.testing.assert_allclose(gains, hand.channel_gains, rtol=1e-12)


@pytest.mark.parametrize('spot_m', [(0.0, 0.0), (0.9e-3, -0.9e-3), (-4e-3, 2.5e-3),
                                    (8e-3, 8e-3)])
def test_noise_free_chain_recovers_the_spot_within_the_quantisation_bound(spot_m):
    p = PsdParams(nonlinearity=0.0, **NOISE_FREE)
    params = hand_calibration(p)
    x_m, y_m, _ = spot_reading(PsdAdc(p, np.random.default_rng(0)), spot_m, 0.0, params)
    bound_x, bound_y = quantisation_bound_m(spot_m, p, params)
    assert abs(x_m - spot_m[0]) <= bound_x
    assert abs(y_m - spot_m[1]) <= bound_y


@pytest.mark.parametrize('axis', [0, 1])
@pytest.mark.parametrize('direction', [1.0, -1.0])
def test_chain_is_linear_within_0p9_mm_per_direction(axis, direction):
    """Paper Table 2: 0.1 mm steps, a fit per direction, slope ≈ 1, R² 0.998–0.999."""
    adc = PsdAdc(PsdParams(), np.random.default_rng(11))
    steps_m = direction * np.arange(10) * 0.1e-3
    readings = []
    for step in steps_m:
        spot = np.zeros(2)
        spot[axis] = step
        readings.append(spot_reading(adc, spot, 500.0)[axis])
    slope, intercept = np.polyfit(steps_m, readings, 1)
    residual = np.asarray(readings) - (slope * steps_m + intercept)
    r2 = 1 - residual.var() / np.var(readings)
    assert abs(slope - 1) < 0.02
    assert r2 >= 0.998


@pytest.mark.parametrize('direction', [(1, 0), (-1, 0), (0, 1), (0, -1)])
def test_nonlinearity_is_0p8_percent_at_the_edge_of_the_specified_zone(direction):
    p = PsdParams(tilt_rad=0.0, **NOISE_FREE)
    spot_m = 8e-3 * np.array(direction, dtype=float)
    x_m, y_m, _ = spot_reading(PsdAdc(p, np.random.default_rng(0)), spot_m, 0.0,
                               hand_calibration(p))
    error = np.array([x_m, y_m]) - spot_m
    # ±0.8 % of the position: +64 µm at +8 mm, −64 µm at −8 mm (quantisation ≈ 7 µm).
    np.testing.assert_allclose(error, 0.008 * spot_m, atol=8e-6)


def test_nonlinearity_is_negligible_within_0p9_mm():
    p = PsdParams(tilt_rad=0.0, **NOISE_FREE)
    x_m, _, _ = spot_reading(PsdAdc(p, np.random.default_rng(0)), (0.9e-3, 0.0), 0.0,
                             hand_calibration(p))
    # 0.8 % · (0.9/8)² ≈ 1e-4 relative: 0.09 µm, below the ≈2 µm quantisation bound.
    assert abs(x_m - 0.9e-3) < 2.5e-6


def repeatability_m(filter_fitted, illuminance_lx, blocks=1500):
    p = PsdParams(interference_filter=filter_fitted)
    adc = PsdAdc(p, np.random.default_rng(5))
    xs = [spot_reading(adc, (0.5e-3, 0.0), illuminance_lx)[0] for _ in range(blocks)]
    return float(np.std(xs))


def test_block_noise_is_near_the_s1880_position_resolution():
    assert 0.75e-6 < repeatability_m(True, 0.0) < 3e-6


def test_interference_filter_improves_repeatability_under_ambient_light_at_least_5x():
    without, with_filter = repeatability_m(False, 1000.0), repeatability_m(True, 1000.0)
    assert without / with_filter >= 5.0


def test_unfiltered_ambient_light_pulls_the_reading_towards_the_centre():
    p = PsdParams(interference_filter=False, nonlinearity=0.0, ambient_fluctuation=0.0,
                  **NOISE_FREE)
    x_m, _, _ = spot_reading(PsdAdc(p, np.random.default_rng(0)), (4e-3, 0.0), 5000.0,
                             hand_calibration(p))
    signal, ambient = signal_current_a(p), ambient_current_a(5000.0, p)
    np.testing.assert_allclose(x_m, 4e-3 * signal / (signal + ambient), atol=3e-6)


@pytest.mark.parametrize('filter_fitted', [False, True])
def test_spot_beyond_the_detector_loses_lock(filter_fitted):
    adc = PsdAdc(PsdParams(interference_filter=filter_fitted), np.random.default_rng(3))
    params = CentroidParams()
    x_m, y_m, z = spot_reading(adc, (10.5e-3, 0.0), 5000.0)
    assert z < params.lock_threshold and math.isnan(x_m) and math.isnan(y_m)
    x_m, _, z = spot_reading(adc, (9.5e-3, 0.0), 5000.0)
    assert z > params.lock_threshold and math.isfinite(x_m)


def test_occluded_beam_leaves_ambient_only_and_loses_lock():
    adc = PsdAdc(PsdParams(interference_filter=False), np.random.default_rng(4))
    x_m, _, z = centroid(adc.block(np.zeros(2), 5000.0, beam_present=False), CentroidParams())
    assert z < CentroidParams().lock_threshold and math.isnan(x_m)


def test_block_shape_dtype_and_reproducibility():
    p = PsdParams(samples_per_trigger=32)
    first = PsdAdc(p, np.random.default_rng(9)).block(np.array([1e-4, 2e-4]), 300.0)
    again = PsdAdc(p, np.random.default_rng(9)).block(np.array([1e-4, 2e-4]), 300.0)
    other = PsdAdc(p, np.random.default_rng(10)).block(np.array([1e-4, 2e-4]), 300.0)
    assert first.dtype == np.uint16 and first.shape == (4, 32)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_the_rows_on_python_floats_are_numpys_rint_and_clip_code_for_code():
    """quantise_rows (the per-trigger path) against the array formula, with means and sigmas
    that reach past both ends of the range and means on exact half codes (ties to even)."""
    rng = np.random.default_rng(3)
    n = 500
    means = np.array([2.5, 4094.5, 1200.25, -3.0, 0.49999999999999994, 0.5, 1.5, 4095.0])
    sigmas = np.array([0.0, 3.0, 40.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    z = rng.standard_normal((8, n))
    expected = np.clip(np.rint(z * sigmas[:, None] + means[:, None]), 0, 4095).astype(np.uint16)
    rows = [row for first in (0, 4) for row in quantise_rows(
        means[first:first + 4].tolist(), sigmas[first:first + 4].tolist(),
        z[first:first + 4].ravel().tolist(), n)]
    np.testing.assert_array_equal(np.array(rows, dtype=np.uint16), expected)
    assert rows[0] == [2] * n   # 2.5 rounds to the even code
    assert 0 in rows[3] and 4095 in rows[1]
    assert [row[0] for row in rows[4:]] == [0, 0, 2, 4095]   # just below ½, ½, 1.5, the top


def test_block_rows_are_the_block():
    p = PsdParams(samples_per_trigger=16)
    rows = PsdAdc(p, np.random.default_rng(4)).block_rows(1e-4, -2e-4, 800.0)
    block = PsdAdc(p, np.random.default_rng(4)).block(np.array([1e-4, -2e-4]), 800.0)
    assert all(type(code) is int for row in rows for code in row)
    np.testing.assert_array_equal(np.array(rows), block)


def test_params_name_the_field_of_a_bad_value():
    with pytest.raises(ValueError, match='channel_offsets_v.*4 elements'):
        PsdParams(channel_offsets_v=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r'return_power_w \[W\]'):
        PsdParams(return_power_w=-1e-6)
    with pytest.raises(ValueError, match='interference_filter must be true or false'):
        PsdParams(interference_filter=1)
    with pytest.raises(ValueError, match='offset_m must have shape'):
        spot_position_m(np.zeros(3), PsdParams())


def test_params_are_replaceable_field_by_field():
    p = dataclasses.replace(PsdParams(), samples_per_trigger=8)
    assert PsdAdc(p, np.random.default_rng(0)).block(np.zeros(2), 0.0).shape == (4, 8)

"""FPGA centroid: the CONTRACT.md conversion, channel correction, affine calibration, lock."""

import math

import numpy as np
import pytest

from trackerpose_ros.core.centroid import CentroidParams, FpgaCentroid, centroid

L_M = 0.020
# Hand-made front end for the synthetic spots: 40 µA total, 40 kΩ, 2 V over 4096 codes.
TOTAL_CURRENT_A = 40e-6
GAIN_V_PER_A = 40e3
LSB_V = 2.0 / 4096


def bilinear_currents(x_m, y_m, total_a):
    """Corner electrodes X1 (−,−), X2 (+,+), Y1 (+,−), Y2 (−,+) share the current bilinearly."""
    u, w = 2 * x_m / L_M, 2 * y_m / L_M
    return total_a / 4 * np.array([(1 - u) * (1 - w), (1 + u) * (1 + w),
                                   (1 + u) * (1 - w), (1 - u) * (1 + w)])


def dithered_block(target_codes, n):
    """n integer samples per channel whose mean is the target to within 1/(2n) code."""
    block = np.empty((4, n), dtype=np.uint16)
    for row, target in enumerate(target_codes):
        low = math.floor(target)
        high_count = round((target - low) * n)
        block[row] = [low + 1] * high_count + [low] * (n - high_count)
    return block


def contract_formula(means, length_m):
    x1, x2, y1, y2 = means
    s = x1 + x2 + y1 + y2
    return (length_m / 2 * ((x2 + y1) - (x1 + y2)) / s,
            length_m / 2 * ((x2 + y2) - (x1 + y1)) / s, s / (4 * 4095))


@pytest.mark.parametrize('spot_m', [(0.0, 0.0), (0.9e-3, -0.4e-3), (-3e-3, 2e-3),
                                    (7.5e-3, 6e-3)])
def test_synthesised_spot_is_recovered_to_well_below_a_micrometre(spot_m):
    codes = bilinear_currents(*spot_m, TOTAL_CURRENT_A) * GAIN_V_PER_A / LSB_V
    block = dithered_block(codes, 256)
    x_m, y_m, z = centroid(block, CentroidParams())
    np.testing.assert_allclose([x_m, y_m], spot_m, rtol=0, atol=0.1e-6)
    np.testing.assert_allclose(z, codes.sum() / (4 * 4095), rtol=1e-3)


def test_centroid_is_the_contract_formula_on_the_channel_means():
    block = np.array([[812, 815, 810, 813], [1420, 1418, 1421, 1419],
                      [990, 993, 991, 992], [604, 601, 603, 602]], dtype=np.uint16)
    expected = contract_formula(block.mean(axis=1), 0.020)
    np.testing.assert_allclose(centroid(block, CentroidParams()), expected, rtol=1e-12,
                               atol=1e-15)


def test_offsets_gains_and_affine_calibration_are_applied_as_specified():
    block = np.array([[500] * 8, [900] * 8, [700] * 8, [600] * 8], dtype=np.uint16)
    params = CentroidParams(effective_length=0.018, channel_offsets=(10, 20, 30, 40),
                            channel_gains=(1.1, 0.9, 1.0, 1.2), affine_a_x=1.02,
                            affine_b_x=-5e-6, affine_a_y=0.97, affine_b_y=3e-6)
    x1, x2, y1, y2 = (490 * 1.1, 880 * 0.9, 670 * 1.0, 560 * 1.2)
    s = x1 + x2 + y1 + y2
    x = 0.009 * ((x2 + y1) - (x1 + y2)) / s
    y = 0.009 * ((x2 + y2) - (x1 + y1)) / s
    np.testing.assert_allclose(centroid(block, params),
                               (1.02 * x - 5e-6, 0.97 * y + 3e-6, s / 16380), rtol=1e-12)


def test_position_is_nan_below_the_lock_threshold_and_finite_above():
    params = CentroidParams(lock_threshold=0.05)
    # S = 4 · 204 = 816 codes → z = 0.0498; one code more per channel → z = 0.0500.
    dim = np.full((4, 16), 204, dtype=np.uint16)
    x_m, y_m, z = centroid(dim, params)
    assert math.isnan(x_m) and math.isnan(y_m)
    np.testing.assert_allclose(z, 816 / 16380, rtol=1e-12)
    x_m, y_m, z = centroid(dim + 1, params)
    assert z >= 0.05
    np.testing.assert_allclose([x_m, y_m], [0.0, 0.0], atol=1e-15)


def test_zero_signal_is_unlocked_even_with_zero_threshold():
    x_m, y_m, z = centroid(np.zeros((4, 4), dtype=np.uint16), CentroidParams(lock_threshold=0.0))
    assert math.isnan(x_m) and math.isnan(y_m) and z == 0.0


def test_full_scale_on_every_channel_gives_unit_total_signal():
    _, _, z = centroid(np.full((4, 3), 4095, dtype=np.uint16), CentroidParams())
    assert z == 1.0


def test_process_equals_the_pure_function():
    rng = np.random.default_rng(7)
    block = rng.integers(600, 1400, size=(4, 16)).astype(np.uint16)
    params = CentroidParams(channel_offsets=(3, 4, 5, 6))
    assert FpgaCentroid(params).process(block) == centroid(block, params)


def test_rows_give_the_block_centroid_to_the_last_bit():
    """The runner's path (Python int rows) and the node's (uint16 array) over many blocks."""
    rng = np.random.default_rng(11)
    params = CentroidParams(channel_offsets=(3.5, 4.0, 5.0, 6.25),
                            channel_gains=(1.01, 0.99, 1.0, 1.003))
    for _ in range(300):
        block = rng.integers(0, 4096, size=(4, 16)).astype(np.uint16)
        rows = block.tolist()
        assert FpgaCentroid(params).process_rows(rows) == centroid(block, params)


def test_process_rows_rejects_rows_that_are_not_a_block():
    with pytest.raises(ValueError, match='4 equal, non-empty rows'):
        FpgaCentroid(CentroidParams()).process_rows([[1, 2]] * 3)
    with pytest.raises(ValueError, match='4 equal, non-empty rows'):
        FpgaCentroid(CentroidParams()).process_rows([[1, 2], [1, 2], [1], [1, 2]])


@pytest.mark.parametrize(('block', 'match'), [
    (np.zeros((3, 16), dtype=np.uint16), r'shape \(4, n\).*got shape \(3, 16\)'),
    (np.zeros(64, dtype=np.uint16), r'shape \(4, n\).*got shape \(64,\)'),
    (np.zeros((4, 16, 1), dtype=np.uint16), r'got shape \(4, 16, 1\)'),
    (np.zeros((4, 0), dtype=np.uint16), 'empty'),
    (np.zeros((4, 16)), 'integer codes.*float64'),
    (np.full((4, 16), 5000, dtype=np.int32), r'0\.\.4095'),
])
def test_process_rejects_malformed_blocks(block, match):
    with pytest.raises(ValueError, match=match):
        FpgaCentroid(CentroidParams()).process(block)


def test_params_name_the_field_of_a_bad_value():
    with pytest.raises(ValueError, match='channel_offsets.*4 elements'):
        CentroidParams(channel_offsets=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r'lock_threshold.*\[0, 1\]'):
        CentroidParams(lock_threshold=1.5)
    with pytest.raises(ValueError, match=r'effective_length \[m\]'):
        CentroidParams(effective_length=-0.02)

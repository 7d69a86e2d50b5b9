"""Emulated systematic errors: defaults change nothing; each error as its closed form says."""

import numpy as np
import pytest

from trackerpose_ros.core.centroid import CentroidParams, FpgaCentroid
from trackerpose_ros.core.clock import RigTiming
from trackerpose_ros.core.devices import PsdDevice, TrackerDevice
from trackerpose_ros.core.environment import EnvironmentParams
from trackerpose_ros.core.error_models import (
    ErrorParams,
    SystematicErrors,
    instrument_pose,
    sample_sphere_deviation_m,
    vibration,
)
from trackerpose_ros.core.psd import (
    PsdParams,
    ambient_current_a,
    channel_calibration,
    signal_current_a,
)
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.scenario import Scenario, ScenarioParams
from trackerpose_ros.core.spherical import cartesian_to_spherical
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams

P_TRACKER = np.array([3.6, 0.4, -0.9])


def rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_defaults_leave_the_measured_point_and_readings_unchanged():
    scenario = Scenario(ScenarioParams())
    for tau in (0.0, 0.37, 2.5):
        assert scenario.instrument_target_m(tau) is scenario.smr_position(tau)
    assert np.all(scenario.errors.encoder_bias_rad == 0.0)
    assert scenario.errors.sphere_deviation_m == 0.0
    assert scenario.errors.ambient_offset_hv(2000.0, PsdParams()) == (0.0, 0.0)


def test_sphere_deviation_is_drawn_once_per_trial_from_the_seed():
    errors = ErrorParams(sphere_deviation_mean_m=30e-6, sphere_deviation_sigma_m=10e-6)
    params = ScenarioParams(timing=RigTiming(seed=7), errors=errors)
    first, again = Scenario(params), Scenario(params)
    assert first.errors.sphere_deviation_m == again.errors.sphere_deviation_m
    # Constant within the trial: the optical centre is δ further along the line of sight.
    for tau in (0.0, 1.0, 4.0):
        p = first.smr_position(tau)
        shift = first.instrument_target_m(tau) - p
        np.testing.assert_allclose(shift, first.errors.sphere_deviation_m * p / np.linalg.norm(p),
                                   rtol=1e-9, atol=1e-15)
    # Over trials (seeds) the manufacturing distribution N(30 µm, 10 µm).
    draws = np.array([sample_sphere_deviation_m(errors, block_rng(s, 'target_sphere'))
                      for s in range(4000)])
    assert abs(draws.mean() - 30e-6) < 4 * 10e-6 / np.sqrt(draws.size)
    assert abs(draws.std() - 10e-6) < 4 * 10e-6 / np.sqrt(2 * draws.size)


def test_base_misalignment_maps_tracker_points_into_the_instrument_frame():
    yaw, t = 2e-4, np.array([3e-4, -1e-4, 2e-4])
    errors = SystematicErrors(ErrorParams(base_rotation_rad=(0.0, 0.0, yaw),
                                          base_translation_m=tuple(t)),
                              np.random.default_rng(0))
    np.testing.assert_allclose(errors.instrument_target_m(P_TRACKER, 0.0),
                               rz(-yaw) @ (P_TRACKER - t), rtol=0, atol=1e-15)


def test_vibration_is_the_sum_of_the_configured_sinusoids():
    params = ErrorParams(vibration_frequencies_hz=(5.0, 12.0),
                         vibration_amplitudes_m=(8e-6, 3e-6),
                         vibration_tilt_amplitudes_rad=(2e-6, 1e-6),
                         vibration_phases_rad=(0.3, 1.1), vibration_direction=(0.0, 0.0, 0.5),
                         vibration_tilt_axis=(0.0, 0.7, 0.0))
    tau = np.linspace(0.0, 1.0, 101)
    shift, tilt = vibration(params, tau)
    wave5, wave12 = np.sin(2 * np.pi * 5 * tau + 0.3), np.sin(2 * np.pi * 12 * tau + 1.1)
    np.testing.assert_allclose(shift[:, 2], 8e-6 * wave5 + 3e-6 * wave12, rtol=0, atol=1e-18)
    np.testing.assert_allclose(tilt[:, 1], 2e-6 * wave5 + 1e-6 * wave12, rtol=0, atol=1e-18)
    assert np.all(shift[:, :2] == 0.0) and np.all(tilt[:, [0, 2]] == 0.0)


def test_vibration_moves_the_apparent_target_by_minus_shift_and_tilt():
    params = ErrorParams(vibration_frequencies_hz=(5.0,), vibration_amplitudes_m=(8e-6,),
                         vibration_tilt_amplitudes_rad=(3e-6,), vibration_phases_rad=(0.0,),
                         vibration_tilt_axis=(0.0, 1.0, 0.0))
    errors = SystematicErrors(params, np.random.default_rng(0))
    tau = 0.05  # quarter period: sin = 1
    theta = np.array([0.0, 3e-6, 0.0])
    # Small angles: p_i = R_vᵀ (p − v) ≈ p − v − θ × p; the second-order terms θ²|p| and θ|v|
    # are below 1e-10 m.
    expected = P_TRACKER - np.array([0.0, 0.0, 8e-6]) - np.cross(theta, P_TRACKER)
    np.testing.assert_allclose(errors.instrument_target_m(P_TRACKER, tau), expected, rtol=0,
                               atol=1e-10)
    rotation, _ = instrument_pose(params, tau)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-15)


def test_encoder_bias_offsets_the_encoder_readings():
    bias = (40e-6, -25e-6)
    errors = ErrorParams(encoder_bias_azimuth_rad=bias[0], encoder_bias_elevation_rad=bias[1])
    scenario = Scenario(ScenarioParams(errors=errors))
    quiet = TrackerHeadParams(encoder_noise_azimuth_rad=0.0, encoder_noise_elevation_rad=0.0,
                              ideal_noise_rad=0.0, distance_noise_m=0.0)
    device = TrackerDevice(scenario, quiet, TrackerModeParams(), np.random.default_rng(0))
    for k in range(1, 4):
        sample = device.trigger(k * 1e-3, 1e-3, np.zeros(2))
        count = 2 * np.pi / 2 ** quiet.encoder_resolution_bits
        np.testing.assert_allclose(sample.encoder_angles_rad - sample.true_angles_rad, bias,
                                   rtol=0, atol=0.5 * count + 1e-15)


def test_ambient_centroid_shifts_the_reading_by_the_current_ratio():
    centroid = np.array([2e-3, -1e-3])
    psd = PsdParams(interference_filter=False)
    offsets, gains = channel_calibration(psd)
    fpga = FpgaCentroid(CentroidParams(channel_offsets=offsets, channel_gains=gains))
    environment = EnvironmentParams(illuminance_lx=3000.0)

    def mean_spot(errors):
        scenario = Scenario(ScenarioParams(environment=environment, errors=errors))
        device = PsdDevice(scenario, psd, np.random.default_rng(3))
        _, az, el = cartesian_to_spherical(scenario.smr_position(0.0))
        spots = [fpga.process(device.block(0.0, np.array([az, el]))[0])[:2] for _ in range(400)]
        return np.mean(spots, axis=0)

    shift = mean_spot(ErrorParams(ambient_centroid_m=tuple(centroid))) - mean_spot(ErrorParams())
    ratio = ambient_current_a(3000.0, psd) / signal_current_a(psd)
    # Same seed for both: the noise cancels in the difference; 12-bit quantisation remains.
    np.testing.assert_allclose(shift, centroid * ratio / (1.0 + ratio), rtol=0.02)


@pytest.mark.parametrize('fields, match', [
    (dict(vibration_amplitudes_m=(1e-6,)), 'one value per vibration frequency'),
    (dict(vibration_direction=(0.0, 0.0, 0.0)), 'vibration_direction'),
    (dict(encoder_bias_azimuth_rad=0.5), 'encoder_bias_azimuth_rad'),
])
def test_invalid_error_parameters_name_the_field(fields, match):
    with pytest.raises(ValueError, match=match):
        ErrorParams(**fields)


def test_the_per_sample_pose_equals_the_scipy_composition():
    params = ErrorParams(base_rotation_rad=(1e-4, 2e-4, -3e-4), base_translation_m=(1e-4, 0, 2e-4),
                         vibration_amplitudes_m=(5e-6, 2e-6),
                         vibration_tilt_amplitudes_rad=(2e-6, 7e-7),
                         vibration_phases_rad=(0.3, 1.1), vibration_tilt_axis=(0.3, -1.0, 0.2))
    errors = SystematicErrors(params, np.random.default_rng(0))
    for tau in (0.013, 0.4, 2.71):
        for fast, reference in zip(errors.instrument_pose(tau), instrument_pose(params, tau),
                                   strict=True):
            np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-15)

"""The environment compensator block: index correction, calibrated corrections, bad readings."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import trackerpose_ros.core.compensation as compensation
from trackerpose_ros.calibration.files import load_calibration, save_calibration
from trackerpose_ros.config import (
    apply_scenario,
    apply_set,
    default_config_path,
    load_rig_config,
)
from trackerpose_ros.core.compensation import (
    Calibration,
    CompensatorParams,
    CoordinateCalibration,
    EnvironmentCompensator,
    IlluminationCalibration,
    IndexRegressionCalibration,
    SphereCalibration,
    VibrationCalibration,
)
from trackerpose_ros.core.environment import air_state
from trackerpose_ros.core.error_models import ErrorParams, SystematicErrors
from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_GROUP_INDEX,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_group_index,
    ciddor_index,
    edlen_index,
)
from trackerpose_ros.core.spherical import beam_basis, cartesian_to_spherical
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params

AIR = ('temperature', 'pressure', 'humidity')


def with_air(compensator, stamp_s, temperature_c, pressure_pa, humidity):
    for quantity, value in zip(AIR, (temperature_c, pressure_pa, humidity), strict=True):
        compensator.set_reading(quantity, stamp_s, value)


@pytest.mark.parametrize('temperature_c', [0.0, 20.0, 40.0])
@pytest.mark.parametrize('pressure_pa', [90e3, 101325.0, 105e3])
@pytest.mark.parametrize('humidity', [0.1, 0.9])
def test_without_calibration_only_the_distance_changes_by_n0_over_ciddor(temperature_c,
                                                                        pressure_pa, humidity):
    compensator = EnvironmentCompensator(CompensatorParams())
    with_air(compensator, 0.0, temperature_c, pressure_pa, humidity)
    raw = (7.3, 0.41, -0.23)
    point = compensator.compensate(0.001, *raw)
    n = ciddor_index(HENE_VACUUM_WAVELENGTH_M, temperature_c, pressure_pa, humidity, 450.0)
    length, az, el = cartesian_to_spherical(point)
    assert abs(length / raw[0] - NOMINAL_REFRACTIVE_INDEX / n) < 2e-8
    assert (az, el) == pytest.approx(raw[1:], abs=1e-15)


@pytest.mark.parametrize('params, nominal, index', [
    (CompensatorParams(index_model='edlen'), NOMINAL_REFRACTIVE_INDEX,
     lambda t, p, h: edlen_index(HENE_VACUUM_WAVELENGTH_M, t, p, h)),
    # The group index goes with the group n0 (an ADM's raw distance), not the phase n0.
    (CompensatorParams(index_kind='group', nominal_group_index=1.00028), 1.00028,
     lambda t, p, h: ciddor_group_index(HENE_VACUUM_WAVELENGTH_M, t, p, h, 450.0)),
])
def test_edlen_and_the_group_index_are_selectable(params, nominal, index):
    compensator = EnvironmentCompensator(params)
    with_air(compensator, 0.0, 25.0, 98e3, 0.3)
    assert compensator.distance_m(5.0) == pytest.approx(
        5.0 * nominal / index(25.0, 98e3, 0.3), rel=1e-14)


def test_group_index_needs_ciddor():
    with pytest.raises(ValueError, match='index_kind = group needs index_model = ciddor'):
        CompensatorParams(index_model='edlen', index_kind='group')


def test_nominal_conditions_are_used_until_readings_arrive():
    compensator = EnvironmentCompensator(CompensatorParams())
    assert compensator.environment_state(0.5) == dict.fromkeys(AIR, 'missing')
    # n0 is Ciddor at the nominal conditions (CONTRACT.md): the raw distance passes unchanged.
    assert compensator.distance_m(4.0) == pytest.approx(4.0, rel=1e-15)
    with_air(compensator, 0.6, 21.0, 101000.0, 0.4)
    assert compensator.environment_state(0.7) == {}


def test_stale_readings_are_kept_and_reported():
    compensator = EnvironmentCompensator(CompensatorParams(environment_timeout_s=1.0))
    with_air(compensator, 0.0, 25.0, 100e3, 0.4)
    expected = compensator.distance_m(10.0)
    compensator.set_reading('temperature', 1.5, 25.0)
    assert compensator.environment_state(1.9) == {'pressure': 'stale', 'humidity': 'stale'}
    assert compensator.distance_m(10.0) == expected


@pytest.mark.parametrize('quantity, value', [
    ('temperature', 500.0 - 273.15), ('temperature', math.nan), ('pressure', -5.0),
    ('pressure', 1e6), ('humidity', 1.2), ('illuminance', -1.0), ('illuminance', math.inf)])
def test_implausible_readings_are_rejected_and_the_last_value_kept(quantity, value):
    compensator = EnvironmentCompensator(CompensatorParams())
    with_air(compensator, 0.0, 22.0, 99e3, 0.6)
    before = compensator.distance_m(3.0)
    with pytest.raises(ValueError, match=f'{quantity} .* outside the plausible range'):
        compensator.set_reading(quantity, 0.1, value)
    assert compensator.distance_m(3.0) == before
    assert np.all(np.isfinite(compensator.compensate(0.2, 3.0, 0.1, 0.1)))


def test_the_index_is_recomputed_only_when_a_reading_changes(monkeypatch):
    calls = []
    original = compensation.index_factor

    def counting(*args):
        calls.append(args)
        return original(*args)

    monkeypatch.setattr(compensation, 'index_factor', counting)
    compensator = EnvironmentCompensator(CompensatorParams())
    with_air(compensator, 0.0, 22.0, 99e3, 0.6)
    for k in range(1000):
        compensator.compensate(k * 1e-3, 4.0, 0.1, -0.2)
    with_air(compensator, 0.1, 22.0, 99e3, 0.6)  # same values: nothing to recompute
    compensator.compensate(1.0, 4.0, 0.1, -0.2)
    compensator.set_reading('temperature', 0.2, 22.5)
    compensator.compensate(1.001, 4.0, 0.1, -0.2)
    assert len(calls) == 2


def test_the_calibration_inverts_the_error_models():
    """Forward: the error models and the tracker's conversion; back: the compensator."""
    b_az, b_el, delta = 15e-6, -10e-6, 31e-6
    rotvec, t = (30e-6, -20e-6, 80e-6), (250e-6, -150e-6, 100e-6)
    errors = SystematicErrors(ErrorParams(base_rotation_rad=rotvec, base_translation_m=t,
                                          sphere_deviation_mean_m=delta),
                              np.random.default_rng(0))
    bias_h, bias_v = 3e-6, -2e-6
    calibration = Calibration(
        sphere=SphereCalibration(offset_m=delta),
        coordinates=CoordinateCalibration(
            elevation_bias_rad=b_el, translation_m=t, rotation_vector_rad=tuple(
                (Rotation.from_rotvec(rotvec) * Rotation.from_rotvec([0, 0, -b_az])).as_rotvec())),
        illumination=IlluminationCalibration(illuminance_lx=(0.0, 1000.0),
                                             bias_h_m=(0.0, bias_h), bias_v_m=(0.0, bias_v)))
    compensator = EnvironmentCompensator(CompensatorParams(), calibration)
    compensator.set_reading('illuminance', 0.0, 1000.0)
    for p_true in ([3.6, 0.4, -0.9], [-2.0, 5.0, 1.2], [0.5, -4.0, 0.3]):
        apparent = errors.instrument_target_m(np.array(p_true), 0.0)
        length, az, el = cartesian_to_spherical(apparent)
        _, h, v = beam_basis(az, el)
        # The light shifts the measured direction by b_h h + b_v v at the SMR.
        length, az, el = cartesian_to_spherical(apparent + bias_h * h + bias_v * v)
        point = compensator.compensate(0.0, length, az + b_az, el + b_el)
        # Exact but for second-order terms, the light bias times δ/L (≈ 2e-11 m).
        np.testing.assert_allclose(point, p_true, rtol=0, atol=1e-10)


def test_the_regression_model_is_used_when_selected():
    coefficients = (-9.5e-6, 2.7e-5, -4e-7)
    calibration = Calibration(index=IndexRegressionCalibration(degree=1,
                                                               coefficients=coefficients))
    compensator = EnvironmentCompensator(CompensatorParams(index_model='regression'), calibration)
    with_air(compensator, 0.0, 30.0, 101325.0, 0.5)
    assert compensator.distance_m(10.0) == pytest.approx(10.0 / (1.0 - 9.5e-6), rel=1e-14)
    assert math.isnan(compensator.index)
    with pytest.raises(ValueError, match='needs a calibration file with an index section'):
        EnvironmentCompensator(CompensatorParams(index_model='regression'))


def test_ideal_sensors_leave_under_half_a_micrometre_at_10m_over_the_errors_drift():
    """Acceptance: the errors scenario's ±5 K / ±20 hPa / 20–80 % RH, read exactly at 10 Hz and
    held in between, tracker at 100 points/s for one temperature period (600 s)."""
    config = apply_scenario(load_rig_config(default_config_path()), 'errors')
    environment = rig_params(config).scenario.environment
    tau = np.arange(0.0, 600.0, 0.01)
    air = air_state(environment, tau)
    n = ciddor_index(HENE_VACUUM_WAVELENGTH_M, air.temperature_c, air.pressure_pa,
                     air.relative_humidity, 450.0)
    raw = 10.0 * n / NOMINAL_REFRACTIVE_INDEX
    assert np.ptp(air.temperature_c) == pytest.approx(10.0, abs=0.01)
    assert np.ptp(air.pressure_pa) == pytest.approx(4000.0, abs=1.0)
    assert (air.relative_humidity.min(), air.relative_humidity.max()) == pytest.approx(
        (0.2, 0.8), abs=1e-4)
    compensator = EnvironmentCompensator(CompensatorParams())
    residual = np.empty(tau.size)
    for k in range(tau.size):
        residual[k] = compensator.distance_m(raw[k]) - 10.0
        if k % 10 == 0:  # the reading of trigger k arrives after its tracker sample
            with_air(compensator, tau[k], air.temperature_c[k], air.pressure_pa[k],
                     air.relative_humidity[k])
    assert np.max(np.abs(residual[1:])) < 0.5e-6
    # Without compensation the same drift is ≈ ±100 µm.
    assert np.max(np.abs(raw - 10.0)) > 50e-6


def test_the_notch_restarts_after_a_gap_and_passes_samples_while_it_starts():
    calibration = Calibration(vibration=VibrationCalibration(
        frequencies_hz=(5.0,), frequency_sigma_hz=(0.0,), amplitudes_m=(1e-5,)))
    compensator = EnvironmentCompensator(CompensatorParams(), calibration, 1000.0)
    for k in range(30):
        compensator.compensate(k * 1e-3, 4.0, 0.1, 0.0)
    assert compensator.notch_settled and compensator.notch_restarts == 1
    point = compensator.compensate(0.5, 4.0, 0.1, 0.0)  # 470 ms gap
    assert compensator.notch_restarts == 2 and not compensator.notch_settled
    np.testing.assert_allclose(cartesian_to_spherical(point), (4.0, 0.1, 0.0), atol=1e-15)


def test_the_runner_stage_publishes_points_stamped_as_the_samples():
    params = rig_params({})
    recording = Recording()
    stage = CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording)
    Rig(params, stages=[stage]).run(0.05, recording=recording)
    np.testing.assert_array_equal(recording.stamps('/tracker/point'),
                                  recording.stamps('/tracker/spherical'))
    # Each sample is scaled by n0 / n of the latest air reading delivered before it (readings
    # of trigger k arrive after its spherical sample; before the first, the nominal air).
    env_stamps, readings = recording.signals['/env']
    expected = []
    for stamp, (distance, _, _) in zip(recording.stamps('/tracker/spherical'),
                                       recording.values('/tracker/spherical'), strict=True):
        earlier = [r for s, r in zip(env_stamps, readings, strict=True) if s < stamp]
        air = (earlier[-1][:3] if earlier else (20.0, 101325.0, 0.5))
        expected.append(distance * NOMINAL_REFRACTIVE_INDEX
                        / ciddor_index(HENE_VACUUM_WAVELENGTH_M, *air, 450.0))
    np.testing.assert_allclose(np.linalg.norm(recording.values('/tracker/point'), axis=1),
                               expected, rtol=1e-14)


def test_a_calibration_file_round_trips_and_bad_ones_name_the_key(tmp_path):
    calibration = Calibration(
        sphere=SphereCalibration(offset_m=3.1e-5, uncertainty_m=5e-7, placements=10),
        vibration=VibrationCalibration(frequencies_hz=(5.0, 12.0),
                                       frequency_sigma_hz=(6e-4, 1.5e-3),
                                       amplitudes_m=(1.2e-5, 4.7e-6)))
    path = save_calibration(tmp_path / 'calibration.yaml', calibration)
    assert load_calibration(path) == calibration
    path.write_text('trackerpose_calibration: {spheres: {offset_m: 1.0e-5}}\n')
    with pytest.raises(ValueError, match='unknown section.*spheres'):
        load_calibration(path)
    path.write_text('trackerpose_calibration: {sphere: {offset_m: 0.5}}\n')
    with pytest.raises(ValueError, match=r'sphere.offset_m \[m\] = 0.5 is outside'):
        load_calibration(path)


def ciddor_factor(temperature_c, pressure_pa, humidity):
    return NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, temperature_c,
                                                   pressure_pa, humidity, 450.0)


MANUAL = dict(manual_temperature_c=24.0, manual_pressure_pa=97e3, manual_humidity=0.3)


def test_not_connected_uses_the_manual_air_and_ignores_the_readings():
    compensator = EnvironmentCompensator(CompensatorParams(weather_monitor='not_connected',
                                                           **MANUAL))
    for quantity, value in zip(AIR, (30.0, 101e3, 0.7), strict=True):
        assert compensator.set_reading(quantity, 0.0, value) is False
    assert compensator.set_reading('temperature', 0.0, math.nan) is False  # not even checked
    assert compensator.distance_m(8.0) == pytest.approx(8.0 * ciddor_factor(24.0, 97e3, 0.3),
                                                        rel=1e-14)
    assert compensator.environment_state(5.0) == {}  # nothing expected, nothing missing
    assert math.isnan(compensator.reading_index)


def test_read_only_reports_the_readings_but_keeps_the_manual_index():
    compensator = EnvironmentCompensator(CompensatorParams(weather_monitor='read_only',
                                                           **MANUAL))
    assert compensator.environment_state(0.0) == dict.fromkeys(AIR, 'missing')
    with_air(compensator, 0.0, 30.0, 101e3, 0.7)
    assert compensator.environment_state(0.1) == {}
    assert compensator.distance_m(8.0) == pytest.approx(8.0 * ciddor_factor(24.0, 97e3, 0.3),
                                                        rel=1e-14)
    assert compensator.reading_index == pytest.approx(
        ciddor_index(HENE_VACUUM_WAVELENGTH_M, 30.0, 101e3, 0.7, 450.0), rel=1e-15)
    # The known difference to the readings' index is part of the point's uncertainty.
    b, _, _ = beam_basis(0.3, 0.1)
    radial = b @ compensator.covariance(8.0, 0.3, 0.1) @ b
    deviation_m = 8.0 * (ciddor_factor(30.0, 101e3, 0.7) - ciddor_factor(24.0, 97e3, 0.3))
    assert math.sqrt(radial) == pytest.approx(abs(deviation_m), rel=0.01)


def test_read_and_update_applies_an_index_only_beyond_the_threshold():
    # Ciddor at 20 °C, 50 %RH moves by ≈ −0.95 ppm/K; pressure and humidity stay manual.
    compensator = EnvironmentCompensator(CompensatorParams(refraction_update_threshold_ppm=0.5))
    steps = ((20.3, 20.0), (20.7, 20.7), (20.5, 20.7), (20.1, 20.1))  # reading, applied
    for k, (reading, applied) in enumerate(steps):
        compensator.set_reading('temperature', 0.1 * k, reading)
        assert compensator.distance_m(8.0) == pytest.approx(
            8.0 * ciddor_factor(applied, 101325.0, 0.5), rel=1e-14), reading


def test_a_settings_change_applies_the_new_index_at_once():
    compensator = EnvironmentCompensator(CompensatorParams(refraction_update_threshold_ppm=5.0))
    compensator.set_reading('temperature', 0.0, 21.0)  # ≈ 0.95 ppm: held
    assert compensator.distance_m(8.0) == pytest.approx(8.0, rel=1e-15)
    compensator.params = CompensatorParams(refraction_update_threshold_ppm=5.0,
                                           environment_timeout_s=2.0)
    assert compensator.distance_m(8.0) == pytest.approx(8.0 * ciddor_factor(21.0, 101325.0, 0.5),
                                                        rel=1e-14)
    compensator.params = CompensatorParams(weather_monitor='not_connected', **MANUAL)
    assert compensator.distance_m(8.0) == pytest.approx(8.0 * ciddor_factor(24.0, 97e3, 0.3),
                                                        rel=1e-14)


def test_the_runner_stage_records_the_covariance_with_each_point():
    params = rig_params({})
    recording = Recording()
    stage = CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording,
                             covariance=True)
    Rig(params, stages=[stage]).run(0.02, recording=recording)
    np.testing.assert_array_equal(recording.stamps('/tracker/point_cov'),
                                  recording.stamps('/tracker/point'))
    head = params.head
    first_reading_s = recording.stamps('/env')[0]
    for stamp, (length, az, el), cov in zip(recording.stamps('/tracker/spherical'),
                                            recording.values('/tracker/spherical'),
                                            recording.values('/tracker/point_cov'), strict=True):
        b, h, v = beam_basis(az, el)
        if stamp <= first_reading_s:
            # The readings of trigger 0 arrive after its sample: the manual air, its σ.
            assert b @ cov @ b == pytest.approx(manual_air_variance_m2(length), rel=0.02)
        else:
            # Ranging along the beam (the index term of the rig's sensors adds < 1 %).
            assert b @ cov @ b == pytest.approx(head.distance_noise_m ** 2, rel=0.02)
        assert h @ cov @ h == pytest.approx((length * math.cos(el)
                                             * head.encoder_noise_azimuth_rad) ** 2, rel=0.02)
        assert v @ cov @ v == pytest.approx((length * head.encoder_noise_elevation_rad) ** 2,
                                            rel=0.02)


def test_with_a_reading_lag_a_point_uses_the_readings_stamped_that_long_before_it():
    """The point's air is the newest reading stamped ≤ t − lag, whatever the arrival order."""
    def distance_at(order):
        compensator = EnvironmentCompensator(CompensatorParams(reading_lag_s=0.1))
        for quantity, value in (('pressure', 101e3), ('humidity', 0.4)):
            compensator.set_reading(quantity, 0.0, value)
        readings = [(0.0, 20.0), (0.1, 22.0), (0.2, 24.0)]       # (stamp, temperature)
        points = [0.05, 0.1, 0.15, 0.2, 0.25]
        events = sorted([(s, 0, t) for s, t in readings] + [(s, order, None) for s in points])
        out = {}
        for stamp, _, temperature in events:
            if temperature is None:
                out[stamp] = compensator.compensate(stamp, 8.0, 0.0, 0.0)[0]
            else:
                compensator.set_reading('temperature', stamp, temperature)
        return out
    readings_first, points_first = distance_at(1), distance_at(-1)
    assert readings_first == points_first
    # Before any reading is 0.1 s old: the manual air, the conditions of n0 (factor 1).
    assert readings_first[0.05] == pytest.approx(8.0, rel=1e-14)
    expected = {0.1: 20.0, 0.15: 20.0, 0.2: 22.0, 0.25: 22.0}
    for stamp, temperature in expected.items():
        assert readings_first[stamp] == pytest.approx(
            8.0 * ciddor_factor(temperature, 101e3, 0.4), rel=1e-14), stamp


def adm_radial_errors_m(index_kind, temperature_c):
    """Radial errors |point| − |true SMR| [m] of an ``adm`` tracker's compensated points after
    the first 0.2 s, and the mean distance [m] (default rig, every other error off)."""
    config = apply_set(load_rig_config(default_config_path()),
                       ['tracker_head.distance.mode=adm',
                        f'all.environment.temperature_c={temperature_c}'])
    recording = Recording()
    stage = CompensatorStage(EnvironmentCompensator(CompensatorParams(index_kind=index_kind)),
                             recording)
    Rig(rig_params(config), stages=[stage]).run(0.6, recording=recording)
    truth = dict(zip(recording.stamps('/rig/truth/odom').tolist(),
                     recording.values('/rig/truth/odom'), strict=True))
    stamps = recording.stamps('/tracker/point')
    later = stamps >= stamps[0] + 0.2
    points = recording.values('/tracker/point')[later]
    true_m = np.linalg.norm([truth[s] for s in stamps[later].tolist()], axis=1)
    return np.linalg.norm(points, axis=1) - true_m, float(true_m.mean())


def test_an_adm_reads_the_group_path_and_the_group_index_compensates_it():
    """An ADM times the modulation envelope: its raw distance is L·n_g/n0_g. With index_kind
    group the points are unbiased in any air (before, at nominal air they were 29.7 µm short);
    the phase index leaves L·((n_g/n0_g)·(n0/n) − 1) in warm air (Ciddor's two indices)."""
    nominal, _ = adm_radial_errors_m('group', 20.0)
    warm, distance_m = adm_radial_errors_m('group', 30.0)
    # The same seed: the same ADM noise (σ 5.8 µm) in every run, only the bias differs.
    assert abs(nominal.mean()) < 5 * nominal.std() / math.sqrt(nominal.size)
    assert warm.mean() == pytest.approx(nominal.mean(), abs=2e-8)
    phase_warm, _ = adm_radial_errors_m('phase', 30.0)
    air = (30.0, 101325.0, 0.5, 450.0)
    ratio = (ciddor_group_index(HENE_VACUUM_WAVELENGTH_M, *air) / NOMINAL_GROUP_INDEX
             * NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, *air))
    assert phase_warm.mean() - nominal.mean() == pytest.approx(distance_m * (ratio - 1.0),
                                                               abs=5e-8)


def manual_air_variance_m2(distance_m):
    """Radial variance [m²] of a point on the manual air (20 °C, 101 325 Pa, 50 %): ranging plus
    the manual values' σ (3 K, 1 kPa, 0.2) through n0/n, by central differences of Ciddor."""
    air, sigmas = np.array([20.0, 101325.0, 0.5]), np.array([3.0, 1000.0, 0.2])
    variance = PointUncertaintyParams().ifm_sigma_m ** 2
    for i, sigma in enumerate(sigmas):
        step = np.zeros(3)
        step[i] = 1e-3 * sigma
        factors = [NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, *(air + d),
                                                           450.0) for d in (step, -step)]
        variance += (distance_m * (factors[0] - factors[1]) / (2 * step[i]) * sigma) ** 2
    return variance


@pytest.mark.parametrize('monitor', ['read_and_update', 'not_connected'])
def test_a_point_on_the_manual_air_carries_the_manual_values_uncertainty(monitor):
    """Until a quantity is read (always, with no weather station), the index comes from the
    manual value, known to ~3 K / 1 kPa / 0.2: 16 µm along the beam at 4 m, not the sensors'
    1.2 µm (the lockstep rig's first 100 ms in 30 °C air were 35 µm off with σ 1.2 µm)."""
    compensator = EnvironmentCompensator(CompensatorParams(weather_monitor=monitor))
    raw = (4.0, 0.3, 0.1)
    b, _, _ = beam_basis(raw[1], raw[2])
    compensator.compensate(0.0, *raw)
    radial = b @ compensator.covariance(*raw) @ b
    assert radial == pytest.approx(manual_air_variance_m2(4.0), rel=0.01)
    assert math.sqrt(radial) > 10e-6
    with_air(compensator, 0.0, 20.0, 101325.0, 0.5)
    compensator.compensate(0.001, *raw)
    radial = b @ compensator.covariance(*raw) @ b
    if monitor == 'not_connected':
        assert radial == pytest.approx(manual_air_variance_m2(4.0), rel=0.01)
    else:
        assert math.sqrt(radial) < 1.3e-6  # the readings' σ: ranging dominates


def test_a_weather_station_offset_leaves_the_error_ciddor_predicts():
    """A station 0.5 K warm and 15 Pa high (class A tolerances): the compensated points are off
    by L·(n(T, p)/n(T + 0.5, p + 15) − 1), +1.66 µm at ~3.7 m, where a calibrated one is not."""
    def radial_mean_m(offsets):
        config = apply_set(load_rig_config(default_config_path()), offsets)
        recording = Recording()
        stage = CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording)
        Rig(rig_params(config), stages=[stage]).run(0.5, recording=recording)
        truth = dict(zip(recording.stamps('/rig/truth/odom').tolist(),
                         recording.values('/rig/truth/odom'), strict=True))
        stamps = recording.stamps('/tracker/point')
        later = stamps >= stamps[0] + 0.2  # the readings have arrived
        true_m = np.linalg.norm([truth[s] for s in stamps[later].tolist()], axis=1)
        points = np.linalg.norm(recording.values('/tracker/point')[later], axis=1)
        return float(np.mean(points - true_m)), float(true_m.mean())

    calibrated, distance_m = radial_mean_m([])
    offset, _ = radial_mean_m(['environment_sensors.temperature_offset_c=0.5',
                               'environment_sensors.pressure_offset_pa=15.0'])
    expected = distance_m * (ciddor_index(HENE_VACUUM_WAVELENGTH_M, 20.0, 101325.0, 0.5, 450.0)
                             / ciddor_index(HENE_VACUUM_WAVELENGTH_M, 20.5, 101340.0, 0.5, 450.0)
                             - 1.0)
    # The same seed: the same noise in both runs; the sensors' own noise (0.01 K, 3 Pa) adds
    # < 0.05 µm.
    assert offset - calibrated == pytest.approx(expected, abs=5e-8)
    assert expected == pytest.approx(1.66e-6, abs=0.05e-6)


def test_the_regression_outside_the_air_of_its_fit_is_flagged_extrapolated():
    """A polynomial is known only where it was fitted: a reading beyond the range stored with
    it is reported (0.76 µm off Ciddor at 35 °C for a fit over 14–26 °C, at 10 m)."""
    calibration = Calibration(index=IndexRegressionCalibration(
        degree=1, coefficients=(-9.5e-6, 2.7e-5, -4e-7), temperature_range_c=(14.0, 26.0),
        pressure_range_pa=(98825.0, 103825.0), humidity_range=(0.15, 0.85)))
    compensator = EnvironmentCompensator(CompensatorParams(index_model='regression'), calibration)
    with_air(compensator, 0.0, 25.0, 101325.0, 0.5)
    assert compensator.environment_state(0.0) == {}
    with_air(compensator, 0.0, 35.0, 101325.0, 0.9)
    assert compensator.environment_state(0.0) == {'temperature': 'extrapolated',
                                                  'humidity': 'extrapolated'}
    # Ciddor has no fitted range; a file without ranges (written before) is not flagged.
    ciddor = EnvironmentCompensator(CompensatorParams(), calibration)
    with_air(ciddor, 0.0, 35.0, 101325.0, 0.9)
    assert ciddor.environment_state(0.0) == {}
    unknown = EnvironmentCompensator(CompensatorParams(index_model='regression'), Calibration(
        index=IndexRegressionCalibration(degree=1, coefficients=(-9.5e-6, 2.7e-5, -4e-7))))
    with_air(unknown, 0.0, 35.0, 101325.0, 0.9)
    assert unknown.environment_state(0.0) == {}
    with pytest.raises(ValueError, match=r'temperature_range_c must be empty or \(min, max\)'):
        IndexRegressionCalibration(degree=1, coefficients=(0.0,) * 3,
                                   temperature_range_c=(26.0, 14.0))


def test_the_index_calibration_records_the_air_it_was_fitted_over():
    """The readings of the run (sines of ±6 K, ±2500 Pa, ±0.35 about the nominal air) are the
    fitted range written with the section."""
    from trackerpose_ros.calibration import index

    result = index.calibrate(load_rig_config(default_config_path()), Calibration(), quick=True)
    section, readings = result.section, result.data['readings']
    for bounds, column in ((section.temperature_range_c, 0), (section.pressure_range_pa, 1),
                           (section.humidity_range, 2)):
        assert bounds == (readings[:, column].min(), readings[:, column].max())
    assert section.temperature_range_c == pytest.approx((14.0, 26.0), abs=0.1)
    assert section.pressure_range_pa == pytest.approx((98825.0, 103825.0), abs=20.0)

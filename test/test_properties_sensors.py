"""Property tests of the sensor chain: PSD and FPGA centroid, IMU, encoders, Allan deviation,
environment, refractive index, compensation, index regression, vibration and the devices."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy import signal

from trackerpose_ros.core import (
    allan,
    centroid,
    compensation,
    devices,
    encoder,
    environment,
    imu,
    joint_rate,
    notch,
    psd,
    randomness,
    refractive_index,
    regression_index,
    scenario,
    spherical,
    tracker_head,
    tracker_status,
    vibration,
)

COVERED_MODULES = ('psd', 'centroid', 'imu', 'encoder', 'allan', 'environment',
                   'refractive_index', 'compensation', 'regression_index', 'vibration', 'notch',
                   'devices', 'joint_rate')

HENE_M = refractive_index.HENE_VACUUM_WAVELENGTH_M


def finite(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def vector(n, low=-1.0, high=1.0):
    return st.lists(finite(low, high), min_size=n, max_size=n).map(np.array)


non_finite = st.sampled_from([math.nan, math.inf, -math.inf])


def bilinear_codes(x_m, y_m, total_codes, length_m):
    """Channel means X1, X2, Y1, Y2 of a spot at (x, y): the split of the CONTRACT's formula."""
    u, w = 2.0 * x_m / length_m, 2.0 * y_m / length_m
    quarter = 0.25 * total_codes
    return np.array([quarter * (1 - u) * (1 - w), quarter * (1 + u) * (1 + w),
                     quarter * (1 + u) * (1 - w), quarter * (1 - u) * (1 + w)])


# -- centroid ------------------------------------------------------------------------------------

@given(finite(-0.5, 0.5), finite(-0.5, 0.5), finite(800.0, 4095.0), finite(0.005, 0.05),
       st.integers(1, 64))
def test_centroid_inverts_the_bilinear_split_of_a_spot(fx, fy, total, length_m, n):
    x, y = fx * length_m, fy * length_m
    means = bilinear_codes(x, y, total, length_m)
    params = centroid.CentroidParams(effective_length=length_m, lock_threshold=0.0)
    exact = centroid.centroid(np.repeat(means[:, None], n, axis=1), params)
    np.testing.assert_allclose(exact[:2], (x, y), atol=1e-15)
    np.testing.assert_allclose(exact[2], total / (4 * 4095), rtol=1e-14)
    # Integer codes: each channel mean within half a code; |Δx| ≤ (L/2)·4·(1/2)/S.
    codes = np.repeat(np.rint(means)[:, None], n, axis=1).astype(np.uint16)
    x_q, y_q, _ = centroid.FpgaCentroid(params).process(codes)
    bound = 2.0 * length_m / codes.mean(axis=1).sum()
    assert abs(x_q - x) <= bound and abs(y_q - y) <= bound


@given(st.lists(st.integers(0, 4095), min_size=4, max_size=4), finite(0.0, 1.0),
       st.integers(1, 8))
def test_centroid_is_nan_exactly_below_the_lock_threshold(means, threshold, n):
    block = np.repeat(np.array(means, dtype=np.uint16)[:, None], n, axis=1)
    params = centroid.CentroidParams(lock_threshold=threshold)
    x, y, z = centroid.FpgaCentroid(params).process(block)
    assert z == pytest.approx(sum(means) / (4 * 4095), rel=1e-14)
    unlocked = z < threshold or sum(means) == 0
    assert math.isnan(x) == unlocked and math.isnan(y) == unlocked
    if not unlocked:
        assert abs(x) <= 0.01 and abs(y) <= 0.01  # within L_eff / 2: a convex combination


@given(st.lists(finite(0.0, 4095.0), min_size=4, max_size=4).filter(lambda m: sum(m) > 1.0),
       finite(1e-3, 100.0))
def test_centroid_is_invariant_to_a_common_channel_gain(means, gain):
    block = np.array(means)[:, None]
    one = centroid.centroid(block, centroid.CentroidParams(lock_threshold=0.0))
    scaled = centroid.centroid(block, centroid.CentroidParams(lock_threshold=0.0,
                                                              channel_gains=(gain,) * 4))
    np.testing.assert_allclose(scaled[:2], one[:2], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(scaled[2], gain * one[2], rtol=1e-12)


@given(st.one_of(
    st.just(np.zeros((3, 4), dtype=np.uint16)), st.just(np.zeros((4, 0), dtype=np.uint16)),
    st.just(np.full((4, 2), 4096, dtype=np.uint16)), st.just(np.full((4, 2), -1)),
    non_finite.map(lambda v: np.full((4, 2), v)), st.just(np.full((4, 2), 10.0))))
def test_centroid_rejects_malformed_blocks(block):
    with pytest.raises(ValueError, match='ADC'):
        centroid.FpgaCentroid(centroid.CentroidParams()).process(block)


# -- psd -----------------------------------------------------------------------------------------

quiet_psd = st.builds(
    psd.PsdParams, return_power_w=finite(20e-6, 100e-6), nonlinearity=st.just(0.0),
    input_noise_a_per_rthz=st.just(0.0), noise_bandwidth_hz=st.just(0.0),
    adc_snr_db=st.just(74.01), tilt_rad=st.just(0.0), receiver_gain=finite(0.5, 2.0),
    channel_gain_mismatch=vector(4, -0.05, 0.05).map(tuple),
    channel_offsets_v=vector(4, 0.002, 0.05).map(tuple))


@given(quiet_psd, finite(-0.4, 0.4), finite(-0.4, 0.4), st.integers(0, 2**32 - 1))
def test_noise_free_adc_block_centroids_back_to_the_spot(params, fx, fy, seed):
    half = 0.5 * params.effective_length_m
    offset = np.array([fx, fy]) * half / params.receiver_gain  # spot = 2 g d inside ±0.8 L/2
    spot = 2.0 * params.receiver_gain * offset
    np.testing.assert_allclose(psd.spot_position_m(offset, params), spot, atol=1e-18)
    assert psd.adc_noise_v_rms(params) == 0.0
    block = psd.PsdAdc(params, np.random.default_rng(seed)).block(offset, 0.0)
    offsets, gains = psd.channel_calibration(params)
    cal = centroid.CentroidParams(effective_length=params.effective_length_m,
                                  channel_offsets=offsets, channel_gains=gains, lock_threshold=0.0)
    x, y, z = centroid.FpgaCentroid(cal).process(block)
    signal_codes = psd.signal_current_a(params) * params.transimpedance_v_per_a \
        / psd.adc_lsb_v(params)
    np.testing.assert_allclose(z * 4 * 4095, signal_codes, atol=2.0 * max(gains) + 1.0)
    bound = 2.0 * params.effective_length_m * max(gains) / (z * 4 * 4095) + 1e-12
    assert abs(x - spot[0]) <= bound and abs(y - spot[1]) <= bound


@given(vector(2, -0.02, 0.02), finite(0.0, 1e-3), finite(0.0, 1e-3))
def test_electrode_currents_conserve_charge_up_to_saturation(spot, signal_a, ambient_a):
    params = psd.PsdParams()
    currents = psd.electrode_currents_a(spot, signal_a, ambient_a, params)
    assert np.all(currents >= 0.0)
    on = psd.on_detector(spot, params)
    total = (signal_a if on else 0.0) + ambient_a + params.dark_current_a
    np.testing.assert_allclose(currents.sum(), min(total, params.saturation_current_a),
                               rtol=1e-12)
    if not on or signal_a == 0.0:
        np.testing.assert_allclose(currents, currents[0], rtol=1e-15)


@given(non_finite)
def test_psd_rejects_a_non_finite_illuminance(lux):
    with pytest.raises(ValueError, match='illuminance_lx'):
        psd.PsdAdc(psd.PsdParams(), np.random.default_rng(0)).block(np.zeros(2), lux)


@given(non_finite, st.booleans())
def test_psd_block_with_a_non_finite_offset_reads_as_no_return(value, on_x):
    params = psd.PsdParams()
    offset = np.array([value, 0.0] if on_x else [0.0, value])
    block = psd.PsdAdc(params, np.random.default_rng(0)).block(offset, 500.0)
    offsets, gains = psd.channel_calibration(params)
    x, y, _ = centroid.FpgaCentroid(centroid.CentroidParams(
        channel_offsets=offsets, channel_gains=gains)).process(block)
    assert math.isnan(x) and math.isnan(y)  # flagged as lock lost, never a position


# -- imu, encoder, allan -------------------------------------------------------------------------

@given(vector(3, -50.0, 50.0), vector(3, -10.0, 10.0), finite(1e-5, 1.0))
def test_noise_free_imu_adds_exactly_its_constant_bias(force, rate, dt_s):
    params = imu.ImuParams(gyro_noise_density_radps_per_sqrthz=0.0,
                           accel_noise_density_mps2_per_sqrthz=0.0,
                           gyro_bias_random_walk_radps2_per_sqrthz=0.0,
                           accel_bias_random_walk_mps3_per_sqrthz=0.0)
    model = imu.ImuModel(params, np.random.default_rng(0))
    for _ in range(3):
        accel, gyro = model.measure(force, rate, dt_s)
        np.testing.assert_allclose(accel, force + params.accel_bias_initial_mps2, rtol=1e-15)
        np.testing.assert_allclose(gyro, rate + params.gyro_bias_initial_radps, rtol=1e-15)


@given(finite(1e-4, 1.0), finite(1.0, 2000.0), st.integers(0, 2**32 - 1))
def test_imu_white_noise_has_the_density_over_root_dt(density, rate_hz, seed):
    params = imu.ImuParams(rate_hz=rate_hz, accel_noise_density_mps2_per_sqrthz=density,
                           accel_bias_random_walk_mps3_per_sqrthz=0.0,
                           accel_bias_initial_mps2=(0.0, 0.0, 0.0))
    model = imu.ImuModel(params, np.random.default_rng(seed))
    samples = np.array([model.measure(np.zeros(3), np.zeros(3), 1.0 / rate_hz)[0]
                        for _ in range(600)])
    sigma = density * math.sqrt(rate_hz)
    # 1800 draws: the sample σ is within 10 % with probability > 1 − 1e-5.
    np.testing.assert_allclose(samples.std(), sigma, rtol=0.1)
    np.testing.assert_allclose(model.accel_covariance(), np.eye(3) * sigma ** 2, rtol=1e-12)


@given(st.one_of(non_finite, finite(-1.0, 0.0)))
def test_imu_rejects_a_non_positive_or_non_finite_interval(dt_s):
    with pytest.raises(ValueError, match='dt_s'):
        imu.ImuModel(imu.ImuParams(), np.random.default_rng(0)).measure(np.zeros(3),
                                                                       np.zeros(3), dt_s)


@given(vector(6, -7.0, 7.0), st.integers(8, 32))
def test_encoder_reading_is_the_nearest_count(q, bits):
    lsb = 2.0 * math.pi / 2 ** bits
    reading = encoder.quantise_angle(q, bits)
    counts = reading / lsb
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.all(np.abs(reading - q) <= 0.5 * lsb * (1 + 1e-9))
    np.testing.assert_array_equal(encoder.quantise_angle(reading, bits), reading)


@given(vector(6, -3.0, 3.0), vector(6, -3.0, 3.0), vector(6, -5.0, 5.0), st.integers(12, 24),
       finite(1e-4, 0.02), finite(0.0, 100.0))
def test_a_differenced_joint_rate_is_the_chord_slope_within_one_count(q0, rate, accel, bits,
                                                                      period_s, tau_s):
    """Consecutive quantised readings of any smooth motion: the rate is the true motion's chord
    slope over the period to within one count per period (core.joint_rate)."""
    def q(t):
        return q0 + rate * t + 0.5 * accel * t * t

    differenced = joint_rate.DifferencedJointRate(period_s)
    assert differenced.update(tau_s, encoder.quantise_angle(q(tau_s), bits)) is None
    later = tau_s + period_s
    reported = differenced.update(later, encoder.quantise_angle(q(later), bits))
    chord = (q(later) - q(tau_s)) / period_s
    bound = encoder.lsb_rad(bits) / period_s
    # float rounding of q at |q| ~ 1e4 rad is ~1e-12 rad: far below a count
    assert np.all(np.abs(reported - chord) <= bound * (1 + 1e-6) + 1e-9 / period_s)


@given(finite(-10.0, 10.0), finite(-1.0, 1.0), finite(1e-3, 0.1), st.integers(1, 40))
def test_allan_deviation_of_a_rate_ramp_is_ramp_tau_over_root_two(offset, ramp, dt_s, m):
    n = 100
    y = offset + ramp * dt_s * np.arange(n)   # ramp [unit/s]
    tau, sigma = allan.overlapping_allan_deviation(y, dt_s, [m * dt_s])
    np.testing.assert_allclose(tau, [m * dt_s], rtol=1e-12)
    np.testing.assert_allclose(sigma, [abs(ramp) * m * dt_s / math.sqrt(2.0)], rtol=1e-6,
                               atol=1e-9 * (1.0 + abs(offset)) / (m * dt_s))


@given(st.integers(0, 2**32 - 1), finite(-5.0, 5.0), finite(1e-3, 1.0))
def test_allan_deviation_scales_with_the_signal_and_ignores_a_constant(seed, gain, dt_s):
    y = np.random.default_rng(seed).standard_normal((64, 2))
    _, base = allan.overlapping_allan_deviation(y, dt_s, dt_s * np.array([1, 4, 16]))
    _, scaled = allan.overlapping_allan_deviation(gain * y + 3.0, dt_s,
                                                  dt_s * np.array([1, 4, 16]))
    np.testing.assert_allclose(scaled, abs(gain) * base, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match='taus_s'):
        allan.overlapping_allan_deviation(y, dt_s, [40 * dt_s])


# -- environment ---------------------------------------------------------------------------------

@given(finite(-20.0, 60.0), finite(-0.1, 0.1), finite(0.0, 10.0), finite(1.0, 1000.0),
       finite(0.0, 1.0), finite(-0.01, 0.01), st.lists(finite(0.0, 500.0), min_size=1,
                                                     max_size=10))
def test_air_state_follows_its_profiles_within_physical_bounds(t0, drift, amplitude, period,
                                                               rh0, rh_drift, taus):
    params = environment.EnvironmentParams(
        temperature_c=t0, temperature_drift_c_per_s=drift, temperature_sine_amplitude_c=amplitude,
        temperature_sine_period_s=period, relative_humidity=rh0,
        relative_humidity_drift_per_s=rh_drift, illuminance_drift_lx_per_s=-10.0)
    tau = np.array(taus)
    air = environment.air_state(params, tau)
    np.testing.assert_allclose(air.temperature_c, t0 + drift * tau
                               + amplitude * np.sin(2 * np.pi * tau / period), atol=1e-12)
    np.testing.assert_allclose(air.relative_humidity, np.clip(rh0 + rh_drift * tau, 0, 1),
                               atol=1e-15)
    np.testing.assert_allclose(air.illuminance_lx, np.maximum(500.0 - 10.0 * tau, 0.0),
                               atol=1e-12)


@given(finite(-40.0, 100.0), finite(10e3, 140e3), finite(0.0, 1.0), finite(0.0, 2e5),
       st.integers(0, 2**32 - 1))
def test_noise_free_environment_readings_are_the_nearest_resolution_step(t, p, rh, lux, seed):
    params = environment.EnvironmentSensorParams(temperature_noise_c=0.0, pressure_noise_pa=0.0,
                                                 relative_humidity_noise=0.0,
                                                 illuminance_noise_lx=0.0)
    air = environment.AirState(t, p, rh, 450.0, lux)
    reading = environment.EnvironmentSensors(params, np.random.default_rng(seed)).measure(air)
    for value, got, res in ((t, reading.temperature_c, params.temperature_resolution_c),
                            (p, reading.pressure_pa, params.pressure_resolution_pa),
                            (lux, reading.illuminance_lx, params.illuminance_resolution_lx)):
        assert abs(got - value) <= 0.5 * res * (1 + 1e-9)
    assert 0.0 <= reading.relative_humidity <= 1.0


# -- refractive index ----------------------------------------------------------------------------

def physical(t, p, rh):
    """Water vapour well below the total pressure (the equations' physical domain)."""
    return rh * refractive_index.saturation_vapour_pressure_pa(t) < 0.2 * p


@given(finite(-40.0, 99.0), finite(10e3, 139e3), finite(0.0, 1.0), finite(1.0, 1000.0),
       finite(0.1, 1.0))
def test_index_rises_with_pressure_and_falls_with_temperature(t, p, rh, dp, dt):
    assume(physical(t + dt, p, rh))
    for index in (refractive_index.ciddor_index, refractive_index.edlen_index):
        n = index(HENE_M, t, p, rh)
        assert index(HENE_M, t, p + dp, rh) > n
        assert index(HENE_M, t + dt, p, rh) < n
        assert 1.0 < n < 1.001


@given(finite(0.0, 40.0), finite(80e3, 120e3), finite(0.0, 1.0))
def test_ciddor_and_edlen_agree_within_1e_7_in_laboratory_air(t, p, rh):
    assert abs(refractive_index.ciddor_index(HENE_M, t, p, rh)
               - refractive_index.edlen_index(HENE_M, t, p, rh)) < 1e-7


@given(finite(-40.0, 100.0), finite(10e3, 140e3), finite(0.0, 1.0), finite(400e-9, 1600e-9))
def test_group_index_exceeds_phase_index_in_normal_dispersion(t, p, rh, wavelength_m):
    assume(physical(t, p, rh))
    assert refractive_index.ciddor_group_index(wavelength_m, t, p, rh) \
        > refractive_index.ciddor_index(wavelength_m, t, p, rh)


@given(st.integers(0, 2), non_finite)
def test_validity_check_flags_non_finite_conditions(which, value):
    args = [20.0, 101325.0, 0.5]
    args[which] = value
    assert refractive_index.within_validity(*args) is False


# -- compensation --------------------------------------------------------------------------------

@given(finite(0.5, 30.0), finite(-3.0, 3.0), finite(-1.2, 1.2), finite(0.0, 40.0),
       finite(80e3, 120e3), finite(0.0, 1.0))
def test_compensation_divides_the_raw_distance_by_the_air_index(length_m, az, el, t, p, rh):
    comp = compensation.EnvironmentCompensator(compensation.CompensatorParams())
    for quantity, value in (('temperature', t), ('pressure', p), ('humidity', rh)):
        comp.set_reading(quantity, 0.0, value)
    n = refractive_index.ciddor_index(HENE_M, t, p, rh, 450.0)
    n0 = refractive_index.NOMINAL_REFRACTIVE_INDEX
    raw = length_m * n / n0  # what the interferometer reports (tracker_head.raw_distance_m)
    point = comp.compensate(0.0, raw, az, el)
    np.testing.assert_allclose(point, spherical.spherical_to_cartesian(length_m, az, el),
                               rtol=1e-13, atol=1e-13)


@given(st.sampled_from(['temperature', 'pressure', 'humidity', 'illuminance']),
       st.one_of(non_finite, st.sampled_from([-1e9, 1e9])))
def test_compensator_rejects_implausible_readings_and_keeps_the_last_good_one(quantity, value):
    comp = compensation.EnvironmentCompensator(compensation.CompensatorParams())
    before = comp.factor
    with pytest.raises(ValueError, match=quantity):
        comp.set_reading(quantity, 1.0, value)
    assert comp.factor == before and math.isfinite(comp.factor)


# -- regression index ----------------------------------------------------------------------------

@given(st.sampled_from([1, 2]), st.integers(0, 2**32 - 1), finite(1.0, 20.0))
def test_index_regression_recovers_a_noise_free_polynomial(degree, seed, nest_m):
    rng = np.random.default_rng(seed)
    coefficients = rng.uniform(-3e-6, 3e-6, regression_index.term_count(degree))
    reference = (20.0, 101325.0, 0.5)
    t = rng.uniform(10.0, 30.0, 40)
    p = rng.uniform(95e3, 105e3, 40)
    rh = rng.uniform(0.2, 0.8, 40)
    u = np.column_stack([(t - 20.0) / 10.0, (p - 101325.0) / 10e3, (rh - 0.5) / 0.5])
    terms = [u[:, 0], u[:, 1], u[:, 2]]
    if degree == 2:
        terms += [u[:, i] * u[:, j] for i in range(3) for j in range(i, 3)]
    bias = np.column_stack(terms) @ coefficients
    np.testing.assert_allclose(regression_index.relative_bias(coefficients, degree, reference,
                                                              t, p, rh), bias, atol=1e-18)
    fit = regression_index.fit_regression(t, p, rh, nest_m * (1.0 + bias), degree, reference)
    np.testing.assert_allclose(fit.coefficients, coefficients, atol=1e-12)
    np.testing.assert_allclose(fit.nest_distance_m, nest_m, rtol=1e-12)
    np.testing.assert_allclose(regression_index.relative_bias(coefficients, degree, reference,
                                                              20.0, 101325.0, 0.5), 0.0,
                               atol=0.0)


# -- vibration -----------------------------------------------------------------------------------

notches = st.tuples(st.lists(finite(2.0, 100.0), min_size=1, max_size=3), finite(2.0, 30.0))


@given(notches, st.integers(0, 2**32 - 1))
def test_notch_cascade_has_unit_dc_gain_nulls_and_filters_like_scipy(design, seed):
    frequencies, q = design
    sos = notch.notch_sos(frequencies, q, 1000.0)
    for section in sos:
        np.testing.assert_allclose(section[:3].sum() / section[3:].sum(), 1.0, rtol=1e-12)
    _, response = signal.sosfreqz(sos, worN=np.array(frequencies), fs=1000.0)
    assert np.all(np.abs(response) < 1e-9)
    x = np.random.default_rng(seed).standard_normal((50, 3))
    cascade = notch.NotchFilter(sos)
    np.testing.assert_allclose(np.array([cascade.step(row) for row in x]),
                               signal.sosfilt(sos, x, axis=0), atol=1e-12)


@given(notches, vector(3, -5.0, 5.0), vector(3, -0.01, 0.01))
def test_notch_filter_started_on_a_ramp_passes_it_unchanged(design, x0, v):
    frequencies, q = design
    cascade = notch.NotchFilter(notch.notch_sos(frequencies, q, 1000.0))
    cascade.reset(x0, v)
    for n in range(1, 40):
        np.testing.assert_allclose(cascade.step(x0 + n * v), x0 + n * v, atol=1e-9)


@given(finite(3.0, 40.0), finite(1e-4, 1e-2), finite(-3.0, 3.0), finite(-1.0, 1.0))
def test_sinusoid_fit_and_dwell_mean_recover_a_noise_free_vibration(f_hz, amplitude, phase,
                                                                    offset):
    t = np.arange(2000) / 1000.0
    x = offset + amplitude * np.sin(2 * np.pi * f_hz * t + phase)
    fit = vibration.fit_sinusoids(t, x, [f_hz * 1.001])
    # least_squares stops at its default tolerances, not at rounding.
    np.testing.assert_allclose(fit.frequencies_hz, [f_hz], rtol=1e-5)
    np.testing.assert_allclose(fit.amplitudes[0, 0], amplitude, rtol=1e-3)
    assert abs(np.angle(np.exp(1j * (fit.phases_rad[0, 0] - phase)))) < 1e-3
    np.testing.assert_allclose(vibration.dwell_mean(t, x, [f_hz]), offset, atol=1e-9)


def test_notch_rejects_a_frequency_above_nyquist():
    with pytest.raises(ValueError, match='Nyquist'):
        notch.notch_sos([600.0], 10.0, 1000.0)


# -- devices -------------------------------------------------------------------------------------

@given(st.floats(0.0, 20.0, allow_nan=False), st.integers(8, 32))
def test_encoder_device_reads_the_trajectory_to_half_a_count(tau_s, bits):
    world = scenario.Scenario(scenario.ScenarioParams())
    reading = devices.EncoderDevice(world, encoder.EncoderParams(resolution_bits=bits))
    q = world.robot(tau_s).q_rad
    assert np.all(np.abs(reading.measure(tau_s) - q) <= 0.5 * encoder.lsb_rad(bits) * (1 + 1e-9))


@given(st.lists(st.booleans(), min_size=1, max_size=30))
def test_tracker_device_reports_a_measurement_only_for_a_good_sample(spot_seen):
    world = scenario.Scenario(scenario.ScenarioParams())
    tracker = devices.TrackerDevice(world, tracker_head.TrackerHeadParams(),
                                    tracker_head.TrackerModeParams(),
                                    randomness.block_rng(7, 'tracker_head'))
    for k, seen in enumerate(spot_seen):
        tau = k * 1e-3
        sample = tracker.trigger(tau, 1e-3 if k else 0.0, np.zeros(2))
        reading = tracker.read(sample, np.zeros(2) if seen else np.full(2, math.nan))
        assert reading.ok == (reading.spherical is not None)
        if not seen:
            assert reading.status == tracker_status.SampleStatus.NO_TARGET
        if reading.ok:
            assert np.all(np.isfinite(reading.spherical))
            true_distance = np.linalg.norm(world.instrument_target_m(tau))
            assert abs(reading.spherical[0] - true_distance) < 1e-3


@given(st.floats(0.0, 20.0, allow_nan=False), st.integers(0, 2**32 - 1))
def test_sensor_devices_give_finite_in_range_samples(tau_s, seed):
    world = scenario.Scenario(scenario.ScenarioParams())
    rng = np.random.default_rng(seed)
    block, blocked = devices.PsdDevice(world, psd.PsdParams(), rng).block(
        tau_s, np.array(spherical.cartesian_to_spherical(world.smr_position(tau_s))[1:]))
    assert block.dtype == np.uint16 and block.shape == (4, 16) and block.max() <= 4095
    assert blocked is False
    accel, gyro = devices.ImuDevice(world, imu.ImuParams(), rng).measure(tau_s)
    assert np.all(np.isfinite(accel)) and np.all(np.isfinite(gyro))
    air = devices.EnvironmentDevice(world, environment.EnvironmentSensorParams(), rng).measure(
        tau_s)
    assert 0.0 <= air.relative_humidity <= 1.0 and air.illuminance_lx >= 0.0

"""Point uncertainty: the propagated covariance, the index sensitivities, the defaults."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackerpose_ros.core.compensation import (
    Calibration,
    CompensatorParams,
    CoordinateCalibration,
    EnvironmentCompensator,
    index_factor,
)
from trackerpose_ros.core.distance_modes import DistanceMeter, DistanceModeParams, DistancePhase
from trackerpose_ros.core.environment import EnvironmentSensorParams
from trackerpose_ros.core.point_uncertainty import (
    DistanceZero,
    PointUncertaintyParams,
    distance_sigma_m,
    factor_gradient,
    factor_sigma,
    ranging_sigma_m,
)
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    saturation_vapour_pressure_pa,
)
from trackerpose_ros.core.spherical import beam_basis, spherical_to_cartesian
from trackerpose_ros.core.tracker_head import TrackerHeadParams

SIGMAS = (2e-6, 3e-6, 4e-6)  # L [m], az, el [rad]


def beam_covariance(distance_m, az, el, sigmas):
    """σ_L² along the beam, (L cos el σ_az)² along h, (L σ_el)² along v."""
    b, h, v = beam_basis(az, el)
    return (sigmas[0] ** 2 * np.outer(b, b)
            + (distance_m * math.cos(el) * sigmas[1]) ** 2 * np.outer(h, h)
            + (distance_m * sigmas[2]) ** 2 * np.outer(v, v))


def air_compensator(uncertainty, calibration=None):
    compensator = EnvironmentCompensator(CompensatorParams(), calibration or Calibration(),
                                         uncertainty=uncertainty)
    for quantity, value in zip(('temperature', 'pressure', 'humidity'), (23.0, 99e3, 0.4),
                               strict=True):
        compensator.set_reading(quantity, 0.0, value)
    return compensator


def test_without_index_noise_the_covariance_is_ranging_along_the_beam_and_angles_across():
    uncertainty = PointUncertaintyParams(distance_mode='ifm', ifm_sigma_m=SIGMAS[0],
                                         azimuth_sigma_rad=SIGMAS[1],
                                         elevation_sigma_rad=SIGMAS[2], temperature_sigma_c=0.0,
                                         pressure_sigma_pa=0.0, humidity_sigma=0.0)
    compensator = air_compensator(uncertainty)
    for raw in ((4.0, 0.3, -0.2), (12.0, -2.5, 0.6), (1.5, 3.0, 1.2)):
        length = compensator.distance_m(raw[0])
        np.testing.assert_allclose(
            compensator.covariance(*raw),
            beam_covariance(length, raw[1], raw[2],
                            (compensator.factor * SIGMAS[0], SIGMAS[1], SIGMAS[2])),
            rtol=1e-12, atol=1e-24)


def test_the_covariance_matches_the_sample_covariance_of_the_exact_transform():
    rng = np.random.default_rng(7)
    mean = np.array([6.0, 0.8, 0.3])
    draws = mean + rng.standard_normal((200_000, 3)) * np.array(SIGMAS)
    points = np.array(spherical_to_cartesian(*draws.T)).T
    uncertainty = PointUncertaintyParams(distance_mode='ifm', ifm_sigma_m=SIGMAS[0],
                                         azimuth_sigma_rad=SIGMAS[1],
                                         elevation_sigma_rad=SIGMAS[2], temperature_sigma_c=0.0,
                                         pressure_sigma_pa=0.0, humidity_sigma=0.0,
                                         manual_temperature_sigma_c=0.0,
                                         manual_pressure_sigma_pa=0.0, manual_humidity_sigma=0.0)
    compensator = EnvironmentCompensator(CompensatorParams(), uncertainty=uncertainty)
    propagated = compensator.covariance(*mean)  # nominal air: factor 1
    sample = np.cov(points.T)
    # Standard error of a sample variance: √(2/n) ≈ 0.3 %; of a covariance similar.
    scale = np.sqrt(np.outer(np.diag(propagated), np.diag(propagated)))
    np.testing.assert_allclose(sample / scale, propagated / scale, atol=0.012)


def test_the_covariance_follows_the_calibrated_frame_and_elevation():
    rotvec, b_el = (0.02, -0.03, 0.05), 4e-3
    calibration = Calibration(coordinates=CoordinateCalibration(
        elevation_bias_rad=b_el, rotation_vector_rad=rotvec, translation_m=(0.01, 0.0, 0.0)))
    uncertainty = PointUncertaintyParams(distance_mode='ifm', ifm_sigma_m=SIGMAS[0],
                                         azimuth_sigma_rad=SIGMAS[1],
                                         elevation_sigma_rad=SIGMAS[2], temperature_sigma_c=0.0,
                                         pressure_sigma_pa=0.0, humidity_sigma=0.0)
    compensator = air_compensator(uncertainty, calibration)
    raw = (7.0, -0.4, 0.5)
    r = Rotation.from_rotvec(rotvec).as_matrix()
    inner = beam_covariance(compensator.distance_m(raw[0]), raw[1], raw[2] - b_el,
                            (compensator.factor * SIGMAS[0], SIGMAS[1], SIGMAS[2]))
    np.testing.assert_allclose(compensator.covariance(*raw), r @ inner @ r.T, rtol=1e-10,
                               atol=1e-24)


def test_the_edlen_factor_gradient_matches_the_closed_form_partials():
    """n = 1 + p A x / D − w RH p_sv(t), x = (1 + 1e-8 (E − F t) p) / (1 + G t), f = n0 / n."""
    params = CompensatorParams(index_model='edlen')
    s = (1e-6 / HENE_VACUUM_WAVELENGTH_M) ** 2
    a = 1e-8 * (8342.54 + 2406147.0 / (130.0 - s) + 15998.0 / (38.9 - s))
    d, e, f, g = 96095.43, 0.601, 0.00972, 0.003661
    for t, p, rh in ((20.0, 101325.0, 0.0), (30.0, 95e3, 0.0), (10.0, 104e3, 0.0),
                     (25.0, 98e3, 0.6)):
        water = 1e-10 * (292.75 / (t + 273.15)) * (3.7345 - 0.0401 * s)
        dn_dp = a / d * (1.0 + 2e-8 * (e - f * t) * p) / (1.0 + g * t)
        dn_dt_dry = (p * a / d * (-1e-8 * f * p * (1.0 + g * t)
                                  - g * (1.0 + 1e-8 * (e - f * t) * p)) / (1.0 + g * t) ** 2)
        dn_drh = -water * float(saturation_vapour_pressure_pa(t))
        factor, n = index_factor(params, Calibration(), t, p, rh)
        gradient = factor_gradient(lambda *x: index_factor(params, Calibration(), *x)[0],
                                   (t, p, rh))
        scale = -factor / n  # ∂f/∂x = −(n0 / n²) ∂n/∂x
        np.testing.assert_allclose(gradient[1:], scale * np.array([dn_dp, dn_drh]), rtol=1e-6)
        if rh == 0.0:  # the water term's temperature dependence aside
            np.testing.assert_allclose(gradient[0], scale * dn_dt_dry, rtol=1e-6)


def test_ciddor_sensitivities_are_the_rules_of_thumb():
    """≈ −0.93 ppm/K (dry), +0.27 ppm/hPa, −0.0085 ppm/%RH at 20 °C, 1013 hPa."""
    params = CompensatorParams()

    def factor(*x):
        return index_factor(params, Calibration(), *x)[0]

    per_ppm = np.array([1.0, 100.0, 0.01]) * 1e6  # per K, hPa, %RH; f ≈ 1 so ∂f ≈ −∂n
    np.testing.assert_allclose(-factor_gradient(factor, (20.0, 101325.0, 0.0))[0] * 1e6, -0.93,
                               rtol=0.02)
    np.testing.assert_allclose(-factor_gradient(factor, (20.0, 101325.0, 0.5))[1:] * per_ppm[1:],
                               (0.27, -0.0085), rtol=0.03)


def test_the_index_term_adds_the_distance_times_the_factor_uncertainty():
    uncertainty = PointUncertaintyParams(distance_mode='ifm', temperature_sigma_c=0.5,
                                         pressure_sigma_pa=100.0, humidity_sigma=0.05)
    compensator = air_compensator(uncertainty)
    raw = (10.0, 0.2, 0.1)
    b, _, _ = beam_basis(raw[1], raw[2])
    radial = b @ compensator.covariance(*raw) @ b
    # Independent: the index's partials by direct Ciddor differences at the readings.
    params = CompensatorParams()
    air = np.array([23.0, 99e3, 0.4])
    sigma_n2 = 0.0
    for i, (step, sigma) in enumerate(zip((0.01, 1.0, 1e-3), (0.5, 100.0, 0.05), strict=True)):
        up, down = air.copy(), air.copy()
        up[i] += step
        down[i] -= step
        dn = (index_factor(params, Calibration(), *up)[1]
              - index_factor(params, Calibration(), *down)[1]) / (2 * step)
        sigma_n2 += (dn * sigma) ** 2
    n = compensator.index
    sigma_f = params.nominal_refractive_index / n ** 2 * math.sqrt(sigma_n2)
    expected = (compensator.factor * uncertainty.ifm_sigma_m) ** 2 + (raw[0] * sigma_f) ** 2
    assert radial == pytest.approx(expected, rel=1e-5)
    assert raw[0] * sigma_f > 4e-6  # ≈ 0.54 ppm at 10 m: the index term dominates


def test_the_adm_mode_uses_half_the_mpe_and_the_ifm_a_constant():
    adm = PointUncertaintyParams(distance_mode='adm', adm_accuracy_constant_m=10e-6,
                                 adm_accuracy_per_m=0.3e-6)
    assert ranging_sigma_m(adm, 20.0) == pytest.approx(0.5 * (10e-6 + 0.3e-6 * 20.0), rel=1e-15)
    ifm = PointUncertaintyParams(distance_mode='ifm_set_by_adm', ifm_sigma_m=1.5e-6)
    assert ranging_sigma_m(ifm, 20.0) == ranging_sigma_m(ifm, 1.0) == 1.5e-6
    assert distance_sigma_m(ifm, 20.0, 1.0, 1e-7) == pytest.approx(math.hypot(1.5e-6, 2e-6),
                                                                   rel=1e-14)


def test_a_known_deviation_adds_in_quadrature():
    params = PointUncertaintyParams(temperature_sigma_c=1.0, pressure_sigma_pa=0.0,
                                    humidity_sigma=0.0)
    assert factor_sigma(params, np.array([1e-6, 5.0, 5.0]), 0.0) == pytest.approx(1e-6)
    assert factor_sigma(params, np.array([3e-7, 0.0, 0.0]), -4e-7) == pytest.approx(5e-7)


def test_the_defaults_are_the_emulated_devices_noise_and_resolution():
    defaults, head = PointUncertaintyParams(), TrackerHeadParams()
    sensors = EnvironmentSensorParams()
    count = 2 * math.pi / 2 ** head.encoder_resolution_bits
    assert defaults.distance_mode == DistanceModeParams().mode
    expected = {
        'ifm_sigma_m': math.sqrt(head.distance_noise_m ** 2 + head.ifm_resolution_m ** 2 / 12),
        'azimuth_sigma_rad': math.sqrt(head.encoder_noise_azimuth_rad ** 2 + count ** 2 / 12),
        'elevation_sigma_rad': math.sqrt(head.encoder_noise_elevation_rad ** 2 + count ** 2 / 12),
        'temperature_sigma_c': math.sqrt(sensors.temperature_noise_c ** 2
                                         + sensors.temperature_resolution_c ** 2 / 12),
        'pressure_sigma_pa': math.sqrt(sensors.pressure_noise_pa ** 2
                                       + sensors.pressure_resolution_pa ** 2 / 12),
        'humidity_sigma': math.sqrt(sensors.relative_humidity_noise ** 2
                                    + sensors.relative_humidity_resolution ** 2 / 12),
        'adm_accuracy_constant_m': DistanceModeParams().adm_accuracy_constant_m,
        'adm_accuracy_per_m': DistanceModeParams().adm_accuracy_per_m}
    for name, value in expected.items():
        assert getattr(defaults, name) == pytest.approx(value, rel=1e-12), name
    with pytest.raises(ValueError, match=r'ifm_sigma_m \[m\] = -1e-06 is outside'):
        PointUncertaintyParams(ifm_sigma_m=-1e-6)


def ifm_reading_m(distance_m: float, rng: np.random.Generator) -> float:
    """An IFM reading as the emulated head takes it: σ 1.2 µm noise, rounded to λ/4."""
    head = TrackerHeadParams()
    noisy = distance_m + head.distance_noise_m * rng.standard_normal()
    return head.ifm_resolution_m * round(noisy / head.ifm_resolution_m)


def zero_after_a_break(rng: np.random.Generator, distance_m: float, homing: bool) -> float:
    """The constant error [m] of an ifm_set_by_adm meter's readings after one beam break (and
    then, with ``homing``, a homing): the mean error of 100 readings taken afterwards."""
    params = DistanceModeParams(homing_time_s=0.01)
    meter = DistanceMeter(params, rng)
    tau = 0.0

    def read(beam_on: bool) -> float:
        nonlocal tau
        tau += 0.001
        return meter.update(tau, beam_on, ifm_reading_m(distance_m, rng), distance_m, distance_m)

    read(True)
    read(False)  # the break
    while math.isnan(read(True)):
        pass  # the ADM acquires, then sets the IFM
    if homing:
        meter.request_homing(tau)
        while math.isnan(read(True)):
            pass
    return float(np.mean([read(True) - distance_m for _ in range(100)]))


@pytest.mark.parametrize('homing', [False, True])
def test_the_distance_zero_sigma_is_the_spread_of_the_meters_offset_after_a_setting(homing):
    """DistanceZero's σ₀ against the emulated meter (core.distance_modes): over 1000 breaks the
    offsets the ADM (or homing) leaves have that standard deviation (the mean of 100 readings
    per break keeps σ_IFM/10 of IFM noise: +0.5 % on the homed σ₀ = σ_IFM)."""
    rng = np.random.default_rng(7)
    distance_m = 6.0
    offsets = np.array([zero_after_a_break(rng, distance_m, homing) for _ in range(1000)])
    zero = DistanceZero(PointUncertaintyParams())
    for phase in (DistancePhase.VALID, DistancePhase.LOST, DistancePhase.ACQUIRING,
                  DistancePhase.VALID) + ((DistancePhase.HOMING,) if homing else ()):
        zero.observe(phase)
    assert zero.set_by == ('home' if homing else 'adm')
    # 1000 draws: the sample σ is within ±2.2 % (1σ) of the true one.
    assert offsets.std() == pytest.approx(zero.sigma_m(distance_m), rel=0.08)
    assert abs(offsets.mean()) < 4 * zero.sigma_m(distance_m) / math.sqrt(1000)


def test_the_distance_zero_follows_the_phases_of_each_mode():
    """ifm_set_by_adm: a break means the ADM sets the next distance; ifm: only homing sets it;
    adm: no zero (every reading absolute). The emulated tracker starts exactly homed."""
    lost = (DistancePhase.LOST, DistancePhase.ACQUIRING, DistancePhase.VALID)
    expected = {'ifm_set_by_adm': ('adm', math.hypot(0.5 * (10e-6 + 0.3e-6 * 4.0),
                                                       PointUncertaintyParams().ifm_sigma_m)),
                'ifm': ('start', 0.0), 'adm': ('start', 0.0)}
    for mode, (set_by, sigma_m) in expected.items():
        zero = DistanceZero(PointUncertaintyParams(distance_mode=mode))
        assert zero.sigma_m(4.0) == 0.0
        for phase in lost:
            zero.observe(phase)
        assert (zero.set_by, zero.sigma_m(4.0)) == (set_by, pytest.approx(sigma_m, rel=1e-12))
        zero.observe(DistancePhase.HOMING)
        homed = 0.0 if mode == 'adm' else PointUncertaintyParams().ifm_sigma_m
        assert zero.sigma_m(4.0) == homed


def test_the_calibrations_own_uncertainty_matches_the_spread_of_perturbed_calibrations():
    """The sphere offset, elevation offset, rotation and translation σ of a calibration file
    (before, left out: in the calibrated errors scenario points had NEES 5.2, walkthrough)
    against the exact transform: 2000 compensators whose calibration is drawn from those σ
    scatter one raw sample by the covariance the propagation adds."""
    from trackerpose_ros.core.compensation import SphereCalibration

    sigma = (30e-6, 50e-6, 40e-6, 60e-6, 20e-6, 10e-6, 30e-6)  # b_el, rotation, translation
    nominal = dict(elevation_bias_rad=4e-3, rotation_vector_rad=(0.02, -0.03, 0.05),
                   translation_m=(0.01, 0.0, 0.002))
    uncertainty = PointUncertaintyParams(temperature_sigma_c=0.0, pressure_sigma_pa=0.0,
                                         humidity_sigma=0.0)
    raw = (7.0, -0.4, 0.5)

    def compensator(sphere_sigma, frame_sigma, **frame):
        return air_compensator(uncertainty, Calibration(
            sphere=SphereCalibration(offset_m=30e-6 + frame.pop('offset', 0.0),
                                     uncertainty_m=sphere_sigma),
            coordinates=CoordinateCalibration(**{**nominal, **frame}, sigma=frame_sigma)))

    added = compensator(10e-6, sigma).covariance(*raw) \
        - compensator(0.0, (0.0,) * 7).covariance(*raw)
    rng = np.random.default_rng(11)
    points = []
    for _ in range(2000):
        d = rng.standard_normal(8) * np.array([10e-6, *sigma])
        points.append(compensator(0.0, (0.0,) * 7, offset=d[0],
                                  elevation_bias_rad=nominal['elevation_bias_rad'] + d[1],
                                  rotation_vector_rad=tuple(np.add(nominal['rotation_vector_rad'],
                                                                   d[2:5])),
                                  translation_m=tuple(np.add(nominal['translation_m'], d[5:8]))
                                  ).compensate(0.0, *raw))
    sample = np.cov(np.array(points).T)
    # Whitened by the propagated covariance the sample covariance is I within sampling error
    # (±3 % on the diagonal for 2000 draws).
    w = np.linalg.inv(np.linalg.cholesky(added))
    np.testing.assert_allclose(w @ sample @ w.T, np.eye(3), atol=0.12)


def test_the_calibration_covariance_is_what_the_calibration_adds_to_a_points_covariance():
    """``CalibrationUncertainty`` at the compensated point (what the fusion filter considers),
    and what the compensator's own propagation adds for the calibration's σ, both equal the
    first-order terms written out here: the reflector offset along the beam, the elevation
    offset along increasing elevation (instrument frame, rotated), δr × (p − t) and δt."""
    from trackerpose_ros.core.compensation import CalibrationUncertainty, SphereCalibration

    uncertainty = PointUncertaintyParams(temperature_sigma_c=0.0, pressure_sigma_pa=0.0,
                                         humidity_sigma=0.0)
    frame = dict(elevation_bias_rad=4e-3, rotation_vector_rad=(0.02, -0.03, 0.05),
                 translation_m=(0.01, 0.0, 0.002))
    sigma = (30e-6, 50e-6, 40e-6, 60e-6, 20e-6, 10e-6, 30e-6)
    sphere_sigma_m = 10e-6
    calibration = Calibration(sphere=SphereCalibration(offset_m=30e-6,
                                                       uncertainty_m=sphere_sigma_m),
                              coordinates=CoordinateCalibration(**frame, sigma=sigma))
    exact = Calibration(sphere=SphereCalibration(offset_m=30e-6),
                        coordinates=CoordinateCalibration(**frame))
    rotation = Rotation.from_rotvec(frame['rotation_vector_rad']).as_matrix()

    def written_out(point):
        rs = point - np.array(frame['translation_m'])
        s = rotation.T @ rs
        length = np.linalg.norm(s)
        az, el = math.atan2(s[1], s[0]), math.asin(s[2] / length)
        beam = s / length
        up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
        instrument = sphere_sigma_m ** 2 * np.outer(beam, beam) \
            + (length * sigma[0]) ** 2 * np.outer(up, up)
        turn = np.column_stack([np.cross(axis, rs) for axis in np.eye(3)])  # ∂p/∂δr
        return rotation @ instrument @ rotation.T + turn @ np.diag(np.square(sigma[1:4])) @ turn.T \
            + np.diag(np.square(sigma[4:7]))

    for raw in ((7.0, -0.4, 0.5), (2.5, 1.2, -0.2), (11.0, 3.0, 0.05)):
        compensator = air_compensator(uncertainty, calibration)
        added = compensator.covariance(*raw) - air_compensator(uncertainty, exact).covariance(*raw)
        point = compensator.compensate(0.0, *raw)
        expected = written_out(point)
        np.testing.assert_allclose(CalibrationUncertainty(calibration).covariance(point),
                                   expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())
        np.testing.assert_allclose(added, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())
    assert not CalibrationUncertainty(Calibration()).active
    assert not CalibrationUncertainty(Calibration()).covariance(np.array([3.0, 1.0, 0.5])).any()

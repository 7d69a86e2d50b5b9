"""Property tests of the tracker: head axes and motors, status, distance modes, visibility limits,
occlusion windows, obstacles and the obstacle-aware path adjustment."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from trackerpose_ros.core import (
    distance_modes,
    motor,
    obstacles,
    occlusion,
    path_adjustment,
    tracker_head,
    tracker_status,
    visibility,
)
from trackerpose_ros.core.distance_modes import DistancePhase
from trackerpose_ros.core.tracker_status import SampleStatus, TrackerState

COVERED_MODULES = ('motor', 'tracker_head', 'tracker_status', 'distance_modes', 'visibility',
                   'occlusion', 'obstacles', 'path_adjustment')


def finite(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def vector(n, low=-1.0, high=1.0):
    return st.lists(finite(low, high), min_size=n, max_size=n).map(np.array)


non_finite = st.sampled_from([math.nan, math.inf, -math.inf])

motors = st.builds(motor.MotorParams, resistance_ohm=finite(1.0, 50.0),
                   inertia_kg_m2=finite(1e-5, 1e-2), gear_ratio=finite(1.0, 50.0),
                   viscous_friction_nm_s_per_rad=finite(1e-6, 1e-3))


# -- motor ---------------------------------------------------------------------------------------

@given(motors, vector(3, -1.0, 1.0), finite(-30.0, 30.0), finite(1e-5, 1e-2),
       finite(-0.01, 0.01))
def test_exact_discretisation_composes_over_consecutive_steps(params, x, u, dt_s, load):
    twice = motor.step(motor.step(x, u, dt_s, params, load), u, dt_s, params, load)
    np.testing.assert_allclose(twice, motor.step(x, u, 2 * dt_s, params, load),
                               rtol=1e-9, atol=1e-12)


@given(motors, finite(-100.0, 100.0))
def test_motor_reaches_the_dc_steady_state_speed_with_the_voltage_saturated(params, u):
    n, kt, ke = params.gear_ratio, params.torque_constant_nm_per_a, params.back_emf_v_s_per_rad
    applied = float(np.clip(u, -params.voltage_limit_v, params.voltage_limit_v))
    # J ω̇ = N kt i − b ω = 0 and u = R i + N ke ω.
    omega = n * kt * applied / (params.resistance_ohm * params.viscous_friction_nm_s_per_rad
                                + n * n * kt * ke)
    axis = motor.MotorAxis(params)
    for _ in range(40):
        axis.step(u, 50.0)
    np.testing.assert_allclose(axis.speed_radps, omega, rtol=1e-6, atol=1e-12)
    # The current is small (friction only): a 50 s matrix exponential leaves ~1e-11 A of rounding.
    np.testing.assert_allclose(axis.current_a, params.viscous_friction_nm_s_per_rad * omega
                               / (n * kt), rtol=1e-6, atol=1e-10)


# -- tracker head --------------------------------------------------------------------------------

@given(finite(-1e4, 1e4))
def test_wrapped_angle_lies_in_half_open_range_and_is_congruent(angle):
    wrapped = float(tracker_head.wrap_angle_rad(angle))
    assert -math.pi <= wrapped < math.pi
    assert abs(math.remainder(wrapped - angle, 2 * math.pi)) < 1e-9


@given(finite(-3.0, 3.0), finite(-1.2, 1.2), finite(0.5, 30.0), finite(0.1, 10.0))
def test_spherical_measurement_is_the_encoder_direction_without_spot_and_nan_when_unlocked(
        az, el, length_m, gain):
    assert tracker_head.spherical_measurement(np.array([az, el]), np.zeros(2), length_m,
                                              gain) == pytest.approx((length_m, az, el),
                                                                     abs=1e-12)
    _, az_nan, el_nan = tracker_head.spherical_measurement(np.array([az, el]),
                                                           np.full(2, math.nan), length_m, gain)
    assert math.isnan(az_nan) and math.isnan(el_nan)


@given(finite(0.5, 40.0), finite(1.0, 1.0005), st.integers(0, 2**32 - 1))
def test_noise_free_interferometer_reads_l_n_over_n0_to_its_resolution(length_m, index, seed):
    params = tracker_head.TrackerHeadParams(distance_noise_m=0.0)
    head = tracker_head.TrackerHead(params, np.random.default_rng(seed))
    n0 = 1.0 + 2.7e-4
    reading = head.raw_distance_m(length_m, index, n0)
    assert abs(reading - length_m * index / n0) <= 0.5 * params.ifm_resolution_m * (1 + 1e-6)
    assert abs(reading / params.ifm_resolution_m - round(reading / params.ifm_resolution_m)) \
        < 1e-6


@given(vector(2, -3.0, 3.0), vector(2, -3.0, 3.0), finite(1e-4, 1e-2))
def test_ideal_pointing_without_lag_or_noise_lands_on_the_target(start, target, dt_s):
    params = tracker_head.TrackerHeadParams(ideal_lag_s=0.0, ideal_noise_rad=0.0,
                                            encoder_noise_azimuth_rad=0.0,
                                            encoder_noise_elevation_rad=0.0)
    head = tracker_head.TrackerHead(params, np.random.default_rng(0), start)
    angles = head.point_ideal(target[0], target[1], dt_s)
    np.testing.assert_allclose(tracker_head.wrap_angle_rad(angles - target), 0.0, atol=1e-12)
    step = tracker_head.encoder_step_rad(params)
    assert np.all(np.abs(head.encoder_angles_rad() - angles) <= 0.5 * step * (1 + 1e-9))


@given(vector(2, -30.0, 30.0), finite(1e-4, 1e-2), st.integers(1, 5))
def test_closed_loop_head_integrates_each_axis_like_its_motor(voltages, dt_s, steps):
    params = tracker_head.TrackerHeadParams()
    head = tracker_head.TrackerHead(params, np.random.default_rng(0))
    az_motor, el_motor = tracker_head.axis_motor_params(params)
    x_az, x_el = np.zeros(3), np.zeros(3)
    for _ in range(steps):
        head.step(voltages, dt_s)
        x_az = motor.step(x_az, voltages[0], dt_s, az_motor)
        x_el = motor.step(x_el, voltages[1], dt_s, el_motor)
    np.testing.assert_allclose(head.true_angles_rad, [x_az[2], x_el[2]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(head.currents_a, [x_az[0], x_el[0]], rtol=1e-12, atol=1e-15)


# -- tracker status ------------------------------------------------------------------------------

@given(st.booleans(), st.booleans(), st.booleans(), st.booleans(), st.booleans())
def test_only_a_sample_without_any_fault_is_all_ok(trigger_ok, seen, exceeded, warning, valid):
    status = tracker_status.sample_status(trigger_ok, seen, exceeded, warning, valid)
    assert (status == SampleStatus.ALL_OK) == (trigger_ok and seen and not exceeded and valid
                                               and not warning)
    if not trigger_ok:
        assert status == SampleStatus.TRIGGER_TIME_VIOLATION
    elif not seen:
        assert status == SampleStatus.NO_TARGET


@given(finite(0.0, 100.0), finite(0.0, 100.0), st.booleans(), st.sampled_from(DistancePhase))
def test_tracker_is_ready_only_warm_locked_and_with_a_valid_distance(tau, warm_up, beam, phase):
    state = tracker_status.tracker_state(tau, warm_up, beam, phase)
    assert (state == TrackerState.WARMING_UP) == (tau < warm_up)
    assert (state == TrackerState.READY) == (tau >= warm_up and beam
                                             and phase == DistancePhase.VALID)


# -- distance modes ------------------------------------------------------------------------------

@given(st.sampled_from(distance_modes.DISTANCE_MODES), finite(0.0, 0.05),
       st.lists(st.booleans(), min_size=1, max_size=80), finite(1.0, 20.0))
def test_distance_is_valid_only_when_its_meter_says_so_and_exact_without_noise(
        mode, acquisition_s, beam, optical_m):
    params = distance_modes.DistanceModeParams(mode=mode, adm_accuracy_constant_m=0.0,
                                               adm_accuracy_per_m=0.0,
                                               adm_acquisition_time_s=acquisition_s)
    meter = distance_modes.DistanceMeter(params, np.random.default_rng(0))
    broken, back_at = False, None
    for k, on in enumerate(beam):
        tau = k * 1e-3
        ifm = optical_m + 1e-4  # an IFM counting with an offset since it was last set
        distance = meter.update(tau, on, ifm, optical_m, optical_m)
        assert math.isnan(distance) == (meter.phase != DistancePhase.VALID)
        if not on:
            assert meter.phase == DistancePhase.LOST
            broken, back_at = True, None
            continue
        back_at = tau if back_at is None else back_at
        if broken and mode == 'ifm':
            assert meter.phase == DistancePhase.LOST  # the count is lost until homing
        if broken and mode != 'ifm':
            assert (meter.phase == DistancePhase.VALID) == (tau >= back_at + acquisition_s)
        if not math.isnan(distance):
            # ADM: the optical distance; IFM never broken: as it counts; else set by the ADM.
            expected = ifm if not broken and mode != 'adm' else optical_m
            assert distance == pytest.approx(expected, abs=1e-12)


@given(st.sampled_from(distance_modes.DISTANCE_MODES), finite(0.0, 20.0), st.booleans())
def test_homing_takes_its_time_whatever_the_beam_does(mode, homing_s, beam_at_end):
    params = distance_modes.DistanceModeParams(mode=mode, homing_time_s=homing_s)
    meter = distance_modes.DistanceMeter(params, np.random.default_rng(0))
    assert meter.request_homing(0.0) == (mode != 'adm')
    if mode == 'adm':
        return
    assert math.isnan(meter.update(0.5 * homing_s, False, 5.0, 5.0, 5.0))
    meter.update(homing_s, beam_at_end, 5.0, 5.0, 5.0)
    assert meter.phase == (DistancePhase.VALID if beam_at_end else DistancePhase.LOST)


# -- visibility ----------------------------------------------------------------------------------

positions = vector(3, -30.0, 30.0).filter(lambda p: np.linalg.norm(p) > 0.2)


@given(positions, vector(3, -10.0, 10.0), vector(3, -50.0, 50.0), vector(3))
def test_visibility_limits_use_the_motion_across_the_line_of_sight(p, v, a, axis):
    assume(np.linalg.norm(axis) > 1e-3)
    params = visibility.VisibilityParams()
    check = visibility.check_visibility(params, p, v, a, axis)
    los = p / np.linalg.norm(p)
    speed = np.linalg.norm(v - (v @ los) * los)
    accel = np.linalg.norm(a - (a @ los) * los)
    # √(|a|² − (a·l)²) loses half the digits when a is nearly along the line of sight.
    np.testing.assert_allclose([check.lateral_speed_mps, check.lateral_acceleration_mps2],
                               [speed, accel], rtol=1e-9,
                               atol=1e-7 * (np.linalg.norm(v) + np.linalg.norm(a)))
    ratio = max(speed / params.max_lateral_speed_mps,
                accel / params.max_lateral_acceleration_mps2)
    if abs(ratio - 1.0) > 1e-6:
        assert check.speed_exceeded == (ratio > 1.0)
    assert not (check.speed_warning and check.speed_exceeded)
    incidence = math.acos(np.clip(-(p @ axis) / np.linalg.norm(p) / np.linalg.norm(axis), -1, 1))
    np.testing.assert_allclose(check.incidence_rad, incidence, atol=1e-7)
    assert check.in_range == (0.1 <= np.linalg.norm(p) <= 35.0)


@given(positions, st.integers(0, 2))
def test_non_finite_smr_position_is_never_on_target(p, which):
    p = p.copy()
    p[which] = math.nan
    check = visibility.check_visibility(visibility.VisibilityParams(), p, np.zeros(3),
                                        np.zeros(3), -p)
    assert not check.on_target


@given(positions, non_finite, st.integers(0, 5))
def test_non_finite_target_motion_is_never_a_good_sample(p, value, which):
    motion = np.zeros(6)
    motion[which] = value
    try:
        check = visibility.check_visibility(visibility.VisibilityParams(), p, motion[:3],
                                            motion[3:], -p)
    except ValueError:
        return
    assert check.speed_exceeded or not check.on_target


@given(vector(3, -5.0, 5.0), vector(3, -2.0, 2.0), vector(3, -5.0, 5.0), finite(1e-4, 1e-2))
def test_target_motion_differences_are_exact_for_constant_acceleration(p0, v0, a0, dt_s):
    motion = visibility.TargetMotion()
    for k in range(4):
        t = k * dt_s
        velocity, acceleration = motion.update(p0 + v0 * t + 0.5 * a0 * t * t,
                                               dt_s if k else 0.0)
        if k >= 1:  # backward difference: the velocity half a step back
            np.testing.assert_allclose(velocity, v0 + a0 * (t - 0.5 * dt_s), atol=1e-7)
        if k >= 2:
            np.testing.assert_allclose(acceleration, a0, atol=1e-4)


# -- occlusion -----------------------------------------------------------------------------------

windows = st.lists(st.tuples(finite(0.0, 50.0), finite(1e-3, 10.0)), max_size=4)


@given(windows, finite(0.0, 70.0))
def test_beam_is_blocked_exactly_inside_a_window(pairs, tau_s):
    flat = tuple(v for start, length in pairs for v in (start, start + length))
    params = occlusion.OcclusionParams(windows_s=flat)
    inside = any(start <= tau_s < start + length for start, length in pairs)
    assert occlusion.beam_blocked(params, tau_s) == inside


@given(st.one_of(st.just((1.0,)), st.just((2.0, 1.0)), st.just((1.0, 1.0))))
def test_occlusion_rejects_malformed_windows(flat):
    with pytest.raises(ValueError, match='windows_s'):
        occlusion.OcclusionParams(windows_s=flat)


# -- obstacles -----------------------------------------------------------------------------------

def one_obstacle(kind, centre, velocity, radius, axis=(0.0, 0.0, 1.0), length=0.0):
    return obstacles.ObstacleParams(kinds=(kind,), start_position_m=tuple(centre),
                                    velocity_mps=tuple(velocity), radius_m=(radius,),
                                    axis=tuple(axis), length_m=(length,))


@given(vector(3, -3.0, 3.0), vector(3, -1.0, 1.0), finite(0.01, 1.0), vector(3, -4.0, 4.0),
       finite(0.0, 2.0))
def test_sphere_signed_distance_and_normal_are_closed_form(centre, velocity, radius, p, tau):
    params = one_obstacle('sphere', centre, velocity, radius)
    rel = p - (centre + velocity * tau)
    assume(np.linalg.norm(rel) > 1e-6)
    distance, normal = obstacles.signed_distance_m(params, p[None], np.array([tau]))
    np.testing.assert_allclose(distance[0, 0], np.linalg.norm(rel) - radius, atol=1e-12)
    np.testing.assert_allclose(normal[0, 0], rel / np.linalg.norm(rel), atol=1e-12)


@given(vector(3, -2.0, 2.0), vector(3).filter(lambda u: np.linalg.norm(u) > 0.1),
       finite(0.05, 1.0), finite(0.1, 2.0), vector(3, -3.0, 3.0))
def test_cylinder_signed_distance_is_closed_form_and_its_normal_is_the_gradient(
        centre, axis, radius, length, p):
    params = one_obstacle('cylinder', centre, (0.0, 0.0, 0.0), radius, axis, length)
    u = axis / np.linalg.norm(axis)
    along = (p - centre) @ u
    rho = np.linalg.norm(p - centre - along * u)
    e_rho, e_axis = rho - radius, abs(along) - 0.5 * length
    expected = (math.hypot(max(e_rho, 0.0), max(e_axis, 0.0)) if max(e_rho, e_axis) > 0
                else max(e_rho, e_axis))
    distance, normal = obstacles.signed_distance_m(params, p[None], np.zeros(1))
    np.testing.assert_allclose(distance[0, 0], expected, atol=1e-12)
    assume(abs(e_rho - e_axis) > 1e-3 and rho > 1e-3 and abs(e_rho) > 1e-3
           and abs(e_axis) > 1e-3)
    h = 1e-6
    grad = [(obstacles.signed_distance_m(params, (p + h * e)[None], np.zeros(1))[0][0, 0]
             - obstacles.signed_distance_m(params, (p - h * e)[None], np.zeros(1))[0][0, 0])
            / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(normal[0, 0], grad, atol=1e-5)


@given(st.sampled_from(['sphere', 'cylinder']), vector(3, -2.0, 2.0),
       vector(3).filter(lambda u: np.linalg.norm(u) > 0.1), finite(0.05, 1.0), finite(0.1, 2.0),
       vector(3, -4.0, 4.0), finite(0.0, 0.1))
def test_segment_hits_agree_with_a_dense_sampling_of_the_segment(kind, centre, axis, radius,
                                                                 length, end, grow):
    params = one_obstacle(kind, centre, (0.0, 0.0, 0.0), radius, axis, length)
    u = axis / np.linalg.norm(axis) if kind == 'cylinder' else np.zeros(3)
    points = np.linspace(0.0, 1.0, 4001)[:, None] * end
    rel = points - centre
    along = rel @ u
    rho = np.linalg.norm(rel - along[:, None] * u, axis=1)
    # Inside the grown body: radius + grow around the centre (axis), half-length + grow along it.
    slack = np.maximum(rho - radius - grow,
                       np.abs(along) - 0.5 * length - grow if kind == 'cylinder' else -np.inf)
    assume(np.abs(slack).min() > 2e-3 * max(1.0, np.linalg.norm(end)))  # clear of the boundary
    hit = obstacles.segment_hits(params, np.zeros(3), end, 0.0, grow)[0]
    assert hit == bool(np.any(slack <= 0.0))


@given(st.sampled_from(['sphere', 'cylinder']), vector(3, -3.0, 3.0))
def test_no_obstacles_never_block_and_params_reject_mismatched_lists(kind, p):
    assert not obstacles.beam_blocked_by_obstacles(p, obstacles.ObstacleParams(), 0.0)
    with pytest.raises(ValueError, match='radius_m'):
        obstacles.ObstacleParams(kinds=(kind,), start_position_m=(0.0, 0.0, 1.0),
                                 velocity_mps=(0.0, 0.0, 0.0), radius_m=(), axis=(0.0, 0.0, 1.0),
                                 length_m=(1.0,))


# -- path adjustment -----------------------------------------------------------------------------

@given(vector(4, -2.0, 2.0).filter(lambda g: np.linalg.norm(g) > 0.1), finite(-1.0, 1.0))
def test_least_distance_of_one_half_space_is_its_projection(g, h):
    z = path_adjustment.least_distance(g[None], np.array([h]))
    np.testing.assert_allclose(z, max(h, 0.0) * g / (g @ g), atol=1e-12)


@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_least_distance_solution_is_feasible_and_no_longer_than_any_feasible_point(seed, m):
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((m, 4))
    feasible = rng.standard_normal(4)
    h = g @ feasible - rng.uniform(0.0, 1.0, m)  # `feasible` satisfies every constraint
    z = path_adjustment.least_distance(g, h)
    assert np.all(g @ z >= h - 1e-9)
    assert np.linalg.norm(z) <= np.linalg.norm(feasible) + 1e-9


@given(vector(4, -3.0, 3.0), vector(3, -1.0, 1.0), finite(1e-3, 0.1))
def test_jerk_of_a_cubic_path_is_six_times_its_cubic_coefficient(c, direction, dt_s):
    tau = np.arange(12) * dt_s
    path = np.outer(np.polyval(c, tau), direction)
    np.testing.assert_allclose(path_adjustment.jerk_mps3(tau, path),
                               np.tile(6.0 * c[0] * direction, (9, 1)), atol=1e-6 * (
                                   1.0 + np.abs(c).max() / dt_s ** 3))


@settings(max_examples=10)
@given(finite(-0.1, 0.1), finite(-0.1, 0.1), finite(0.05, 0.15))
def test_adjusted_path_keeps_the_margin_and_joins_the_original_smoothly(dy, dz, radius):
    tau = np.linspace(0.0, 2.0, 401)
    path = np.column_stack([np.linspace(-1.0, 1.0, tau.size), np.zeros(tau.size),
                            np.zeros(tau.size)])
    ball = one_obstacle('sphere', (0.0, dy, dz), (0.0, 0.0, 0.0), radius)
    params = path_adjustment.PathAdjustmentParams(clearance_margin_m=0.03)
    result = path_adjustment.adjust_path(tau, path, ball, params)
    assert result.converged
    clearance = np.linalg.norm(result.adjusted_m - (0.0, dy, dz), axis=1) - radius
    assert clearance.min() >= 0.03 - 1e-9
    np.testing.assert_allclose(result.adjusted_m[[0, -1]], path[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(path_adjustment.deformation_m(result, tau),
                               result.adjusted_m - path, atol=1e-12)
    metrics = path_adjustment.path_metrics(tau, path, result.adjusted_m, ball)
    np.testing.assert_allclose(metrics.min_clearance_m, [clearance.min()], atol=1e-12)


def test_path_adjustment_rejects_an_obstacle_at_the_window_end():
    tau = np.linspace(0.0, 2.0, 201)
    path = np.zeros((tau.size, 3))
    with pytest.raises(ValueError, match='clearance_margin_m'):
        path_adjustment.adjust_path(tau, path, one_obstacle('sphere', (0.0, 0.0, 0.0),
                                                            (0.0, 0.0, 0.0), 0.1),
                                    dataclasses.replace(path_adjustment.PathAdjustmentParams()))

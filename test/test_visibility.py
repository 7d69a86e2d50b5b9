"""Visibility limits: acceptance angle, range, lateral tracking speed and acceleration, and what
they do to the tracker's samples."""

import math

import numpy as np
import pytest

from trackerpose_ros.calibration.nest_scenario import NestScenario
from trackerpose_ros.core.devices import TrackerDevice
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.core.scenario import Scenario, ScenarioParams
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.tracker_status import SampleStatus
from trackerpose_ros.core.visibility import (
    STANDARD_GRAVITY_MPS2,
    TargetMotion,
    VisibilityParams,
    check_visibility,
    incidence_angle_rad,
)

P = np.array([4.0, 0.0, 0.0])
FACING = np.array([-1.0, 0.0, 0.0])
ZERO = np.zeros(3)


def test_defaults_are_the_cited_figures():
    p = VisibilityParams()
    assert p.acceptance_angle_rad == pytest.approx(math.radians(30.0))
    assert p.smr_axis_flange == (0.0, 0.0, 1.0)
    assert (p.min_range_m, p.max_range_m) == (0.1, 35.0)
    assert p.max_lateral_speed_mps == 4.0
    assert p.max_lateral_acceleration_mps2 == pytest.approx(2 * 9.80665)


def test_bad_limits_are_rejected_with_their_names():
    with pytest.raises(ValueError, match='max_range_m .* must exceed min_range_m'):
        VisibilityParams(min_range_m=5.0, max_range_m=2.0)
    with pytest.raises(ValueError, match='smr_axis_flange must not be the zero vector'):
        VisibilityParams(smr_axis_flange=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r'acceptance_angle_rad \[rad\]'):
        from_mapping(VisibilityParams, {'acceptance_angle_rad': 4.0})


@pytest.mark.parametrize('angle_deg', [0.0, 10.0, 29.0, 31.0, 90.0, 180.0])
def test_incidence_is_the_angle_between_the_smr_axis_and_the_line_to_the_tracker(angle_deg):
    a = math.radians(angle_deg)
    axis = np.array([-math.cos(a), math.sin(a), 0.0]) * 3.0  # any length
    assert incidence_angle_rad(P, axis) == pytest.approx(a, abs=1e-12)
    check = check_visibility(VisibilityParams(), P, ZERO, ZERO, axis)
    assert check.facing == (angle_deg <= 30.0)
    assert check.on_target == (angle_deg <= 30.0)


@pytest.mark.parametrize(('distance_m', 'in_range'), [(0.05, False), (0.1, True), (4.0, True),
                                                      (35.0, True), (40.0, False)])
def test_range_limits(distance_m, in_range):
    check = check_visibility(VisibilityParams(), np.array([0.0, distance_m, 0.0]), ZERO, ZERO,
                             np.array([0.0, -1.0, 0.0]))
    assert check.distance_m == pytest.approx(distance_m)
    assert check.in_range == in_range and check.on_target == in_range


@pytest.mark.parametrize(('speed_mps', 'warning', 'exceeded'), [
    (1.0, False, False), (3.3, True, False), (4.0, True, False), (4.1, False, True)])
def test_lateral_speed_limit_and_warning(speed_mps, warning, exceeded):
    # Velocity at 30° to the line of sight: its lateral part is half of it.
    v = 2 * speed_mps * np.array([math.sqrt(0.75), 0.5, 0.0])
    check = check_visibility(VisibilityParams(), P, v, ZERO, FACING)
    assert check.lateral_speed_mps == pytest.approx(speed_mps, rel=1e-12)
    assert (check.speed_warning, check.speed_exceeded) == (warning, exceeded)
    assert check.on_target


def test_radial_motion_does_not_count_against_the_tracking_limits():
    check = check_visibility(VisibilityParams(), P, np.array([50.0, 0, 0]),
                             np.array([500.0, 0, 0]), FACING)
    assert check.lateral_speed_mps == 0.0 and check.lateral_acceleration_mps2 == 0.0
    assert not (check.speed_warning or check.speed_exceeded)


def test_lateral_acceleration_beyond_2_g_loses_lock():
    a = np.array([0.0, 0.0, 2.05 * STANDARD_GRAVITY_MPS2])
    assert check_visibility(VisibilityParams(), P, ZERO, a, FACING).speed_exceeded
    assert check_visibility(VisibilityParams(), P, ZERO, 0.9 * a, FACING).speed_warning


def test_target_motion_on_a_circle_about_the_tracker():
    # p_k = R (cos ωt_k, sin ωt_k, 0): the backward chord has lateral part R sin(ω dt) / dt and
    # the second difference points at the centre, so across p_k it is |Δ²p| sin(ω dt) / dt².
    radius, omega, dt = 4.0, 10.0, 1e-3
    motion = TargetMotion()
    for k in range(5):
        p = radius * np.array([math.cos(omega * k * dt), math.sin(omega * k * dt), 0.0])
        v, a = motion.update(p, dt if k else 0.0)
    check = check_visibility(VisibilityParams(), p, v, a, -p)
    np.testing.assert_allclose(check.lateral_speed_mps, radius * math.sin(omega * dt) / dt,
                               rtol=1e-9)
    centripetal = radius * (2 - 2 * math.cos(omega * dt)) / dt ** 2
    np.testing.assert_allclose(check.lateral_acceleration_mps2,
                               centripetal * math.sin(omega * dt), rtol=1e-6)


def test_target_motion_needs_history_and_restarts_on_a_zero_step():
    motion = TargetMotion()
    v, a = motion.update(P, 0.0)
    assert not any(v) and not any(a)
    v, a = motion.update(P + [0.0, 1e-3, 0.0], 1e-3)
    np.testing.assert_allclose(v, [0.0, 1.0, 0.0], atol=1e-12)
    assert not any(a)
    _, a = motion.update(P + [0.0, 3e-3, 0.0], 1e-3)
    np.testing.assert_allclose(a, [0.0, 1000.0, 0.0], rtol=1e-9)
    v, a = motion.update(P, 0.0)
    assert not any(v) and not any(a)


# --- in the tracker ----------------------------------------------------------------------------

def device(scenario=None, **visibility):
    scenario = scenario or Scenario(ScenarioParams())
    return TrackerDevice(scenario, TrackerHeadParams(), TrackerModeParams(),
                         np.random.default_rng(0), visibility=VisibilityParams(**visibility))


def test_incidence_on_the_default_trajectory_is_the_flange_z_axis_against_the_line_of_sight():
    tracker = device()
    for k, tau in enumerate(np.arange(0.0, 20.0, 2.5)):
        sample = tracker.trigger(float(tau), 0.0 if k == 0 else 2.5, np.zeros(2))
        truth = tracker.scenario.robot(float(tau))
        axis = truth.rotation_tracker_flange[:, 2]
        to_tracker = -truth.p_smr_m / np.linalg.norm(truth.p_smr_m)
        expected = math.acos(float(axis @ to_tracker))
        assert sample.visibility.incidence_rad == pytest.approx(expected, abs=1e-9)
        assert sample.visibility.on_target


def test_an_smr_turned_away_returns_no_light():
    tracker = device(smr_axis_flange=(1.0, 0.0, 0.0))
    sample = tracker.trigger(0.0, 0.0, np.zeros(2))
    assert sample.visibility.incidence_rad > math.radians(60.0)
    reading = tracker.read(sample, np.zeros(2))
    assert reading.status == SampleStatus.NO_TARGET and reading.spherical is None


def test_an_smr_in_a_nest_faces_the_tracker():
    # A nest beside the tracker, where the parked flange's axis points far away from the beam.
    nest = NestScenario(ScenarioParams(), np.array([0.5, 4.0, 0.0]))
    sample = device(nest).trigger(0.0, 0.0, np.zeros(2))
    assert sample.visibility.incidence_rad == pytest.approx(0.0, abs=1e-7)
    assert sample.visibility.on_target


@pytest.mark.parametrize(('fraction', 'status'), [(0.5, SampleStatus.SPEED_EXCEEDED),
                                                  (1.1, SampleStatus.SPEED_WARNING),
                                                  (2.0, SampleStatus.ALL_OK)])
def test_tracking_speed_limit_sets_the_sample_status(fraction, status):
    # The limit as a fraction of the SMR's lateral speed at τ = 3 s (robot_motion's velocity).
    scenario = Scenario(ScenarioParams())
    truth = scenario.robot(3.0)
    los = truth.p_smr_m / np.linalg.norm(truth.p_smr_m)
    lateral = np.linalg.norm(truth.v_smr_mps - (truth.v_smr_mps @ los) * los)
    tracker = device(scenario, max_lateral_speed_mps=fraction * lateral)
    for k, tau in enumerate((2.998, 2.999, 3.0)):
        sample = tracker.trigger(tau, 0.0 if k == 0 else 1e-3, np.zeros(2))
    np.testing.assert_allclose(sample.visibility.lateral_speed_mps, lateral, rtol=1e-2)
    assert tracker.read(sample, np.zeros(2)).status == status

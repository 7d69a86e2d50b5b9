"""Per-sample status and tracker state: precedence, codes, warm-up, trigger-time violations."""

import itertools

import numpy as np
import pytest

from trackerpose_ros.core.devices import TrackerDevice
from trackerpose_ros.core.distance_modes import DistancePhase
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.core.scenario import Scenario, ScenarioParams
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.tracker_status import (
    SampleStatus,
    TrackerState,
    TrackerStatusParams,
    sample_status,
    tracker_state,
)

S = SampleStatus


def test_codes_are_the_documented_ones():
    assert [(s.name, s.value) for s in SampleStatus] == [
        ('ALL_OK', 0), ('SPEED_WARNING', 1), ('SPEED_EXCEEDED', 2), ('NO_TARGET', 3),
        ('NO_DISTANCE', 4), ('TRIGGER_TIME_VIOLATION', 5)]
    assert [s.name for s in TrackerState] == ['WARMING_UP', 'READY', 'BUSY', 'NOT_READY']


def expected_status(trigger_ok, seen, exceeded, warning, distance):
    """The precedence list of core/tracker_status.py, written out as a table lookup."""
    for condition, status in ((not trigger_ok, S.TRIGGER_TIME_VIOLATION), (not seen, S.NO_TARGET),
                              (exceeded, S.SPEED_EXCEEDED), (not distance, S.NO_DISTANCE),
                              (warning, S.SPEED_WARNING)):
        if condition:
            return status
    return S.ALL_OK


@pytest.mark.parametrize('flags', list(itertools.product((False, True), repeat=5)))
def test_status_follows_the_precedence(flags):
    assert sample_status(*flags) == expected_status(*flags)


def test_only_a_sample_with_everything_right_is_all_ok():
    oks = [f for f in itertools.product((False, True), repeat=5) if sample_status(*f) == S.ALL_OK]
    assert oks == [(True, True, False, False, True)]


@pytest.mark.parametrize(('tau_s', 'beam', 'phase', 'state'), [
    (0.5, True, DistancePhase.VALID, TrackerState.WARMING_UP),
    (0.5, False, DistancePhase.LOST, TrackerState.WARMING_UP),
    (2.0, True, DistancePhase.VALID, TrackerState.READY),
    (2.0, True, DistancePhase.ACQUIRING, TrackerState.BUSY),
    (2.0, False, DistancePhase.HOMING, TrackerState.BUSY),
    (2.0, True, DistancePhase.LOST, TrackerState.NOT_READY),
    (2.0, False, DistancePhase.LOST, TrackerState.NOT_READY),
])
def test_tracker_state(tau_s, beam, phase, state):
    assert tracker_state(tau_s, 1.0, beam, phase) == state


def test_bad_status_parameters_are_named():
    with pytest.raises(ValueError, match=r'min_trigger_interval_s \[s\]'):
        from_mapping(TrackerStatusParams, {'min_trigger_interval_s': -1e-3})
    assert TrackerStatusParams().min_trigger_interval_s == 1e-3


def device(**status):
    return TrackerDevice(Scenario(ScenarioParams()), TrackerHeadParams(), TrackerModeParams(),
                         np.random.default_rng(1), status=TrackerStatusParams(**status))


def readings(tracker, taus):
    out = []
    for k, tau in enumerate(taus):
        sample = tracker.trigger(tau, 0.0 if k == 0 else tau - taus[k - 1], np.zeros(2))
        out.append(tracker.read(sample, np.zeros(2)))
    return out


def test_triggers_faster_than_the_tracker_rate_are_violations():
    # 2 kHz triggers on a 1 kHz tracker: it takes every other one.
    statuses = [r.status for r in readings(device(), [k * 5e-4 for k in range(10)])]
    assert statuses == [S.ALL_OK, S.TRIGGER_TIME_VIOLATION] * 5
    # 2.5 kHz: taken at 0 and 1.2 ms (0.4 and 0.8 ms are too soon after 0), 2.4 ms ...
    statuses = [r.status for r in readings(device(), [k * 4e-4 for k in range(9)])]
    assert statuses == [S.ALL_OK, S.TRIGGER_TIME_VIOLATION, S.TRIGGER_TIME_VIOLATION] * 3


def test_a_violating_trigger_has_no_measurement_and_keeps_the_tracker_ready():
    first, second = readings(device(), [0.0, 5e-4])
    assert first.spherical is not None and second.spherical is None
    assert second.state == TrackerState.READY and not second.ok


def test_warm_up_is_reported_as_the_state_only():
    out = readings(device(warm_up_s=0.005), [k * 1e-3 for k in range(10)])
    assert [r.state for r in out] == [TrackerState.WARMING_UP] * 5 + [TrackerState.READY] * 5
    assert all(r.ok for r in out)


def test_a_spot_far_off_centre_is_a_speed_warning_not_a_point():
    """A realtime run that lost the loop put out ALL_OK points with the spot 7-10 mm off centre,
    40-90 µm wrong (walkthrough). Beyond spot_warning_offset_m the sample is a SPEED_WARNING:
    no point, the tracker still READY."""
    tracker = device()
    for k, (spot, status) in enumerate((((1.4e-3, 1.4e-3), S.ALL_OK),       # 1.98 mm
                                        ((1.5e-3, 1.5e-3), S.SPEED_WARNING),  # 2.12 mm
                                        ((0.0, -9e-3), S.SPEED_WARNING),
                                        ((0.0, 0.0), S.ALL_OK))):
        sample = tracker.trigger(k * 1e-3, 0.0 if k == 0 else 1e-3, np.zeros(2))
        reading = tracker.read(sample, np.array(spot))
        assert reading.status == status, spot
        assert (reading.spherical is None) == (status != S.ALL_OK)
        assert reading.state == TrackerState.READY


def test_the_psd_error_at_the_warning_offset_is_below_the_angle_noise():
    """The threshold's reason (TrackerStatusParams): the pin-cushion error of the default PSD at
    a 2 mm spot is 1 µm on the PSD, 0.5 µm across the beam at the SMR, below the angle noise at
    1 m (σ_az · 1 m = 2.4 µm); at 9 mm it is 91 µm on the PSD."""
    from trackerpose_ros.core.psd import PsdParams, spot_xy

    psd = PsdParams(tilt_rad=0.0)
    offset = TrackerStatusParams().spot_warning_offset_m

    def error_m(radius_m):
        x, _ = spot_xy(radius_m / 2.0, 0.0, psd)  # the spot is twice the lateral offset
        return x - radius_m

    assert error_m(offset) == pytest.approx(psd.nonlinearity * offset ** 3
                                            / (0.4 * psd.effective_length_m) ** 2, rel=1e-9)
    assert error_m(offset) / 2.0 < TrackerHeadParams().encoder_noise_azimuth_rad * 1.0 / 4
    assert error_m(offset) == pytest.approx(1e-6, rel=1e-9)
    assert error_m(9e-3) == pytest.approx(91.1e-6, rel=1e-3)

"""Distance modes: beam-break behaviour of IFM, ADM and IFM set by ADM, homing, ADM noise, and the
recovery of each mode in the beam_break scenario (beam blocked 5.0–5.5 s) on the offline blocks."""

import math

import numpy as np
import pytest

from trackerpose_ros import config as cfg
from trackerpose_ros.core.centroid import FpgaCentroid
from trackerpose_ros.core.devices import PsdDevice, TrackerDevice
from trackerpose_ros.core.distance_modes import (
    DistanceMeter,
    DistanceModeParams,
    DistancePhase,
    MeterState,
    adm_sigma_m,
    next_state,
)
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.tracker_status import SampleStatus
from trackerpose_ros.sim.rig import rig_params

VALID, LOST, ACQUIRING, HOMING = (DistancePhase.VALID, DistancePhase.LOST,
                                  DistancePhase.ACQUIRING, DistancePhase.HOMING)
START = MeterState(VALID, math.nan)


def run_phases(mode, beam, dt=1e-3, **params):
    """Phases after each sample of a beam sequence (True = on target), 1 ms apart."""
    p = DistanceModeParams(mode=mode, **params)
    state, phases = START, []
    for k, on in enumerate(beam):
        state = next_state(state, p, k * dt, on)
        phases.append(state.phase)
    return phases


def test_defaults_are_the_cited_figures():
    p = DistanceModeParams()
    assert p.mode == 'ifm_set_by_adm'
    assert (p.adm_accuracy_constant_m, p.adm_accuracy_per_m) == (10e-6, 0.3e-6)
    # σ is half the MPE ±(10 µm + 0.3 µm/m · L): 5.6 µm at 4 m, 10.25 µm at 35 m.
    np.testing.assert_allclose(adm_sigma_m(p, 4.0), 5.6e-6, rtol=1e-12)
    np.testing.assert_allclose(adm_sigma_m(p, 35.0), 10.25e-6, rtol=1e-12)


def test_unknown_mode_is_rejected_with_the_choices():
    with pytest.raises(ValueError, match='mode = .laser. is not one of ifm, adm, ifm_set_by_adm'):
        DistanceModeParams(mode='laser')
    with pytest.raises(ValueError, match=r'adm_acquisition_time_s \[s\]'):
        from_mapping(DistanceModeParams, {'adm_acquisition_time_s': -1.0})


def test_ifm_only_stays_lost_after_a_break_whatever_the_beam_does():
    beam = [True] * 3 + [False] * 2 + [True] * 50
    assert run_phases('ifm', beam) == [VALID] * 3 + [LOST] * 52


@pytest.mark.parametrize('mode', ['adm', 'ifm_set_by_adm'])
def test_adm_modes_acquire_for_the_acquisition_time_after_the_beam_returns(mode):
    # Beam back at sample 5 (τ = 5 ms); 3.5 ms of acquisition: valid from τ = 9 ms.
    beam = [True] * 3 + [False] * 2 + [True] * 8
    phases = run_phases(mode, beam, adm_acquisition_time_s=3.5e-3)
    assert phases == [VALID] * 3 + [LOST] * 2 + [ACQUIRING] * 4 + [VALID] * 4


def test_a_break_during_acquisition_restarts_it():
    beam = [False, True, True, False, True, True, True, True]
    phases = run_phases('adm', beam, adm_acquisition_time_s=2.5e-3)
    assert phases == [LOST, ACQUIRING, ACQUIRING, LOST, ACQUIRING, ACQUIRING, ACQUIRING, VALID]


def test_zero_acquisition_time_reads_at_the_first_sample_with_the_beam_back():
    assert run_phases('ifm_set_by_adm', [False, True], adm_acquisition_time_s=0.0) == \
        [LOST, VALID]


def test_homing_ignores_the_beam_and_ends_valid_only_on_target():
    p = DistanceModeParams(mode='ifm', homing_time_s=2.0)
    homing = MeterState(HOMING, 3.0)
    assert next_state(homing, p, 2.5, False) == homing
    assert next_state(homing, p, 3.0, True).phase == VALID
    assert next_state(homing, p, 3.0, False).phase == LOST


def test_ifm_reading_passes_unchanged_until_a_break():
    meter = DistanceMeter(DistanceModeParams(mode='ifm'), np.random.default_rng(0))
    readings = [meter.update(k * 1e-3, True, 4.0 + 1e-6 * k, 4.0, 4.0) for k in range(10)]
    assert readings == [4.0 + 1e-6 * k for k in range(10)]


def test_homed_ifm_reads_the_optical_distance_plus_the_count_since_homing():
    meter = DistanceMeter(DistanceModeParams(mode='ifm', homing_time_s=0.01),
                          np.random.default_rng(0))
    assert math.isnan(meter.update(0.0, False, 4.0, 4.0, 4.0))
    assert math.isnan(meter.update(0.001, True, 4.0, 4.0, 4.0))
    assert meter.request_homing(0.001)
    assert math.isnan(meter.update(0.005, True, 4.0, 4.0, 4.0))
    # The count has drifted by 7 µm from the true optical distance while the beam was lost;
    # homing sets it on the home nest: the reading is the optical distance, then follows the count.
    assert meter.update(0.011, True, 4.2 + 7e-6, 4.2, 4.2) == pytest.approx(4.2, abs=1e-15)
    assert meter.update(0.012, True, 4.2 + 7e-6 + 3e-6, 4.2, 4.2) == pytest.approx(4.2 + 3e-6,
                                                                                abs=1e-15)


def test_adm_cannot_be_homed():
    meter = DistanceMeter(DistanceModeParams(mode='adm'), np.random.default_rng(0))
    assert not meter.request_homing(0.0)
    assert meter.phase == VALID


def test_adm_readings_are_unbiased_with_half_the_mpe_as_sigma():
    p = DistanceModeParams(mode='adm')
    meter = DistanceMeter(p, np.random.default_rng(5))
    distance = 12.0
    readings = np.array([meter.update(k * 1e-3, True, 0.0, distance, distance)
                         for k in range(20000)])
    sigma = 0.5 * (10e-6 + 0.3e-6 * distance)
    np.testing.assert_allclose(readings.mean(), distance, rtol=0, atol=5 * sigma / np.sqrt(20000))
    np.testing.assert_allclose(readings.std(), sigma, rtol=0.03)


def test_ifm_set_by_adm_keeps_the_adm_error_as_an_offset_until_the_next_break():
    p = DistanceModeParams(mode='ifm_set_by_adm', adm_acquisition_time_s=0.0)
    meter = DistanceMeter(p, np.random.default_rng(9))
    distance, offsets = 4.0, []
    for trial in range(4000):
        tau = trial * 1e-2
        meter.update(tau, False, distance, distance, distance)
        first = meter.update(tau + 1e-3, True, distance, distance, distance)
        # Afterwards the reading follows the IFM count with the same offset.
        assert meter.update(tau + 2e-3, True, distance + 5e-6, distance, distance) == \
            pytest.approx(first + 5e-6, abs=1e-12)
        offsets.append(first - distance)
    sigma = adm_sigma_m(p, distance)
    np.testing.assert_allclose(np.mean(offsets), 0.0, atol=5 * sigma / np.sqrt(4000))
    np.testing.assert_allclose(np.std(offsets), sigma, rtol=0.05)


# --- the beam_break scenario on the offline blocks ---------------------------------------------

@pytest.fixture(scope='module')
def beam_break_params():
    path = cfg.default_config_path()
    config = cfg.apply_scenario(cfg.load_rig_config(path), 'beam_break', path)
    # The blocks are driven without a controller: the head follows the SMR (ideal pointing).
    return rig_params(cfg.apply_set(config, ['tracker_head.pointing_mode=ideal']))


def run_blocks(params, mode, home_at_s=None, homing_time_s=0.1, start_s=4.8, end_s=5.8):
    """TrackerDevice → PsdDevice → FpgaCentroid → TrackerDevice.read, as the rig wires them;
    returns scenario times, statuses, distance errors against ``L·n/n0`` (NaN if none)."""
    scenario = Scenario(params.scenario)
    seed = params.scenario.timing.seed
    distance = DistanceModeParams(mode=mode, homing_time_s=homing_time_s)
    tracker = TrackerDevice(scenario, params.head, params.mode, block_rng(seed, 'head'),
                            distance, params.visibility, params.status,
                            block_rng(seed, 'distance'))
    psd = PsdDevice(scenario, params.psd, block_rng(seed, 'psd'))
    centroid = FpgaCentroid(params.centroid)
    taus = np.arange(round(start_s * 1000), round(end_s * 1000)) / 1000.0
    statuses, errors = [], []
    for k, tau in enumerate(taus):
        if home_at_s is not None and abs(tau - home_at_s) < 1e-9:
            assert tracker.request_homing(tau)
        head = tracker.trigger(tau, 0.0 if k == 0 else 1e-3, np.zeros(2))
        x_m, y_m, _ = centroid.process(psd.block(tau, head.true_angles_rad)[0])
        reading = tracker.read(head, np.array([x_m, y_m]))
        statuses.append(reading.status)
        errors.append(reading.spherical[0] - head.optical_distance_m if reading.ok
                      else math.nan)
    return taus, np.array(statuses), np.array(errors)


def first_good_after(taus, statuses, after_s):
    good = taus[(statuses == SampleStatus.ALL_OK) & (taus >= after_s - 1e-9)]
    return float(good[0])


def test_beam_break_scenario_blocks_the_beam_from_5_0_to_5_5_s(beam_break_params):
    assert beam_break_params.scenario.occlusion.windows_s == (5.0, 5.5)


@pytest.mark.parametrize('mode', ['adm', 'ifm_set_by_adm'])
def test_adm_modes_recover_by_the_acquisition_time_after_the_beam_returns(beam_break_params,
                                                                          mode):
    taus, statuses, errors = run_blocks(beam_break_params, mode)
    blocked = (taus >= 5.0 - 1e-9) & (taus < 5.5 - 1e-9)
    assert set(statuses[blocked]) == {SampleStatus.NO_TARGET}
    assert set(statuses[(taus >= 4.9) & ~blocked & (taus < 5.5)]) == {SampleStatus.ALL_OK}
    acquisition = beam_break_params.distance.adm_acquisition_time_s
    returning = (taus >= 5.5 - 1e-9) & (taus < 5.5 + acquisition - 1e-9)
    assert set(statuses[returning]) == {SampleStatus.NO_DISTANCE}
    assert first_good_after(taus, statuses, 5.5) == pytest.approx(5.5 + acquisition, abs=1e-9)
    assert np.all(statuses[taus >= 5.5 + acquisition - 1e-9] == SampleStatus.ALL_OK)
    sigma = adm_sigma_m(beam_break_params.distance, 4.0)
    after = errors[taus >= 5.6]
    if mode == 'adm':
        # Noisier: σ of the ADM, ≈ 4.7 × the IFM's 1.2 µm.
        np.testing.assert_allclose(np.std(after), sigma, rtol=0.15)
    else:
        # The IFM's noise around the offset the ADM set it with (|offset| < 4 σ_ADM).
        np.testing.assert_allclose(np.std(after), 1.2e-6, rtol=0.15)
        assert abs(np.mean(after)) < 4 * sigma


def test_ifm_only_reports_no_distance_after_the_break_until_homed(beam_break_params):
    taus, statuses, errors = run_blocks(beam_break_params, 'ifm', home_at_s=5.6,
                                        homing_time_s=0.1)
    lost = (taus >= 5.5 - 1e-9) & (taus < 5.7 - 1e-9)
    assert set(statuses[lost]) == {SampleStatus.NO_DISTANCE}
    assert np.all(np.isnan(errors[(taus >= 5.0 - 1e-9) & (taus < 5.7 - 1e-9)]))
    assert first_good_after(taus, statuses, 5.5) == pytest.approx(5.7, abs=1e-9)
    np.testing.assert_allclose(np.std(errors[taus >= 5.7 - 1e-9]), 1.2e-6, rtol=0.2)


def test_ifm_only_without_homing_never_recovers(beam_break_params):
    taus, statuses, _ = run_blocks(beam_break_params, 'ifm', end_s=6.0)
    assert set(statuses[taus >= 5.5 - 1e-9]) == {SampleStatus.NO_DISTANCE}


def test_distance_modes_experiment_reports_each_modes_recovery(tmp_path):
    from trackerpose_ros.experiments.distance_modes import HOMING_DELAY_S, WINDOWS
    from trackerpose_ros.experiments.registry import run_experiment

    numbers = run_experiment('distance_modes', tmp_path, seed=3, quick=True)['numbers']
    assert (tmp_path / 'distance_modes.png').stat().st_size > 0
    start_s, end_s, homing_s, _ = WINDOWS[True]
    acquisition_s = DistanceModeParams().adm_acquisition_time_s
    for mode in ('adm', 'ifm_set_by_adm'):
        assert numbers[mode]['recovery_s'] == pytest.approx(acquisition_s, abs=1e-6)
    # Homing starts at the last trigger before end + delay and lasts homing_s.
    assert numbers['ifm']['recovery_s'] == pytest.approx(HOMING_DELAY_S + homing_s - 1e-3,
                                                         abs=1e-6)
    for mode in ('ifm', 'adm', 'ifm_set_by_adm'):
        assert numbers[mode]['good_samples_while_blocked'] == 0
        assert numbers[mode]['status_durations_s']['NO_TARGET'] == pytest.approx(end_s - start_s)
    assert numbers['adm']['error_after_std_um'] > 3 * numbers['ifm_set_by_adm'][
        'error_after_std_um']

"""The fusion front end and stage: the rig's mounting, one estimate per trigger through an
occlusion, placeholders before the start, and the output delay against delayed sensors."""

import dataclasses
from collections import deque

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackerpose_ros.config import (
    apply_set,
    default_config_path,
    load_rig_config,
    node_names,
)
from trackerpose_ros.core.clock import RigTiming, TriggerClockParams
from trackerpose_ros.core.compensation import CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.kinematics import (
    RobotParams,
    flange_pose_tracker,
    pose_from_xyz_rpy,
    smr_position_tracker,
)
from trackerpose_ros.core.robot_motion import motion_sample
from trackerpose_ros.experiments import fusion as fusion_experiment
from trackerpose_ros.orchestrator import apply_run_options
from trackerpose_ros.schema import node_parameters
from trackerpose_ros.sim.fusion_stage import (
    FusionFrontEnd,
    FusionOutputParams,
    FusionStage,
    derived_conflicts,
    fusion_params,
    mounting,
)
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params
from trackerpose_ros.wiring import wire_trigger_clock

Q_TEST = np.array([0.3, -1.2, 1.1, -0.4, 1.3, 0.2])
DELAYS = ['imu_publisher.transport_delay_samples=50',
          'encoder_publisher.transport_delay_samples=30']
# The beam is blocked for the first 0.15 s (and the ADM reads 20 ms after it is back,
# tracker_head): every variant starts the filter at the first tracker point.
BLOCKED_START = ['all.occlusion.windows_s=[0.0, 0.15]']
DURATION_S = 0.45
MS = 1_000_000


@pytest.mark.parametrize('rpy', [(0.0, 0.0, np.pi / 2), (0.4, -0.3, 1.0)])
def test_mounting_puts_the_smr_where_the_kinematics_does(rpy):
    robot = RobotParams(flange_to_imu_rpy_rad=rpy)
    lever, q_imu_smr = mounting(robot)
    flange = flange_pose_tracker(robot, Q_TEST)
    imu = flange @ pose_from_xyz_rpy(robot.flange_to_imu_m, rpy)
    np.testing.assert_allclose(imu[:3, :3] @ lever + imu[:3, 3],
                               smr_position_tracker(robot, Q_TEST), atol=1e-14)
    smr = Rotation.from_matrix(imu[:3, :3]) * Rotation.from_quat(q_imu_smr)
    np.testing.assert_allclose(smr.as_matrix(), flange[:3, :3], atol=1e-14)  # smr ∥ tool0


def test_default_mounting_is_the_filters_hand_derived_default():
    lever, q = mounting(RobotParams())
    np.testing.assert_allclose(lever, EkfParams().lever_arm_m, atol=1e-15)
    np.testing.assert_allclose(q, EkfParams().imu_to_smr_xyzw, atol=1e-15)


def test_derived_fields_follow_the_rig_and_a_conflicting_setting_is_named():
    robot = RobotParams(flange_to_smr_m=(0.0, 0.0, 0.1))
    timing = RigTiming(trigger_rate_hz=500.0)
    derived = fusion_params(EkfParams(), robot, timing)
    assert (derived.output_rate_hz, derived.tracker_rate_hz) == (500.0, 500.0)
    np.testing.assert_allclose(derived.lever_arm_m, (0.02, 0.035, 0.085), atol=1e-15)
    assert derived_conflicts(EkfParams(), derived) == []
    assert derived_conflicts(derived, derived) == []
    wrong = dataclasses.replace(EkfParams(), lever_arm_m=(0.1, 0.0, 0.0))
    (conflict,) = derived_conflicts(wrong, derived)
    assert conflict.startswith('lever_arm_m = [0.1, 0.0, 0.0] (the rig gives [0.02, 0.035, 0.085]')
    with pytest.raises(ValueError, match='output_delay_s'):
        FusionOutputParams(output_delay_s=-1.0)


def rig_run(sets, duration_s, stages_for):
    params = rig_params(apply_set(load_rig_config(default_config_path()), sets))
    recording = Recording()
    Rig(params, stages=stages_for(params, recording)).run(duration_s, recording=recording)
    return params, recording


def truth_of(params, stamps_ns):
    timing = params.scenario.timing
    return [motion_sample(params.scenario.robot, params.scenario.trajectory,
                          (s - round(timing.start_time_s * 1e9)) * 1e-9) for s in stamps_ns]


def test_stage_records_one_estimate_per_trigger_through_an_occlusion():
    stage = None

    def stages(params, recording):
        nonlocal stage
        stage = FusionStage(FusionFrontEnd(EkfParams(), params.scenario.robot,
                                           params.scenario.timing), recording)
        return [CompensatorStage(EnvironmentCompensator(CompensatorParams()),
                                 stage.tap(recording)), stage]
    params, recording = rig_run(['all.occlusion.windows_s=[0.25, 0.35]'], 0.5, stages)
    stage.flush()
    stamps = np.round(recording.stamps('/fusion/odom') * 1e9).astype(int)
    t0 = round(params.scenario.timing.start_time_s * 1e9)
    np.testing.assert_array_equal(stamps, t0 + 1_000_000 * np.arange(500))
    points = np.round((recording.stamps('/tracker/point') - params.scenario.timing.start_time_s)
                      * 1000).astype(int)
    assert not np.any((points >= 250) & (points < 350))
    relock = points[points >= 350].min()  # after the ADM has read again (tracker_head)
    estimates = recording.values('/fusion/odom')
    truth = truth_of(params, stamps)
    error = np.linalg.norm([e.position_m - t.p_smr_m for e, t in zip(estimates, truth,
                                                                     strict=True)], axis=1)
    k = np.arange(500)
    assert np.sqrt(np.mean(error[(k >= 100) & (k < 250)] ** 2)) < 30e-6
    assert error[(k >= 250) & (k < relock)].max() < 1e-3
    assert error[k >= relock + 100].max() < 30e-6  # locked accuracy 100 ms after relock
    history = stage.front_end.history
    # One no-point status per trigger without a point; the first point waits for the first IMU
    # and encoder samples and starts the filter at t_0. The runner delivers that point before
    # the IMU sample of t_0; its instant is held until the IMU and encoder samples of t_0 have
    # started the filter, so t_0 gets the filter's estimate, not a placeholder.
    assert history.stats.sensors['tracker'].empty == 500 - len(points)
    assert (stage.front_end.placeholders, stage.front_end.superseded) == (0, 0)
    assert error[0] < 30e-6


class Capture:
    """What arrives at each trigger: IMU and encoder samples, and the tracker point."""

    def __init__(self, recording):
        self.recording = recording
        self.arrivals: dict[int, list] = {}

    def on_sample(self, topic, stamp_s, value, k):
        if topic in ('/imu/data', '/joint_states'):
            self.arrivals.setdefault(k, []).append((topic, round(stamp_s * 1e9), value))
        elif topic == '/tracker/spherical':
            stamp, point = self.recording.signals['/tracker/point'][0][-1], \
                self.recording.signals['/tracker/point'][1][-1]
            self.arrivals.setdefault(k, []).append(('/tracker/point', round(stamp * 1e9), point))


def capture(sets, duration_s):
    """Arrivals per trigger of a rig run (compensated points)."""
    grab = None

    def stages(params, recording):
        nonlocal grab
        grab = Capture(recording)
        return [CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording), grab]
    params, _ = rig_run(sets, duration_s, stages)
    return params, grab.arrivals, round(duration_s * 1000)


def play(front, arrivals, n, t0_ns):
    """Feed the front end as ``ekf_fusion`` is fed; ``{stamp: (estimate, trigger out)}``."""
    out = {}
    for k in range(n):
        t_k = t0_ns + 1_000_000 * k
        got = front.trigger(t_k)
        point = False
        for topic, stamp, value in arrivals.get(k, []):
            if topic == '/imu/data':
                got += front.imu(stamp, *value)
            elif topic == '/joint_states':
                got += front.encoders(stamp, value)
            else:
                point = True
                got += front.tracker(stamp, value)
        if not point:
            got += front.tracker(t_k, None)  # the NaN centroid of an unlocked trigger
        for estimate in got:
            assert estimate.stamp_ns not in out
            out[estimate.stamp_ns] = (estimate, k)
    return out


@pytest.fixture(scope='module')
def delayed_runs():
    params, prompt_arrivals, n = capture(BLOCKED_START, DURATION_S)
    _, delayed_arrivals, _ = capture(BLOCKED_START + DELAYS, DURATION_S)
    timing = params.scenario.timing
    t0 = round(timing.start_time_s * 1e9)
    first_point = min((stamp, value) for arrivals in prompt_arrivals.values()
                      for topic, stamp, value in arrivals if topic == '/tracker/point')

    def run(arrivals, delay_s, await_first=False, **ekf):
        front = FusionFrontEnd(EkfParams(**ekf), params.scenario.robot, timing,
                               FusionOutputParams(delay_s, await_first))
        return play(front, arrivals, n, t0), front
    return params, t0, first_point, {
        'prompt': run(prompt_arrivals, 0.0),
        'waiting': run(delayed_arrivals, 0.15),
        'no wait': run(delayed_arrivals, 0.0),
        'arrival': run(delayed_arrivals, 0.0, sync_mode='arrival'),
        'awaiting': run(delayed_arrivals, 0.0, await_first=True),
    }


def rmse_from(params, out, first_ns):
    stamps = sorted(s for s in out if s >= first_ns)
    truth = truth_of(params, stamps)
    return np.sqrt(np.mean([np.sum((out[s][0].position_m - t.p_smr_m) ** 2)
                            for s, t in zip(stamps, truth, strict=True)]))


def test_waiting_for_delayed_sensors_gives_exactly_the_undelayed_estimates(delayed_runs):
    _, t0, (first, _), runs = delayed_runs
    prompt, _ = runs['prompt']
    waiting, front = runs['waiting']
    # (The prompt run gives the first point's instant a placeholder: see the placeholder test.)
    common = [s for s in sorted(prompt) if s > first and s in waiting]
    assert len(common) >= 150
    for s in common:
        np.testing.assert_array_equal(waiting[s][0].position_m, prompt[s][0].position_m)
        np.testing.assert_array_equal(waiting[s][0].pose_covariance,
                                      prompt[s][0].pose_covariance)
    # Out once the encoders (30 samples × 4 ms) have delivered past the instant: 117–120 ms.
    latency = np.array([waiting[s][1] - (s - t0) // MS for s in common])
    assert latency.min() >= 117 and latency.max() <= 120
    assert front.history.stats.rewinds == 0
    np.testing.assert_allclose(front.links['imu'].latency_max_s, 0.1, atol=1e-12)


def test_not_waiting_publishes_with_the_trigger_rewinds_and_is_less_accurate(delayed_runs):
    params, t0, (first, _), runs = delayed_runs
    for name in ('no wait', 'arrival'):
        out, front = runs[name]
        assert sorted(out) == [t0 + MS * k for k in range(round(DURATION_S * 1000))]
        assert all(k == (s - t0) // MS for s, (_, k) in out.items())
    # Not waiting: the last 100 ms have no IMU input (predicted without it), every IMU sample
    # rewinds the history; the estimate is near the raw tracker's 15 µm.
    assert rmse_from(params, runs['no wait'][0], first) > 1.5 * rmse_from(
        params, runs['waiting'][0], first)
    assert runs['no wait'][1].history.stats.rewinds > 100
    # Arrival order: joint angles 120 ms old contradict the tracker; the gate rejects them.
    encoders = {name: runs[name][1].history.stats.sensors['encoders'] for name in runs}
    assert encoders['arrival'].rejected > 10 and encoders['arrival'].forced > 0
    assert encoders['waiting'].rejected == encoders['no wait'].rejected == 0


def test_placeholders_before_the_start_come_from_the_kinematics_then_the_tracker(delayed_runs):
    params, t0, (first, first_point), runs = delayed_runs
    out, front = runs['prompt']
    n = (first - t0) // MS
    # The runner delivers the first point before its trigger's IMU sample: that instant gets a
    # placeholder too and the filter's estimate of it is dropped.
    assert (front.placeholders, front.superseded) == (n + 1, 1)
    placeholders = [out[t0 + MS * k][0] for k in range(n)]
    truth = truth_of(params, [e.stamp_ns for e in placeholders])
    error = np.linalg.norm([e.position_m - t.p_smr_m for e, t in zip(placeholders, truth,
                                                                     strict=True)], axis=1)
    # Nominal kinematics: the injected DH errors move the SMR by 0.27–0.35 mm (RobotParams).
    assert 0.1e-3 < error.max() < 0.5e-3
    np.testing.assert_allclose(placeholders[50].pose_covariance[:3, :3], 1e-6 * np.eye(3))
    np.testing.assert_array_equal(placeholders[50].velocity_mps, 0.0)
    at_point = out[first][0]
    np.testing.assert_array_equal(at_point.position_m, first_point)
    np.testing.assert_allclose(at_point.pose_covariance[:3, :3],
                               front.ekf.tracker_covariance(first_point), rtol=1e-12)
    # Without encoders yet (delayed 120 ms) and no tracker point: no position, infinite σ.
    delayed, _ = runs['no wait']
    nothing = delayed[t0][0]
    assert np.isnan(nothing.position_m).all()
    assert np.isinf(np.diag(nothing.pose_covariance)[:3]).all()
    assert np.isfinite(delayed[t0 + 150 * MS][0].position_m).all()


def test_awaiting_first_samples_holds_every_instant_until_imu_and_encoders_have_delivered(
        delayed_runs):
    _, t0, (first, _), runs = delayed_runs
    out, front = runs['awaiting']
    assert sorted(out) == [t0 + MS * k for k in range(round(DURATION_S * 1000))]
    # The encoders' first sample (t_0, 30 samples × 4 ms late) comes with trigger 120, the
    # IMU's with trigger 100: nothing goes out before, every instant once after.
    assert min(k for _, k in out.values()) == 120
    # Then the instants before the first point (the beam is blocked at the start) get
    # placeholders, from the kinematics now known: none is NaN as without the hold.
    n = (first - t0) // MS
    assert front.placeholders == n
    assert all(np.isfinite(out[t0 + MS * k][0].position_m).all() for k in range(n))
    assert np.isnan(runs['no wait'][0][t0][0].position_m).all()


# ---------------------------------------------------------------------------------------------
# Lockstep: every arrival order the trigger clock admits gives the same estimates

LOCKSTEP_DELAYS = ['imu_publisher.transport_delay_samples=3',
                   'encoder_publisher.transport_delay_samples=4']
# Placeholders for 70 ms (50 ms blocked, then the ADM's 20 ms) before the filter starts.
OCCLUDED_START = ['all.occlusion.windows_s=[0.0, 0.05]']


def lockstep_fusion(sets):
    """ekf_fusion's parameters and the trigger clock's pipeline lag L as ``trackerpose rig
    --clock lockstep`` wires them."""
    config = apply_set(load_rig_config(default_config_path()), sets)
    wired = wire_trigger_clock(apply_run_options(config, clock='lockstep'), node_names(config))
    groups = node_parameters(wired, 'ekf_fusion')
    lag = node_parameters(wired, 'trigger_clock')[TriggerClockParams].lockstep_pipeline_triggers
    return groups[EkfParams], groups[FusionOutputParams], lag


def play_lockstep(front, arrivals, n, t0_ns, lag, rng, go_on_p=0.9):
    """Feed the front end in an order a lockstep rig admits, chosen at random.

    Trigger j goes out once the estimate of t_(j-1-L) has (``TriggerClockParams``, pipelined
    /fusion/odom; the other waits are on nodes upstream of the samples here). Each sample is
    published with its trigger and may reach ekf_fusion any time later, in order per sensor: here
    the clock goes on with probability ``go_on_p`` while it may, and otherwise a random sensor
    delivers all it holds (a node that was not scheduled for a while catches up). ``{stamp:
    estimate}``.
    """
    out = {}
    queues = {'imu': deque(), 'encoders': deque(), 'tracker': deque()}
    feed = {'/imu/data': ('imu', lambda stamp, value: front.imu(stamp, *value)),
            '/joint_states': ('encoders', front.encoders),
            '/tracker/point': ('tracker', front.tracker)}
    issued = -1
    while True:
        nxt = issued + 1
        allowed = nxt < n and (nxt - 1 - lag < 0 or t0_ns + (nxt - 1 - lag) * MS in out)
        held = [q for q in queues.values() if q]
        if not allowed and not held:
            return out
        if allowed and (not held or rng.random() < go_on_p):
            issued = nxt
            got = front.trigger(t0_ns + nxt * MS)
            samples = arrivals.get(nxt, [])
            for topic, stamp, value in samples:
                queue, call = feed[topic]
                queues[queue].append((call, stamp, value))
            if not any(topic == '/tracker/point' for topic, _, _ in samples):
                queues['tracker'].append((front.tracker, t0_ns + nxt * MS, None))
        else:
            queue = held[rng.integers(len(held))]
            got = []
            while queue:
                call, stamp, value = queue.popleft()
                got += call(stamp, value)
        for estimate in got:
            assert estimate.stamp_ns not in out
            out[estimate.stamp_ns] = estimate


@pytest.mark.parametrize('sets', [LOCKSTEP_DELAYS, LOCKSTEP_DELAYS + OCCLUDED_START],
                         ids=['delayed sensors', 'and the beam blocked at the start'])
def test_lockstep_wiring_makes_the_estimates_independent_of_the_arrival_order(sets):
    """With delayed IMU and encoders the clock may run L triggers ahead of the fused pose.
    Whatever the order the samples arrive in within that, the estimates must equal those of the
    prompt order, bit for bit: a sensor held back that long must not look silent to the history
    (timeouts), the filter must start on the same point with the same IMU input whichever
    sensor was heard first, and the placeholders before it must not depend on what had arrived
    (before these were fixed: two lockstep runs on a loaded machine differed mid-run)."""
    ekf, output, lag = lockstep_fusion(sets)
    assert lag > 10  # the 16 ms encoder delay: longer than the default tracker timeout
    params, arrivals, n = capture(sets, 0.4)
    timing = params.scenario.timing
    t0 = round(timing.start_time_s * 1e9)

    def front():
        return FusionFrontEnd(ekf, params.scenario.robot, timing, output)
    prompt = {e.stamp_ns: e for e, _ in play(front(), arrivals, n, t0).values()}
    for go_on_p in (0.5, 0.9, 1.0):
        for seed in range(4):
            shuffled = play_lockstep(front(), arrivals, n, t0, lag,
                                     np.random.default_rng(seed), go_on_p)
            common = sorted(set(prompt) & set(shuffled))
            assert len(common) >= n - lag - 2, (go_on_p, seed)
            for stamp in common:
                where = f'estimate of t = {stamp} ns, go_on_p {go_on_p}, seed {seed}'
                np.testing.assert_array_equal(shuffled[stamp].position_m,
                                              prompt[stamp].position_m, err_msg=where)
                np.testing.assert_array_equal(shuffled[stamp].pose_covariance,
                                              prompt[stamp].pose_covariance, err_msg=where)


def test_placeholders_through_a_long_blocked_start_keep_bounded_memory():
    """The beam blocked for 20 s before the first point: every instant gets its placeholder
    from the kinematics of the joint angles stamped at or before it, and the front end does not
    pile up the joint samples meanwhile (a quadratic cost per placeholder otherwise)."""
    import tracemalloc

    params = rig_params(load_rig_config(default_config_path()))
    timing = params.scenario.timing
    front = FusionFrontEnd(EkfParams(), params.scenario.robot, timing, FusionOutputParams())
    t0 = round(timing.start_time_s * 1e9)

    def run(first, last):
        """Triggers first…last-1 with joint angles every 4th; each instant must be answered in
        turn, by the kinematics of the joints of its own or the previous sample."""
        nxt = first
        for k in range(first, last):
            t = t0 + k * MS
            out = front.trigger(t)
            if k % 4 == 0:
                out += front.encoders(t, Q_TEST + k * 1e-6)
            out += front.tracker(t, None)
            for estimate in out:
                assert estimate.stamp_ns == t0 + nxt * MS
                expected = smr_position_tracker(params.scenario.robot, Q_TEST + (nxt - nxt % 4)
                                                * 1e-6, true=False)
                np.testing.assert_array_equal(estimate.position_m, expected)
                nxt += 1
        return nxt
    assert run(0, 1000) == 1000
    tracemalloc.start()
    answered_to = run(1000, 20000)
    kept, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert answered_to == 20000
    # All 4750 joint samples of the run kept would be ~0.9 MB (arrays and tuples), the stamps
    # the history had seen ~3 MB (both grew before the filter started, until this test).
    assert kept < 100_000


@pytest.fixture(scope='module')
def stream():
    """1 s of the default rig as the fusion stage sees it (points, IMU, encoders, statuses)."""
    return fusion_experiment.record(fusion_experiment.base_config(3), 1.0)


def fused_estimates(stream, events, calibration=None):
    """The estimates of ``events`` through a fresh front end with the rig's parameters."""
    node = node_parameters(stream.config, 'ekf_fusion')
    scenario = stream.params.scenario
    recording = Recording()
    stage = FusionStage(FusionFrontEnd(node[EkfParams], scenario.robot, scenario.timing,
                                       node[FusionOutputParams], calibration), recording)
    for topic, stamp_s, value, k in events:
        stage.on_sample(topic, stamp_s, value, stage.index_of(stamp_s) if k is None else k)
    stage.flush()
    return recording.values('/fusion/odom')


def test_the_fused_position_inherits_a_range_offset_of_the_points_in_full(stream):
    """Why the distance zero goes into the output covariance whole (fusion_stage docstring):
    points moved 10 µm along their line of sight move the converged fused position by 10 µm
    along it (encoders and IMU do not see the range to µm)."""
    offset_m = 10e-6
    shifted = [(topic, s, value + offset_m * value / np.linalg.norm(value), k)
               if topic == '/tracker/point' else (topic, s, value, k)
               for topic, s, value, k in stream.events]
    base, moved = fused_estimates(stream, stream.events), fused_estimates(stream, shifted)
    along = np.array([(m.position_m - b.position_m) @ b.position_m / np.linalg.norm(b.position_m)
                      for b, m in zip(base[500:], moved[500:], strict=True)])
    np.testing.assert_allclose(along, offset_m, rtol=0.02)


def test_after_a_break_each_estimate_carries_the_adm_zero_along_the_line_of_sight(stream):
    """A LOST phase of an ifm_set_by_adm tracker: from then on the position covariance of every
    estimate grows by σ₀² u uᵀ, σ₀ = hypot((a + b·L)/2, σ_range) (before, the fused NEES in the
    second after a break was 78, mean of 6 seeds); the filter itself is untouched."""
    from trackerpose_ros.core.distance_modes import DistancePhase
    from trackerpose_ros.core.tracker_status import SampleStatus

    def lost(event):
        topic, s, value, k = event
        if topic == '/tracker/status' and k == 300:
            return topic, s, (SampleStatus.NO_TARGET, value[1], DistancePhase.LOST), k
        return event

    base = fused_estimates(stream, stream.events)
    after = fused_estimates(stream, [lost(e) for e in stream.events])
    p = EkfParams()
    for index, (b, a) in enumerate(zip(base, after, strict=True)):
        np.testing.assert_array_equal(a.position_m, b.position_m)
        added = a.pose_covariance - b.pose_covariance
        if index < 300:
            assert not added.any()
            continue
        distance_m = np.linalg.norm(b.position_m)
        u = b.position_m / distance_m
        sigma_m = np.hypot(0.5 * (p.tracker_adm_accuracy_constant_m
                                  + p.tracker_adm_accuracy_per_m * distance_m),
                           p.tracker_sigma_range_m)
        np.testing.assert_allclose(added[:3, :3], sigma_m ** 2 * np.outer(u, u), rtol=1e-9,
                                   atol=1e-22)
        assert not added[3:].any() and not added[:, 3:].any()


def test_the_fused_position_inherits_a_frame_error_of_the_points_in_full(stream):
    """Why the calibration's own uncertainty goes into the output covariance whole
    (fusion_stage docstring): points in a frame turned by 20 µrad and shifted by 5 µm (a frame
    calibration's error) move the converged fused position by the same δr × p + δt."""
    turn_rad, shift_m = np.array([0.0, 0.0, 20e-6]), np.array([0.0, 5e-6, 0.0])
    shifted = [(topic, s, value + np.cross(turn_rad, value) + shift_m, k)
               if topic == '/tracker/point' else (topic, s, value, k)
               for topic, s, value, k in stream.events]
    base, moved = fused_estimates(stream, stream.events), fused_estimates(stream, shifted)
    for b, m in zip(base[500:], moved[500:], strict=True):
        expected = np.cross(turn_rad, b.position_m) + shift_m
        np.testing.assert_allclose(m.position_m - b.position_m, expected,
                                   atol=0.02 * np.linalg.norm(expected))


def test_with_its_calibration_each_estimate_carries_the_calibrations_own_uncertainty(stream):
    """The calibration the points were compensated with: a reflector offset known to σ_δ adds
    σ_δ² u uᵀ along the line of sight, a frame translation known to σ_t adds diag(σ_t²), to the
    position covariance of every estimate (before, the published covariance left them out: a
    walkthrough measured fused NEES 12 in the calibrated errors run); the filter is untouched."""
    from trackerpose_ros.core.compensation import (
        Calibration,
        CoordinateCalibration,
        SphereCalibration,
    )

    sphere_sigma_m, translation_sigma_m = 4e-6, np.array([3e-6, 1e-6, 2e-6])
    calibration = Calibration(
        sphere=SphereCalibration(offset_m=20e-6, uncertainty_m=sphere_sigma_m),
        coordinates=CoordinateCalibration(sigma=(0.0, 0.0, 0.0, 0.0, *translation_sigma_m)))
    base = fused_estimates(stream, stream.events)
    calibrated = fused_estimates(stream, stream.events, calibration)
    assert len(base) == len(calibrated) == 1000
    for b, c in zip(base, calibrated, strict=True):
        np.testing.assert_array_equal(c.position_m, b.position_m)
        u = b.position_m / np.linalg.norm(b.position_m)
        added = c.pose_covariance - b.pose_covariance
        np.testing.assert_allclose(
            added[:3, :3], sphere_sigma_m ** 2 * np.outer(u, u) + np.diag(translation_sigma_m ** 2),
            rtol=1e-9, atol=1e-24)
        assert not added[3:].any() and not added[:, 3:].any()

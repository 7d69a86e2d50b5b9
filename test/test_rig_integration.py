"""The sensing chain over real topics between real processes (issue 2 acceptance).

Every test starts the rig with the project's own pytest kit (``rig``, ``probe``, ``publish``) in a
private ROS domain and checks what an outside listener sees: rates, the stamp grid, delays that
keep hardware stamps, lockstep determinism, and the offline runner giving the same series.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from trackerpose_ros.config import apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.clock import NS_PER_S, RigTiming, TriggerClock
from trackerpose_ros.sim.rig import Recording, Rig, rig_params

pytestmark = pytest.mark.integration

SENSORS = {  # topic: contract rate [Hz]
    '/imu/data': 500.0, '/joint_states': 250.0, '/psd/adc': 1000.0, '/psd/centroid': 1000.0,
    '/tracker/spherical': 1000.0, '/rig/truth/odom': 1000.0, '/tracker/head/joint_states': 1000.0,
    '/env/temperature': 10.0, '/env/pressure': 10.0, '/env/humidity': 10.0,
    '/env/illuminance': 10.0,
}
GRID = TriggerClock(RigTiming())  # the default rig: 1 kHz from t0 = 1 s
# The foundation's sensing chain; later stages (controller, compensator, fusion) have their own
# tests.
CHAIN = ['trigger_clock', 'robot_motion', 'tracker_head', 'psd_adc_emulator', 'fpga_centroid',
         'imu_publisher', 'encoder_publisher', 'environment_sensors']
IDEAL = ['tracker_head.pointing_mode=ideal']


def stamps_ns(messages) -> np.ndarray:
    return np.array([m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in messages])


def subscribe(probe, topics) -> None:
    for topic in topics:
        probe.subscribe(topic)


def run_lockstep(rig, probe, expected, duration_s, overrides=()):
    """Run the chain in lockstep; return the messages of each topic once all expected arrived."""
    subscribe(probe, expected)
    running = rig(nodes=CHAIN, clock='lockstep', duration_s=duration_s,
                  overrides=[*IDEAL, *overrides])
    running.wait(timeout_s=240.0)
    return {t: probe.wait_for(t, n, timeout_s=30.0) for t, n in expected.items()}


def test_every_sensor_publishes_at_its_contract_rate_on_the_trigger_grid(rig, probe):
    """Realtime clock at a quarter of wall speed: the rates are over rig time, and on this
    2-core machine the eight processes do not sustain a 1 kHz trigger of wall time (see
    ``trackerpose bench``)."""
    duration_s = 2.0
    subscribe(probe, SENSORS)
    running = rig(nodes=CHAIN, clock='realtime', duration_s=duration_s,
                  overrides=[*IDEAL, 'trigger_clock.real_time_factor=0.25'])
    running.wait(timeout_s=120.0)
    for topic, rate_hz in SENSORS.items():
        stamps = stamps_ns(probe.messages(topic))
        expected = duration_s * rate_hz
        assert abs(len(stamps) - expected) <= 0.1 * expected, (topic, len(stamps), expected)
        decimation = round(1000.0 / rate_hz)
        indices = [GRID.index_of(int(s)) for s in stamps]
        assert None not in indices, f'{topic}: stamp off the trigger grid'
        assert all(k % decimation == 0 for k in indices), f'{topic}: off its sampling grid'


def test_two_lockstep_runs_with_the_same_seed_give_identical_series(rig, probe):
    topics = {'/psd/centroid': 600, '/imu/data': 300}
    first = run_lockstep(rig, probe, topics, 0.6)
    probe.clear()
    second = run_lockstep(rig, probe, topics, 0.6)
    for topic in topics:
        assert len(first[topic]) == len(second[topic]) > 0
    assert all(a == b for a, b in zip(first['/psd/centroid'], second['/psd/centroid'],
                                      strict=True))
    assert all(a == b for a, b in zip(first['/imu/data'], second['/imu/data'], strict=True))


def test_transport_delay_keeps_the_hardware_stamp_and_the_sample(rig, probe):
    undelayed = run_lockstep(rig, probe, {'/imu/data': 300, '/joint_states': 150}, 0.6)
    probe.clear()
    # 50 IMU samples = 100 triggers, 30 encoder samples = 120 triggers: the samples taken in the
    # last 100 / 120 triggers of the run are still in flight when it ends.
    delayed = run_lockstep(rig, probe, {'/imu/data': 250, '/joint_states': 120}, 0.6, [
        'imu_publisher.transport_delay_samples=50', 'encoder_publisher.transport_delay_samples=30'])
    for topic in ('/imu/data', '/joint_states'):
        reference = dict(zip(stamps_ns(undelayed[topic]).tolist(), undelayed[topic],
                             strict=True))
        late = delayed[topic]
        assert stamps_ns(late).tolist() == sorted(reference)[:len(late)]
        for stamp, msg in zip(stamps_ns(late).tolist(), late, strict=True):
            assert msg == reference[stamp], topic


def test_joint_states_carry_the_controllers_differenced_rate(rig, probe):
    """/joint_states velocity: the mean rate of the true joint motion over the sample period
    before each reading, to within one encoder count per period (core.joint_rate); the first
    reading has none."""
    from trackerpose_ros.core.encoder import EncoderParams, lsb_rad
    from trackerpose_ros.core.trajectory import joint_trajectory

    messages = run_lockstep(rig, probe, {'/joint_states': 150}, 0.6)['/joint_states']
    trajectory = rig_params(load_rig_config(default_config_path())).scenario.trajectory
    period_s = 1.0 / EncoderParams().rate_hz
    bound = lsb_rad(EncoderParams().resolution_bits) / period_s
    assert list(messages[0].velocity) == []
    for msg, stamp in zip(messages[1:], stamps_ns(messages[1:]), strict=True):
        tau_s = GRID.scenario_time_s(GRID.index_of(int(stamp)))
        q_now, _, _ = joint_trajectory(trajectory, tau_s)
        q_before, _, _ = joint_trajectory(trajectory, tau_s - period_s)
        true_mean = (np.asarray(q_now) - np.asarray(q_before)) / period_s
        assert np.all(np.abs(np.asarray(msg.velocity) - true_mean) <= bound * (1 + 1e-6))


def test_unsynchronised_links_stamp_at_publication(rig, probe):
    synced = run_lockstep(rig, probe, {'/imu/data': 250}, 0.5)
    probe.clear()
    unsynced = run_lockstep(rig, probe, {'/imu/data': 200}, 0.5, [
        'imu_publisher.transport_delay_samples=50', 'imu_publisher.hardware_sync=false'])
    by_stamp = dict(zip(stamps_ns(synced['/imu/data']).tolist(), synced['/imu/data'],
                        strict=True))
    late = unsynced['/imu/data']
    assert late
    for stamp, msg in zip(stamps_ns(late), late, strict=True):
        taken = int(stamp) - 100 * 1_000_000  # stamped 50 samples = 100 ms after it was taken
        original = by_stamp[taken]
        assert msg.linear_acceleration == original.linear_acceleration


def test_the_offline_runner_reproduces_the_lockstep_graph_exactly(rig, probe):
    """The runner calls the same device blocks with the same seeded generators."""
    live = run_lockstep(rig, probe, {'/psd/centroid': 400, '/imu/data': 200,
                                     '/tracker/spherical': 400}, 0.4)
    config = apply_set(load_rig_config(default_config_path()), IDEAL)
    recording = Rig(rig_params(config)).run(0.4, recording=Recording())
    offline = recording.values('/psd/centroid')
    centroids = live['/psd/centroid']
    assert len(centroids) == len(offline) == 400
    for msg, (x, y, z) in zip(centroids, offline, strict=True):
        assert (msg.point.x, msg.point.y, msg.point.z) == (x, y, z) or (
            math.isnan(x) and math.isnan(msg.point.x))
    imu = recording.values('/imu/data')
    assert len(live['/imu/data']) == len(imu)
    for msg, (accel, _) in zip(live['/imu/data'], imu, strict=True):
        a = msg.linear_acceleration
        assert (a.x, a.y, a.z) == tuple(accel)
    spherical = recording.values('/tracker/spherical')
    assert len(live['/tracker/spherical']) == len(spherical)
    for msg, value in zip(live['/tracker/spherical'], spherical, strict=True):
        assert tuple(msg.position) == tuple(value[:3])


def test_a_real_node_killed_mid_run_is_restarted_and_samples_on_the_grid_again(rig, probe):
    """SIGKILL of imu_publisher with ``restart: on-failure``: the orchestrator restarts it, the
    rest of the rig keeps running, and the new process samples on the same trigger grid."""
    import os
    import signal

    subscribe(probe, ['/imu/data', '/rig/truth/odom'])
    running = rig(nodes=['trigger_clock', 'robot_motion', 'imu_publisher'], clock='realtime',
                  overrides=['trigger_clock.real_time_factor=0.5'],
                  merge={'imu_publisher': {'restart': 'on-failure', 'restart_backoff_s': 0.2}})
    probe.wait_for('/imu/data', 200, timeout_s=60.0)
    (first_pid,) = running.pids()['imu_publisher']
    os.kill(first_pid, signal.SIGKILL)
    killed_at = probe.count('/imu/data')
    truth_at = probe.count('/rig/truth/odom')
    probe.wait_until(lambda: len(running.pids()['imu_publisher']) == 2, 30.0, 'a restart')
    probe.wait_until(lambda: probe.count('/imu/data') > killed_at + 200, 60.0,
                     'IMU samples from the restarted node')
    assert running.outcome is None, 'the rig stopped instead of restarting the node'
    assert probe.count('/rig/truth/odom') > truth_at  # robot_motion went on meanwhile
    stamps = stamps_ns(probe.messages('/imu/data'))
    after = stamps[killed_at + 50:]   # well after the restart
    assert np.all(np.diff(after) == 2_000_000), 'the restarted IMU is off its 500 Hz grid'
    assert np.all((after - GRID.t0_ns) % 2_000_000 == 0)


def test_busy_nodes_stop_on_sigint_without_a_callback_exception(rig):
    """The whole rig at 1 kHz of wall time, more than two cores carry (the loop's nodes are busy
    all the time), stopped by SIGINT mid-run: each node ends after the callback in progress
    (nodes.runner), so no log shows an exception raised inside a callback."""
    running = rig(clock='realtime', overrides=['trigger_clock.duration_s=0.0'])
    time.sleep(4.0)
    running.stop()
    for name in running.names:
        log = running.log(name)
        assert 'FATAL' not in log and 'Traceback' not in log, f'{name}:\n{log[-3000:]}'

"""The orchestrator: planning and wiring, then real processes (stand-in rclpy nodes).

The stand-in node (FAKE_NODE, written to tmp_path) plays a role chosen by its parameters: the
trigger clock (publishes /rig/trigger and /clock at 50 Hz for duration_s of rig time, waiting for
wait_for_subscribers and, in lockstep, for each lockstep topic stamped t_k), a truth sensor
(trigger -> /rig/truth/odom), an estimator (truth + offset -> /fusion/odom), or a node that fails.
Every process a test starts carries a marker in its environment; the tests check through /proc
that none is left.
"""

import os
import selectors
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import pytest
import yaml

from trackerpose_ros import config as cfg
from trackerpose_ros import wiring
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams
from trackerpose_ros.graph import NodeSpec
from trackerpose_ros.middleware import DDS_PROFILE
from trackerpose_ros.orchestrator import (
    Rig,
    RigError,
    apply_run_options,
    child_environment,
    plan_rig,
)
from trackerpose_ros.schema import node_parameters
from trackerpose_ros.testing.output import rest_of_output
from trackerpose_ros.wiring import node_role, wire_trigger_clock

FAKE_NODE = textwrap.dedent('''\
    import signal
    import sys
    import time

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import TimeReference

    DEFAULTS = dict(role='idle', trigger_rate_hz=50.0, start_time_s=1.0, duration_s=1.0,
                    wait_for_subscribers=0, mode='realtime', lockstep_wait_topics=[''],
                    offset_m=0.0, exit_code=3, exit_after_triggers=0, ignore_sigint=False)


    def run_clock(node, executor, p):
        trigger = node.create_publisher(TimeReference, '/rig/trigger', 100)
        clock = node.create_publisher(Clock, '/clock', 10)
        want = [t for t in p['lockstep_wait_topics'] if t]
        seen = {}
        for topic in want:
            node.create_subscription(
                Odometry, topic, lambda m, t=topic: seen.__setitem__(t, m.header.stamp), 100)
        while trigger.get_subscription_count() < p['wait_for_subscribers'] or not all(
                node.count_publishers(t) for t in want):
            executor.spin_once(timeout_sec=0.01)
        period_s = 1.0 / p['trigger_rate_hz']
        n = round(p['duration_s'] * p['trigger_rate_hz'])
        next_s = time.monotonic()
        for k in range(n + 1):
            msg = TimeReference(source='fake')
            t_ns = round((p['start_time_s'] + k * period_s) * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
            msg.time_ref = msg.header.stamp
            clock.publish(Clock(clock=msg.header.stamp))
            trigger.publish(msg)
            stall_s = time.monotonic() + 2.0  # like the real clock's lockstep_timeout_s
            while p['mode'] == 'lockstep' and time.monotonic() < stall_s and not all(
                    seen.get(t) == msg.header.stamp for t in want):
                executor.spin_once(timeout_sec=0.01)
            next_s += period_s
            executor.spin_once(timeout_sec=max(0.0, next_s - time.monotonic()))
        print(f'clock done after {n + 1} triggers', flush=True)


    def main():
        rclpy.init(args=sys.argv)
        node = rclpy.create_node('fake')
        p = {name: node.declare_parameter(name, value).value for name, value in DEFAULTS.items()}
        print(f'{node.get_name()} is {p["role"]}, mode {p["mode"]}, '
              f'wait_for_subscribers {p["wait_for_subscribers"]}, '
              f'lockstep_wait_topics {p["lockstep_wait_topics"]}', flush=True)
        if p['ignore_sigint']:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if p['role'] == 'crash':
            print('bad parameter exit_code', file=sys.stderr, flush=True)
            sys.exit(p['exit_code'])
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        received = [0]
        if p['role'] == 'truth':
            pub = node.create_publisher(Odometry, '/rig/truth/odom', 100)

            def on_trigger(msg):
                received[0] += 1
                if received[0] == p['exit_after_triggers']:
                    print(f'failing after {received[0]} triggers', flush=True)
                    sys.exit(p['exit_code'])
                t_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                out = Odometry()
                out.header.stamp = msg.header.stamp
                out.pose.pose.position.x = t_s
                out.pose.pose.position.y = 2.0 * t_s
                pub.publish(out)
            node.create_subscription(TimeReference, '/rig/trigger', on_trigger, 100)
        if p['role'] == 'estimate':
            pub = node.create_publisher(Odometry, '/fusion/odom', 100)

            def on_truth(msg):
                msg.pose.pose.position.z += p['offset_m']
                pub.publish(msg)
            node.create_subscription(Odometry, '/rig/truth/odom', on_truth, 100)
        try:
            if p['role'] == 'clock':
                run_clock(node, executor, p)
            else:
                while True:
                    executor.spin_once(timeout_sec=0.5)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


    if __name__ == '__main__':
        main()
    ''')


ROLE_WIRING = {'truth': (True, ''), 'estimate': (False, '/fusion/odom')}


def fake_config(script: Path, **sections: dict) -> dict:
    """A rig config of stand-in nodes: section name -> parameters (plus orchestrator keys).

    Each section states its role in the graph (samples_trigger, lockstep_output) itself, so the
    tests do not depend on graph.NODE_SPECS.
    """
    command = [sys.executable, str(script)]
    config = {'/**': {'ros__parameters': {'trigger_rate_hz': 50.0, 'start_time_s': 1.0}}}
    for name, params in sections.items():
        params = dict(params)
        keys = {k: params.pop(k) for k in ('restart', 'restart_limit', 'restart_backoff_s')
                if k in params}
        samples, output = ROLE_WIRING.get(params.get('role'), (False, ''))
        config[name] = {'ros__parameters': params, 'command': command, 'samples_trigger': samples,
                        'lockstep_output': output, **keys}
    return cfg.merge_config({}, config)


def marked_processes(mark: str) -> list[int]:
    """Processes whose environment (as exec'd) holds TRACKERPOSE_TEST_MARK=mark."""
    needle = f'TRACKERPOSE_TEST_MARK={mark}'.encode()
    found = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                environ = Path(f'/proc/{entry}/environ').read_bytes()
            except OSError:
                continue
            if needle in environ.split(b'\0'):
                found.append(int(entry))
    return found


def wait_gone(mark: str, timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := marked_processes(mark)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


@pytest.fixture
def fake(tmp_path):
    script = tmp_path / 'fake_node.py'
    script.write_text(FAKE_NODE)
    return script


@pytest.fixture
def domain(monkeypatch, ros_domain):
    """The kit's unique ROS domain and a process marker; afterwards no marked process may be
    left."""
    mark = uuid.uuid4().hex
    monkeypatch.setenv('TRACKERPOSE_TEST_MARK', mark)
    yield mark
    assert wait_gone(mark) == []


# ---------------------------------------------------------------------------------------------
# Planning (no processes)

def role(samples_trigger: bool, lockstep_output: str = '') -> dict:
    return {'samples_trigger': samples_trigger, 'lockstep_output': lockstep_output,
            'command': 'x'}


ROLE_RIG = {'trigger_clock': {'command': 'x'}, 'sensor_a': role(True), 'sensor_b': role(True),
            'head': role(True, '/head/out'), 'controller': role(False, '/ctrl/out'),
            'estimator': role(False, '/est/out')}


def test_lockstep_topics_and_trigger_subscribers_follow_the_participating_nodes():
    config = wire_trigger_clock(cfg.merge_config({}, ROLE_RIG),
                                ['sensor_a', 'head', 'controller', 'estimator'],
                                extra_trigger_subscribers=1)
    params = config['trigger_clock']['ros__parameters']
    assert params['lockstep_wait_topics'] == ['/head/out', '/ctrl/out', '/est/out']
    assert params['wait_for_subscribers'] == 3  # sensor_a, head, +1 of the caller's own


def test_roles_default_to_the_node_specs_and_sections_override_them(monkeypatch):
    specs = {'sensor': NodeSpec('sensor', True, None, ''),
             'loop': NodeSpec('loop', False, '/loop/out', '')}
    monkeypatch.setattr(wiring, 'NODE_NAMES', tuple(specs))
    monkeypatch.setattr(wiring, 'node_spec', specs.__getitem__)
    config = cfg.merge_config({}, {'sensor': {'lockstep_output': '/s/out'},
                                   'loop': {'lockstep_output': ''}, 'mine': {}})
    assert node_role(config, 'sensor') == (True, '/s/out')
    assert node_role(config, 'loop') == (False, None)
    assert node_role(config, 'mine') == (False, None)  # not in NODE_SPECS


def test_explicit_lockstep_settings_are_kept():
    config = cfg.apply_set(cfg.merge_config({}, ROLE_RIG), [
        'trigger_clock.lockstep_wait_topics=[/mine]', 'trigger_clock.wait_for_subscribers=9'])
    params = wire_trigger_clock(config, ['head'])['trigger_clock']['ros__parameters']
    assert params['lockstep_wait_topics'] == ['/mine'] and params['wait_for_subscribers'] == 9


def test_lockstep_gives_the_compensator_a_reading_lag_of_one_sensor_period_and_delay():
    rig = cfg.load_rig_config(cfg.default_config_path())
    def lag(config, clock):
        wired = wire_trigger_clock(apply_run_options(config, clock=clock), cfg.node_names(config))
        return wired['environment_compensator']['ros__parameters'].get('reading_lag_s')
    assert lag(rig, 'realtime') is None
    assert lag(rig, 'lockstep') == pytest.approx(1 / 10.0)   # 10 Hz sensors, no delay
    delayed = cfg.apply_set(rig, ['environment_sensors.rate_hz=20.0',
                                  'environment_sensors.transport_delay_samples=3'])
    assert lag(delayed, 'lockstep') == pytest.approx(4 / 20.0)
    mine = cfg.apply_set(rig, ['environment_compensator.reading_lag_s=0.5'])
    assert lag(mine, 'lockstep') == 0.5


def test_lockstep_lets_the_fused_pose_overlap_the_next_trigger():
    rig = cfg.load_rig_config(cfg.default_config_path())

    def pipelined(config, nodes):
        wired = wire_trigger_clock(apply_run_options(config, clock='lockstep'), nodes)
        return wired['trigger_clock']['ros__parameters'].get('lockstep_pipelined_topics')
    assert pipelined(rig, cfg.node_names(rig)) == ['/fusion/odom']
    assert pipelined(rig, [n for n in cfg.node_names(rig) if n != 'ekf_fusion']) is None
    mine = cfg.apply_set(rig, ['trigger_clock.lockstep_pipelined_topics=[]'])
    assert pipelined(mine, cfg.node_names(rig)) == []


def test_lockstep_lets_the_fused_pose_lag_by_the_fusion_inputs_transport_delay():
    rig = cfg.load_rig_config(cfg.default_config_path())

    def wiring(config):
        wired = wire_trigger_clock(apply_run_options(config, clock='lockstep'),
                                   cfg.node_names(config))
        return (wired['trigger_clock']['ros__parameters'].get('lockstep_pipeline_triggers'),
                wired['mirror_controller']['ros__parameters'].get('odometry_lag_triggers'),
                wired['ekf_fusion']['ros__parameters'].get('output_delay_s'))
    assert wiring(rig) == (None, None, None)                 # no delay: lag 1 (the default)
    # Encoders at 250 Hz of a 1 kHz trigger, 3 samples late: their samples of t_k go out 12
    # triggers later; the IMU (500 Hz, 2 samples = 4 triggers) is not the longest.
    delayed = cfg.apply_set(rig, ['encoder_publisher.transport_delay_samples=3',
                                  'imu_publisher.transport_delay_samples=2'])
    lag, odometry_lag, output_delay_s = wiring(delayed)
    assert (lag, odometry_lag) == (12 + 2, 12 + 3)
    assert output_delay_s == pytest.approx(13e-3)
    head = cfg.apply_set(rig, ['tracker_head.transport_delay_samples=20'])
    assert wiring(head)[0] == 22
    wired = wire_trigger_clock(apply_run_options(head, clock='lockstep'), cfg.node_names(head))
    # ... and the controller's distance (/tracker/spherical, 20 triggers late) lags by 20 + 2.
    assert wired['mirror_controller']['ros__parameters']['distance_lag_triggers'] == 22
    unsynced = cfg.apply_set(head, ['tracker_head.hardware_sync=false'])
    assert wiring(unsynced) == (None, None, None)           # stamped at publication: no lag
    mine = cfg.apply_set(delayed, ['trigger_clock.lockstep_pipeline_triggers=40',
                                   'ekf_fusion.output_delay_s=0.0'])
    assert wiring(mine) == (40, 41, 0.0)          # given values kept; the controller follows


def test_lockstep_sensor_timeouts_outlast_the_fused_pose_pipeline():
    rig = cfg.load_rig_config(cfg.default_config_path())
    names = ('tracker_timeout_s', 'imu_timeout_s', 'encoder_timeout_s')

    def timeouts(config):
        wired = wire_trigger_clock(apply_run_options(config, clock='lockstep'),
                                   cfg.node_names(config))
        return tuple(wired['ekf_fusion']['ros__parameters'].get(n) for n in names)
    assert timeouts(rig) == (None, None, None)  # lag 1: 10/20/40 ms outlast 1 ms + 3 periods
    # Encoders 4 samples late at 250 Hz: lag 18 triggers. A sensor held back may look silent
    # for its period plus 19 trigger periods, so each timeout is at least that plus one period.
    delayed = cfg.apply_set(rig, ['encoder_publisher.transport_delay_samples=4'])
    tracker, imu, encoders = timeouts(delayed)
    assert tracker == pytest.approx(1e-3 + 20e-3) and imu == pytest.approx(2e-3 + 20e-3)
    assert encoders is None                     # 40 ms > 4 ms + 20 ms: the default stays
    mine = cfg.apply_set(delayed, ['ekf_fusion.tracker_timeout_s=0.005'])
    assert timeouts(mine)[0] == 0.005           # given values kept


def test_lockstep_holds_the_first_fused_poses_for_both_sensors_wherever_they_run():
    rig = cfg.load_rig_config(cfg.default_config_path())

    def awaits(nodes, config=rig, clock='lockstep'):
        wired = wire_trigger_clock(apply_run_options(config, clock=clock), nodes)
        return wired['ekf_fusion']['ros__parameters'].get('await_first_samples')
    everything = cfg.node_names(rig)
    assert awaits(everything) is True
    assert awaits(everything, clock='realtime') is None
    # The trigger clock's host knows every participant: an IMU not started and not remote
    # does not run at all, and ekf_fusion must not wait for it.
    assert awaits([n for n in everything if n != 'imu_publisher']) is None
    # Another host (trackerpose rig --nodes ekf_fusion) goes by the config: the sensors run on
    # the trigger clock's host, so the split rig's ekf_fusion holds like the single host's.
    assert awaits(['ekf_fusion', 'mirror_controller']) is True
    mine = cfg.apply_set(rig, ['ekf_fusion.await_first_samples=false'])
    assert awaits(everything, config=mine) is False


def test_realtime_gives_head_and_controller_one_command_latency_of_20_ms_of_wall_time():
    rig = cfg.load_rig_config(cfg.default_config_path())

    def latencies(config, clock):
        wired = wire_trigger_clock(apply_run_options(config, clock=clock), cfg.node_names(config))
        return tuple(wired[n]['ros__parameters'].get('command_latency_triggers')
                     for n in ('tracker_head', 'mirror_controller'))
    assert latencies(rig, 'lockstep') == (None, None)        # lockstep: every command in time
    assert latencies(rig, 'realtime') == (20, 20)            # 20 ms at 1 kHz
    slow = cfg.apply_set(rig, ['trigger_clock.real_time_factor=0.25'])
    assert latencies(slow, 'realtime') == (5, 5)             # 20 ms of wall time = 5 rig periods
    mine = cfg.apply_set(rig, ['mirror_controller.command_latency_triggers=7'])
    assert latencies(mine, 'realtime') == (7, 7)             # one given: the other follows
    both = cfg.apply_set(rig, ['tracker_head.command_latency_triggers=3',
                               'mirror_controller.command_latency_triggers=0'])
    assert latencies(both, 'realtime') == (3, 0)             # both given: kept as they are


def test_plan_selects_nodes_wires_remote_ones_and_starts_the_clock_last(tmp_path):
    plan = plan_rig(cfg.merge_config({}, ROLE_RIG), tmp_path, exclude=['sensor_b'],
                    remote=['estimator'], clock='lockstep', duration_s=3)
    assert plan.names == ('sensor_a', 'head', 'controller', 'trigger_clock')
    assert plan.remote == ('estimator',)
    params = yaml.safe_load(plan.params_file.read_text())['/trigger_clock']['ros__parameters']
    assert params == {'mode': 'lockstep', 'duration_s': 3.0,
                      'lockstep_wait_topics': ['/head/out', '/ctrl/out', '/est/out'],
                      'wait_for_subscribers': 2}
    head = dict(zip(plan.names, plan.launches, strict=True))['head']
    assert head.argv == ('x', '--ros-args', '-r', '__node:=head', '--params-file',
                         str(plan.params_file))


def test_default_command_runs_the_node_module_with_this_interpreter(tmp_path):
    config = cfg.merge_config({}, {'fpga_centroid': {}})
    (launch,) = plan_rig(config, tmp_path).launches
    assert launch.argv[:3] == (sys.executable, '-m', 'trackerpose_ros.nodes.fpga_centroid')


def test_record_adds_the_recorder_even_to_a_subset(tmp_path):
    plan = plan_rig(cfg.merge_config({}, ROLE_RIG), tmp_path, nodes=['sensor_a'],
                    record_dir=tmp_path / 'bag', commands={'bag_recorder': 'y'})
    assert plan.names == ('sensor_a', 'bag_recorder')
    params = plan.config['bag_recorder']['ros__parameters']
    assert params == {'output': str((tmp_path / 'bag').resolve()), 'all_topics': True}


def test_replacement_commands_are_split_like_a_shell(tmp_path):
    config = cfg.merge_config({}, {'ekf_fusion': {}})
    (launch,) = plan_rig(config, tmp_path,
                         commands={'ekf_fusion': "python 'my filter.py' --gain 2"}).launches
    assert launch.argv[:4] == ('python', 'my filter.py', '--gain', '2')


@pytest.mark.parametrize('kwargs, message', [
    (dict(nodes=['sensor']), '--nodes: sensor not in the rig config'),
    (dict(commands={'imu': 'x'}), '--replace: imu not in the rig config'),
    (dict(merge={'trigger_clock': {'restart': 'on-failure'}}), 'restart must be never'),
    (dict(merge={'head': {'restart': 'always'}}),
     'section head.restart .* is not one of never, on-failure'),
    (dict(merge={'head': {'lockstep_output': 'out'}}), 'must be an absolute topic name'),
    (dict(merge={'/**': {'command': 'x'}}), 'command may only be set per node'),
    (dict(merge={'my_node': {}}), "node 'my_node' has no executable"),
    (dict(duration_s=-1.0), 'must be a positive number'),
    (dict(pace=1.0), '--pace paces lockstep: it needs --clock lockstep'),
    (dict(clock='lockstep', pace=-1.0), '--pace -1.0: must be a positive real-time factor'),
])
def test_bad_plans_are_rejected_naming_the_culprit(tmp_path, kwargs, message):
    config = cfg.merge_config(cfg.merge_config({}, ROLE_RIG), kwargs.pop('merge', {}))
    with pytest.raises(ValueError, match=message):
        plan_rig(config, tmp_path, **kwargs)


def test_a_record_folder_or_calibration_file_a_node_would_refuse_is_refused_first(tmp_path):
    config = cfg.load_rig_config(cfg.default_config_path())
    with pytest.raises(ValueError, match='--record .*: already exists; a bag folder must be new'):
        plan_rig(config, tmp_path / 'run', record_dir=tmp_path)
    missing = cfg.apply_set(
        config, [f'environment_compensator.calibration_file={tmp_path}/no.yaml'])
    with pytest.raises(ValueError, match='parameter environment_compensator.calibration_file: '
                                         'cannot read calibration file .*no.yaml'):
        plan_rig(missing, tmp_path / 'run')
    # Another host's file is that host's business; a local filter that would get it is told.
    plan_rig(missing, tmp_path / 'run', remote=['environment_compensator', 'ekf_fusion'])
    with pytest.raises(ValueError, match="parameter ekf_fusion.calibration_file: cannot read "
                                         ".*no.yaml.*--set ekf_fusion.calibration_file=''"):
        plan_rig(missing, tmp_path / 'run', remote=['environment_compensator'])
    plan_rig(cfg.apply_set(missing, ["ekf_fusion.calibration_file=''"]), tmp_path / 'run',
             remote=['environment_compensator'])


def test_node_parameters_are_checked_against_the_schema_before_anything_starts(tmp_path):
    config = cfg.apply_set(cfg.merge_config({}, {'fpga_centroid': {}}),
                           ['fpga_centroid.effective_length=5.0'])
    with pytest.raises(ValueError, match='effective_length'):
        plan_rig(config, tmp_path)


def test_children_get_the_rig_defaults_only_where_the_caller_set_nothing():
    env = child_environment({})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text() == DDS_PROFILE
    env = child_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '7',
                             'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET' and env['ROS_DOMAIN_ID'] == '7'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env


# ---------------------------------------------------------------------------------------------
# Processes


def test_lockstep_run_ends_with_the_clock_and_logs_every_node(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'}, robot_motion={'role': 'truth'},
                         ekf_fusion={'role': 'estimate'})
    plan = plan_rig(config, tmp_path / 'run', clock='lockstep', duration_s=1.0)
    with Rig(plan) as rig:
        outcome = rig.wait(timeout_s=30.0)
    assert outcome is not None and outcome.code == 0
    assert 'end of its duration' in outcome.reason
    clock_log = rig.log_path('trigger_clock').read_text()
    # what the orchestrator wired reached the node through the params file
    assert "mode lockstep, wait_for_subscribers 1, lockstep_wait_topics ['/fusion/odom']" \
        in clock_log
    assert 'clock done after 51 triggers' in clock_log
    assert 'ekf_fusion is estimate' in rig.log_path('ekf_fusion').read_text()


def test_a_node_dying_mid_run_fails_the_run_naming_it(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'},
                         robot_motion={'role': 'truth', 'exit_after_triggers': 5})
    plan = plan_rig(config, tmp_path / 'run', duration_s=30.0)
    with Rig(plan) as rig:
        outcome = rig.wait(timeout_s=30.0)
    assert outcome.code == 1
    assert outcome.reason == 'node robot_motion exited unexpectedly with code 3'


def test_on_failure_restarts_with_backoff_up_to_the_limit(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'},
                         robot_motion={'role': 'truth', 'exit_after_triggers': 3,
                                       'restart': 'on-failure', 'restart_limit': 2,
                                       'restart_backoff_s': 0.05})
    plan = plan_rig(config, tmp_path / 'run', duration_s=60.0)
    with Rig(plan) as rig:
        outcome = rig.wait(timeout_s=60.0)
    assert outcome.code == 1 and 'robot_motion' in outcome.reason
    assert 'restart limit reached' in outcome.reason
    assert len(rig.pids()['robot_motion']) == 3
    assert rig.log_path('robot_motion').read_text().count('failing after 3 triggers') == 3


def test_a_node_failing_at_start_up_is_reported_with_its_message(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'},
                         fpga_centroid={'role': 'crash', 'exit_code': 2})
    rig = Rig(plan_rig(config, tmp_path / 'run'))
    with pytest.raises(RigError, match='(?s)fpga_centroid exited during start-up with code 2.*'
                                       r'\[fpga_centroid\] bad parameter exit_code'):
        rig.start()


def test_a_failed_start_stops_a_node_not_yet_up_with_sigterm(fake, tmp_path, domain):
    # SIGINT would give a node still importing a KeyboardInterrupt traceback in the log.
    seen = tmp_path / 'signal.txt'
    catcher = textwrap.dedent(f'''
        import pathlib, signal, time
        def note(number, _frame):
            pathlib.Path({str(seen)!r}).write_text(signal.Signals(number).name)
            raise SystemExit(0)
        signal.signal(signal.SIGINT, note)
        signal.signal(signal.SIGTERM, note)
        time.sleep(60)''')
    config = fake_config(fake, trigger_clock={'role': 'clock'},
                         fpga_centroid={'role': 'crash', 'exit_code': 2})
    config = cfg.merge_config(config, {'robot_motion': {
        'command': [sys.executable, '-c', catcher], 'samples_trigger': False}})
    rig = Rig(plan_rig(config, tmp_path / 'run'))
    with pytest.raises(RigError, match='fpga_centroid exited during start-up'):
        rig.start()
    assert seen.read_text() == 'SIGTERM'


def test_a_node_that_never_joins_the_graph_times_out_by_name(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'})
    config = cfg.merge_config(config, {'fpga_centroid': {
        'command': [sys.executable, '-c', 'import time; time.sleep(60)']}})
    rig = Rig(plan_rig(config, tmp_path / 'run'), startup_timeout_s=1.5)
    with pytest.raises(RigError, match=r'not up after 1.5 s: fpga_centroid \(not in the ROS graph'):
        rig.start()


def test_stop_kills_a_node_that_ignores_sigint_after_the_grace_period(fake, tmp_path, domain):
    config = fake_config(fake, fpga_centroid={'ignore_sigint': True})
    rig = Rig(plan_rig(config, tmp_path / 'run'), stop_timeout_s=0.5)
    rig.start()
    (pid,) = rig.pids()['fpga_centroid']
    started = time.monotonic()
    rig.stop()
    assert time.monotonic() - started < 2.0
    assert not Path(f'/proc/{pid}').exists()
    assert 'did not stop within 0.5 s' in (rig.log_dir / 'rig.log').read_text()


# ---------------------------------------------------------------------------------------------
# The command line


def start_cli(args, tmp_path):
    return subprocess.Popen([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
                            env=os.environ.copy())


def read_until(proc, text: str, timeout_s: float = 30.0) -> str:
    """Read the process's stdout until a line contains ``text``."""
    seen = b''
    deadline = time.monotonic() + timeout_s
    with selectors.DefaultSelector() as selector:
        selector.register(proc.stdout, selectors.EVENT_READ)
        while text.encode() not in seen:
            left = deadline - time.monotonic()
            if left <= 0 or not selector.select(left):
                raise TimeoutError(f'{text!r} not printed within {timeout_s} s:\n{seen.decode()}')
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                raise AssertionError(f'exited before printing {text!r}:\n{seen.decode()}')
            seen += chunk
    return seen.decode()


def write_config(path: Path, config: dict) -> Path:
    path.write_text(yaml.safe_dump(config))
    return path


def test_cli_run_prefixes_output_and_prints_the_topic_summary(fake, tmp_path, domain):
    config = fake_config(fake, trigger_clock={'role': 'clock'}, robot_motion={'role': 'truth'})
    path = write_config(tmp_path / 'rig.yaml', config)
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--config', str(path),
         '--duration', '1', '--clock', 'lockstep', '--summary', '--run-dir', 'run'],
        capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '[robot_motion] robot_motion is truth' in result.stdout
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()
            if line.startswith('/')}
    # 51 triggers at 50 Hz from rig time 1.0 s to 2.0 s
    assert rows['/rig/trigger'][1:] == ['sensor_msgs/msg/TimeReference', '51', '50.0',
                                        '1.000000', '2.000000']
    assert rows['/rig/truth/odom'][2] == '51'
    assert (tmp_path / 'run' / 'logs' / 'robot_motion.log').read_text().startswith(
        'robot_motion is truth')


def test_cli_removes_its_temporary_run_directory_after_a_normal_end_only(fake, tmp_path, domain):
    def run(config):
        result = subprocess.run(
            [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--config',
             str(write_config(tmp_path / 'rig.yaml', config)), '--duration', '0.5', '--clock',
             'lockstep'], capture_output=True, text=True, timeout=60, cwd=tmp_path)
        run_dir = Path(result.stdout.split('run directory ')[1].split(';')[0])
        return result, run_dir
    ok, run_dir = run(fake_config(fake, trigger_clock={'role': 'clock'},
                                  robot_motion={'role': 'truth'}))
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert not run_dir.exists()
    failed, run_dir = run(fake_config(fake, trigger_clock={'role': 'clock'},
                                      fpga_centroid={'role': 'crash', 'exit_code': 2}))
    assert failed.returncode == 1
    assert (run_dir / 'logs' / 'fpga_centroid.log').exists()
    assert f'params file and logs kept in {run_dir}' in failed.stderr


@pytest.mark.parametrize('signum, code', [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cli_stops_every_node_within_5_s_on_a_signal(fake, tmp_path, domain, signum, code):
    config = fake_config(fake, trigger_clock={'role': 'clock', 'duration_s': 600.0},
                         robot_motion={'role': 'truth'}, fpga_centroid={})
    proc = start_cli(['--config', str(write_config(tmp_path / 'rig.yaml', config))], tmp_path)
    try:
        read_until(proc, 'rig up')
        assert len(marked_processes(domain)) == 4  # the orchestrator and its three nodes
        started = time.monotonic()
        proc.send_signal(signum)
        assert proc.wait(timeout=10) == code
        assert time.monotonic() - started < 5.0
    finally:
        proc.kill()
        proc.wait()
    assert wait_gone(domain, timeout_s=1.0) == []


def test_nodes_die_with_a_killed_orchestrator(fake, tmp_path, domain):
    config = fake_config(fake, fpga_centroid={}, psd_adc_emulator={})
    proc = start_cli(['--config', str(write_config(tmp_path / 'rig.yaml', config))], tmp_path)
    try:
        read_until(proc, 'rig up')
        proc.kill()
        proc.wait(timeout=10)
        assert wait_gone(domain) == []
    finally:
        proc.kill()
        proc.wait()


def test_cli_reports_configuration_errors_with_exit_code_2(tmp_path, domain):
    path = write_config(tmp_path / 'rig.yaml', {'fpga_centroid': {'ros__parameters': {}}})
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--config',
                             str(path), '--set', 'imu_publisher.rate_hz=5.0'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "node 'imu_publisher' is not in the rig config" in result.stderr


def test_cli_names_the_file_or_set_item_that_gave_a_bad_value(tmp_path):
    path = write_config(tmp_path / 'rig.yaml', {'mirror_controller': {'ros__parameters': {
        'controller': 'pdi'}}})

    def dry_run(*options):
        return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--run-dir',
                               str(tmp_path / 'run'), '--dry-run', *options],
                              capture_output=True, text=True, timeout=60)
    from_file = dry_run('--config', str(path))
    assert from_file.returncode == 2
    assert f'{path}: mirror_controller.controller = ' in from_file.stderr
    from_set = dry_run('--set', 'mirror_controller.controller=pdi')
    assert from_set.returncode == 2
    assert "--set 'mirror_controller.controller=pdi': mirror_controller" in from_set.stderr


def test_a_configuration_error_leaves_no_run_directory_behind(tmp_path):
    """Without --run-dir the rig makes one in TMPDIR; a run refused for its configuration
    removed nothing, and each typo left an empty trackerpose_rig_* folder."""
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--set',
                             'mirror_controller.controller=pdi'], capture_output=True, text=True,
                            timeout=60, env=dict(os.environ, TMPDIR=str(tmp_path)))
    assert result.returncode == 2, result.stderr
    assert "--set 'mirror_controller.controller=pdi'" in result.stderr
    assert not list(tmp_path.glob('trackerpose_rig_*'))


def test_cli_dry_run_prints_the_commands_and_the_network_settings(tmp_path):
    path = write_config(tmp_path / 'rig.yaml', {'fpga_centroid': {'ros__parameters': {}}})
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--config',
                             str(path), '--run-dir', str(tmp_path / 'run'), '--dry-run',
                             '--replace', 'fpga_centroid=python mine.py', '--domain-id', '42',
                             '--discovery-range', 'subnet'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'network: ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in result.stdout
    params = tmp_path / 'run' / 'params.yaml'
    assert f'fpga_centroid: python mine.py --ros-args -r __node:=fpga_centroid --params-file ' \
           f'{params}' in result.stdout


def test_cli_seed_sets_every_nodes_seed_and_a_wrong_one_is_named(tmp_path):
    def dry_run(*options):
        return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--run-dir',
                               str(tmp_path / 'run'), '--dry-run', *options],
                              capture_output=True, text=True, timeout=60)
    assert dry_run('--seed', '9').returncode == 0
    params = yaml.safe_load((tmp_path / 'run' / 'params.yaml').read_text())
    assert params['/**']['ros__parameters']['seed'] == 9
    bad = dry_run('--seed', '-3')
    assert bad.returncode == 2 and "argument --seed: must be >= 0, got '-3'" in bad.stderr


def test_umbrella_help_lists_the_existing_subcommands():
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', '--help'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert 'rig' in result.stdout and 'node' in result.stdout


def test_node_subcommand_runs_one_node_with_its_ros_arguments(domain):
    def node(*ros_args):
        return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'node',
                               'trigger_clock', '--ros-args', *ros_args],
                              capture_output=True, text=True, timeout=60)
    # CONTRACT: the trigger clock exits 0 by itself after duration_s; a bad parameter is named
    finished = node('-p', 'duration_s:=0.05', '-p', 'use_sim_time:=false')
    assert finished.returncode == 0, finished.stderr
    rejected = node('-p', 'mode:=bogus')
    assert rejected.returncode != 0 and 'mode' in rejected.stderr
    unknown = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'node', 'nope'],
                             capture_output=True, text=True, timeout=60)
    assert unknown.returncode == 2 and "invalid choice: 'nope'" in unknown.stderr


MUTE_AFTER = '''\
import sys
import rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import TimeReference
rclpy.init()
node = rclpy.create_node('ekf_fusion')
publisher = node.create_publisher(Odometry, '/fusion/odom', 10)
limit, count = int(sys.argv[1]), [0]
def on_trigger(msg):
    count[0] += 1
    if count[0] <= limit:
        out = Odometry()
        out.header.stamp = msg.header.stamp
        publisher.publish(out)
node.create_subscription(TimeReference, '/rig/trigger', on_trigger, 10)
try:
    rclpy.spin(node)
except BaseException:
    pass
'''


@pytest.mark.parametrize('answered', [50, 20])
def test_a_lockstep_run_that_timed_out_exits_3_and_lists_the_problems(tmp_path, domain,
                                                                      answered):
    """An output node that stops answering after 20 of 50 triggers: the run finished, but not
    reproducibly (it used to exit 0); the nodes' last statuses are listed as the report does."""
    script = tmp_path / 'fusion.py'
    script.write_text(MUTE_AFTER)
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--nodes', 'trigger_clock,ekf_fusion',
         '--clock', 'lockstep', '--duration', '0.05', '--replace',
         f'ekf_fusion={sys.executable} {script} {answered}',
         '--set', 'trigger_clock.lockstep_timeout_s=0.02'],
        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    if answered == 50:
        assert result.returncode == 0, result.stderr[-2000:]
        assert 'problems' not in result.stderr
        return
    assert result.returncode == 3, result.stderr[-2000:]
    assert "problems in the nodes' last /diagnostics" in result.stderr
    timeouts = int(result.stderr.split('`lockstep_timeouts` = ')[1].split()[0])
    assert 25 <= timeouts <= 30  # the 30 unanswered triggers (the last may end the run)
    assert f'lockstep timed out {timeouts} time(s)' in result.stderr


def test_a_failing_callback_does_not_stop_the_session(ros_domain, capfd):
    """The rig's listeners run on one session thread: a callback that raises (a message field
    of an unexpected type) is printed, and later calls still run."""
    from std_msgs.msg import String

    from trackerpose_ros.orchestrator import RosSession

    session = RosSession('trackerpose_test_session')
    try:
        received = []

        def fails(msg):
            received.append(msg.data)
            raise ValueError('a bug in a listener')

        session.call(session.node.create_subscription, String, '/listener_bug', fails, 10)
        publisher = session.call(session.node.create_publisher, String, '/listener_bug', 10)
        deadline = time.monotonic() + 10.0
        while not received and time.monotonic() < deadline:
            session.call(publisher.publish, String(data='x'))
            time.sleep(0.05)
        assert received
        assert session.call(lambda: 'still spinning') == 'still spinning'
        assert 'a bug in a listener' in capfd.readouterr().err
    finally:
        session.close()


def test_sigint_on_a_lockstep_run_is_no_lockstep_stall(tmp_path, domain):
    """Stopped mid-run, the trigger clock stops waiting at once: its wait for outputs of nodes
    that are stopping too used to run out its 2 s and count a lockstep timeout."""
    process = subprocess.Popen(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--clock', 'lockstep', '--compose',
         '--nodes', 'trigger_clock,tracker_head,psd_adc_emulator,fpga_centroid,'
         'mirror_controller'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path)
    lines = []
    try:
        for line in process.stdout:
            lines.append(line)
            if 'lockstep trigger at' in line:  # the trigger clock runs
                time.sleep(2.0)
                process.send_signal(signal.SIGINT)
                break
        rest = rest_of_output(process, timeout_s=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    output = ''.join(lines) + rest
    assert process.returncode == 130, output[-3000:]
    assert 'lockstep stall' not in output and 'lockstep_timeouts' not in output, output[-3000:]


def test_the_end_of_run_problems_are_those_of_this_rigs_nodes_only():
    """A split rig: the other host's nodes publish on the same /diagnostics; each host lists
    only its own."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from trackerpose_ros.rig_health import HealthListener

    health = HealthListener(session=None, nodes=['ekf_fusion', 'mirror_controller'])
    health._on_diagnostics(DiagnosticArray(status=[
        DiagnosticStatus(level=DiagnosticStatus.WARN, name='/ekf_fusion', message='coasting'),
        DiagnosticStatus(level=DiagnosticStatus.WARN, name='/imu_publisher', message='late',
                         values=[KeyValue(key='missed', value='3')])]))
    assert health.problems() == ['/ekf_fusion: last status WARN "coasting"']


def test_the_rig_gives_the_compensator_and_the_filter_the_heads_distance_meter(tmp_path):
    """With --set tracker_head.distance.mode=adm alone, both went on modelling the default
    ifm_set_by_adm tracker (its ranging σ and its zero after a break). What a config sets for
    them is kept."""
    config = cfg.apply_set(cfg.load_rig_config(cfg.default_config_path()),
                           ['tracker_head.distance.mode=adm',
                            'tracker_head.distance.adm_accuracy_constant_m=2e-5',
                            'ekf_fusion.tracker_adm_accuracy_per_m=1e-6'])
    plan = plan_rig(config, tmp_path)
    written = cfg.read_yaml_file(plan.params_file, 'params')  # sections '/NODE', as rcl reads
    params = {name.removeprefix('/') if name != '/**' else name: section
              for name, section in written.items()}
    compensator = node_parameters(params, 'environment_compensator')[PointUncertaintyParams]
    fusion = node_parameters(params, 'ekf_fusion')[EkfParams]
    assert (compensator.distance_mode, compensator.adm_accuracy_constant_m,
            compensator.adm_accuracy_per_m) == ('adm', 2e-5, 0.3e-6)
    assert (fusion.tracker_distance_mode, fusion.tracker_adm_accuracy_constant_m,
            fusion.tracker_adm_accuracy_per_m) == ('adm', 2e-5, 1e-6)


def test_the_rig_gives_the_filter_the_compensators_calibration_file(tmp_path):
    """The fusion filter considers the calibration the points it fuses were compensated with
    (its own uncertainty in the published covariance): the rig copies the compensator's file
    unless the config sets the filter's, also to ''."""
    from trackerpose_ros.calibration.files import save_calibration
    from trackerpose_ros.core.compensation import Calibration, SphereCalibration
    from trackerpose_ros.sim.fusion_stage import FusionCalibrationParams

    path = save_calibration(tmp_path / 'cal.yaml', Calibration(
        sphere=SphereCalibration(offset_m=2e-5, uncertainty_m=3e-6)))

    def planned(*sets):
        config = cfg.apply_set(cfg.load_rig_config(cfg.default_config_path()),
                               [f'environment_compensator.calibration_file={path}', *sets])
        plan = plan_rig(config, tmp_path / f'run{len(sets)}')
        written = cfg.read_yaml_file(plan.params_file, 'params')
        params = {name.removeprefix('/') if name != '/**' else name: section
                  for name, section in written.items()}
        return node_parameters(params, 'ekf_fusion')[FusionCalibrationParams].calibration_file

    assert planned() == str(path)
    assert planned("ekf_fusion.calibration_file=''") == ''


@pytest.mark.parametrize('script, reason', [
    ('#!/usr/bin/env python3\n', 'Permission denied (chmod +x it, or give the interpreter'),
    (None, 'No such file or directory')])
def test_a_replacement_that_cannot_be_started_is_one_error_line(ros_domain, tmp_path, script,
                                                                reason):
    """A --replace command that is not executable (a common mistake) or does not exist ended the
    rig with a Python traceback."""
    command = tmp_path / 'my_fusion.py'
    if script is not None:
        command.write_text(script)  # not chmod +x
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--nodes', 'ekf_fusion',
         '--replace', f'ekf_fusion={command}'], capture_output=True, text=True, timeout=120,
        cwd=tmp_path)
    assert result.returncode == 1
    assert 'Traceback' not in result.stderr
    assert f'error: node ekf_fusion: cannot start {command}: {reason}' in result.stderr


@pytest.mark.parametrize('options', [{'exclude': ['ekf_fusion']}, {'nodes': ['tracker_head']},
                                     {'remote': ['ekf_fusion']}])
def test_a_replacement_left_out_by_another_option_is_refused(tmp_path, options):
    """--exclude ekf_fusion --replace ekf_fusion=... started no ekf_fusion at all, silently."""
    config = cfg.load_rig_config(cfg.default_config_path())
    with pytest.raises(ValueError, match=r'--replace ekf_fusion: not started here'):
        plan_rig(config, tmp_path, commands={'ekf_fusion': 'python my_fusion.py'}, **options)


def test_a_replaced_node_takes_parameters_of_its_own_in_lockstep(tmp_path):
    """--set ekf_fusion.alpha=0.3 with --replace ekf_fusion=... was refused in lockstep: the
    wiring checked the replacement's section against our ekf_fusion's parameters."""
    config = cfg.apply_set(cfg.load_rig_config(cfg.default_config_path()),
                           ['ekf_fusion.alpha=0.3'])
    plan = plan_rig(config, tmp_path, clock='lockstep',
                    commands={'ekf_fusion': 'python my_ekf.py'})
    assert cfg.get_param(plan.config, 'ekf_fusion', 'alpha') == 0.3
    assert 'alpha: 0.3' in plan.params_file.read_text()


@pytest.mark.parametrize('exclude, waits', [([], True), (['mirror_controller'], False)])
def test_the_head_waits_for_commands_in_lockstep_only_with_a_controller_in_the_rig(
        tmp_path, exclude, waits):
    """With mirror_controller excluded (yours runs outside the rig) the head waited
    command_timeout_s for every trigger: 54 triggers in 53.5 s (walkthrough)."""
    config = cfg.load_rig_config(cfg.default_config_path())
    plan = plan_rig(config, tmp_path, clock='lockstep', exclude=exclude)
    assert cfg.get_param(plan.config, 'tracker_head', 'wait_for_command') is waits
    remote = plan_rig(config, tmp_path / 'remote', clock='lockstep',
                      remote=['mirror_controller'])
    assert cfg.get_param(remote.config, 'tracker_head', 'wait_for_command') is True


STAMPS_WITH_NOW = '''
import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

rclpy.init()
node = Node('ekf_fusion')
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
out = node.create_publisher(Odometry, '/fusion/odom', qos)


def on_point(msg):
    odom = Odometry()
    odom.header.stamp = node.get_clock().now().to_msg()  # the mistake: not msg.header.stamp
    odom.header.frame_id = 'tracker'
    out.publish(odom)


node.create_subscription(PointStamped, '/tracker/point', on_point, qos)
rclpy.spin(node)
'''


@pytest.mark.integration
def test_a_lockstep_output_stamped_with_now_is_named_in_the_stall_warning(ros_domain, tmp_path):
    """A replacement that stamped /fusion/odom with its clock's now() stalled lockstep 2 s per
    trigger with only 'lockstep: no [/fusion/odom]' (walkthrough): the warning now says the
    topic comes, stamped before the trigger it is awaited for."""
    script = tmp_path / 'my_fusion.py'
    script.write_text(STAMPS_WITH_NOW)
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--clock', 'lockstep',
         '--duration', '0.03', '--set', 'trigger_clock.lockstep_timeout_s=0.3',
         '--replace', f'ekf_fusion={sys.executable} {script}'],
        capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert result.returncode == 3, result.stdout[-2000:] + result.stderr[-2000:]
    assert "lockstep: no ['/fusion/odom']" in result.stdout
    assert 'its newest stamped' in result.stdout and 'not the node clock' in result.stdout, \
        result.stdout[-3000:]

"""The pytest kit (trackerpose_ros.testing): fixtures over stand-in rclpy nodes.

The stand-in rig (see test_orchestrator.py) has a trigger clock at 50 Hz from rig time 1.0 s, a
truth node publishing /rig/truth/odom at every trigger and an estimator publishing truth plus a
known offset on /fusion/odom, so the probe's comparisons have exact expected values.
"""

import importlib.metadata
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from test_orchestrator import FAKE_NODE, fake_config, marked_processes, wait_gone

from trackerpose_ros.orchestrator import RigError
from trackerpose_ros.testing import lock_fraction, position_errors
from trackerpose_ros.testing.domain import DomainLease

PLUGIN = 'trackerpose_ros.testing.plugin'
REGISTERED = any(ep.value == PLUGIN for ep in importlib.metadata.entry_points(group='pytest11'))
pytest_plugins = ['pytester'] + ([] if REGISTERED else [PLUGIN])
PLUGIN_ARGS = [] if REGISTERED else ['-p', PLUGIN]
GRID_NS = 20_000_000  # 50 Hz


@pytest.fixture
def fake(tmp_path):
    script = tmp_path / 'fake_node.py'
    script.write_text(FAKE_NODE)
    return script


@pytest.fixture
def marked(monkeypatch, ros_domain):
    """Mark every process the test starts; afterwards none may be left (request it before
    ``rig``, so that it is torn down after the rig)."""
    mark = f'kit-{os.getpid()}-{ros_domain}-{time.monotonic_ns()}'
    monkeypatch.setenv('TRACKERPOSE_TEST_MARK', mark)
    yield mark
    assert wait_gone(mark) == []


# ---------------------------------------------------------------------------------------------
# Pure helpers


def test_position_errors_are_the_rmse_and_max_of_the_3d_error_norm_over_common_stamps():
    truth = {0: (0.0, 0.0, 0.0), 10: (1.0, 1.0, 1.0), 20: (2.0, 2.0, 2.0)}
    estimate = {0: (3.0, 4.0, 0.0), 10: (1.0, 1.0, 1.0), 30: (9.0, 9.0, 9.0)}
    error = position_errors(estimate, truth)
    # common stamps 0 and 10: error norms 5 and 0
    assert error.count == 2
    np.testing.assert_allclose([error.rmse_m, error.max_m], [math.sqrt(12.5), 5.0], rtol=1e-12)
    assert position_errors(estimate, truth, start_s=5e-9).rmse_m == 0.0


def test_lock_fraction_counts_finite_centroids_in_the_window():
    nan = float('nan')
    points = {k * 1_000_000: ((nan, nan) if k in (2, 5, 7) else (0.0, 1e-4)) for k in range(10)}
    assert lock_fraction(points) == pytest.approx(0.7, abs=1e-15)
    assert lock_fraction(points, start_s=0.005, end_s=0.007) == pytest.approx(1 / 3, abs=1e-15)
    with pytest.raises(ValueError, match='no centroid samples'):
        lock_fraction(points, start_s=1.0)


def test_domain_leases_are_exclusive_until_released():
    ids = range(150, 152)
    first = DomainLease(ids)
    second = DomainLease(ids)
    assert {first.domain_id, second.domain_id} == {150, 151}
    with pytest.raises(RuntimeError, match='every ROS domain id in 150..151 is in use'):
        DomainLease(ids)
    first.release()
    assert DomainLease(ids).domain_id == first.domain_id
    second.release()


def test_consecutive_leases_move_on_to_another_domain():
    # What one test's processes left in the graph must not be seen by the next test.
    ids = range(160, 170)
    first = DomainLease(ids)
    first.release()
    second = DomainLease(ids)
    second.release()
    assert second.domain_id != first.domain_id


def test_ros_domain_sets_a_leased_id_and_localhost_discovery(ros_domain):
    assert 100 <= ros_domain <= 200
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    with pytest.raises(RuntimeError, match='in use'):
        DomainLease(range(ros_domain, ros_domain + 1))


# ---------------------------------------------------------------------------------------------
# Fixtures against a live stand-in rig


def test_a_replaced_node_is_compared_with_truth_stamp_by_stamp(marked, rig, probe, fake,
                                                              tmp_path):
    user_node = tmp_path / 'my_filter.py'
    user_node.write_text(FAKE_NODE.replace("print(f'{node.get_name()} is",
                                           "print(f'user {node.get_name()} is"))
    probe.subscribe('/rig/trigger')
    probe.subscribe('/rig/truth/odom')
    probe.subscribe('/fusion/odom')
    running = rig(fake_config(fake, trigger_clock={'role': 'clock'},
                              robot_motion={'role': 'truth'},
                              ekf_fusion={'role': 'estimate', 'offset_m': 1e-3}),
                  replace={'ekf_fusion': [sys.executable, str(user_node)]}, duration_s=1.0)
    # robot_motion, the rig's summary and this probe subscribe to /rig/trigger
    assert running.config['trigger_clock']['ros__parameters']['wait_for_subscribers'] == 3
    assert running.wait(timeout_s=30.0).code == 0
    # the user's node ran under the rig's name, with the rig's section of parameters
    assert 'user ekf_fusion is estimate' in running.log('ekf_fusion')
    probe.wait_for('/fusion/odom', 51)
    grid = [1_000_000_000 + k * GRID_NS for k in range(51)]
    assert sorted(probe.by_stamp('/rig/trigger')) == grid
    assert sorted(probe.by_stamp('/fusion/odom')) == grid
    error = probe.position_error()
    assert error.count == 51
    np.testing.assert_allclose([error.rmse_m, error.max_m], [1e-3, 1e-3], rtol=1e-9)
    assert probe.position_error(start_s=1.5, end_s=2.0).count == 26
    assert probe.latest('/fusion/odom').pose.pose.position.x == pytest.approx(2.0, abs=1e-12)
    assert running.timing.trigger_rate_hz == 50.0


def test_publish_injects_messages_stamped_on_the_rig_clock(marked, rig, probe, publish, fake):
    rig(fake_config(fake, trigger_clock={'role': 'clock'}, ekf_fusion={'role': 'estimate'}),
        clock='realtime', duration_s=600.0)
    probe.subscribe('/fusion/odom')
    publish.wait_for_subscribers('/rig/truth/odom', Odometry)
    sent = Odometry()
    sent.pose.pose.position.x = 4.25
    publish('/rig/truth/odom', sent)
    (echoed,) = probe.wait_for('/fusion/odom', 1)
    stamp = echoed.header.stamp.sec * 1_000_000_000 + echoed.header.stamp.nanosec
    assert echoed.pose.pose.position.x == 4.25
    # the stand-in clock publishes /clock at every trigger: the stamp is on its grid
    assert stamp >= 1_000_000_000 and (stamp - 1_000_000_000) % GRID_NS == 0


def test_probe_resolves_a_topic_type_from_the_graph(probe, publish):
    publish.wait_for_subscribers('/custom/text', String, count=0)
    probe.subscribe('/custom/text')
    publish.wait_for_subscribers('/custom/text', String)
    publish('/custom/text', String(data='hello'))
    assert probe.wait_for('/custom/text')[0].data == 'hello'


def test_probe_subscriptions_follow_the_reliability_of_the_publishers(probe, ros_session):
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros_session.call(ros_session.node.create_publisher, String, '/lossy', best_effort)
    probe.subscribe('/lossy', 'std_msgs/msg/String')
    probe.subscribe('/quiet', 'std_msgs/msg/String')  # no publisher yet: like the rig's

    def reliability(topic):
        (info,) = ros_session.call(ros_session.node.get_subscriptions_info_by_topic, topic)
        return info.qos_profile.reliability
    assert reliability('/lossy') == ReliabilityPolicy.BEST_EFFORT
    assert reliability('/quiet') == ReliabilityPolicy.RELIABLE


def test_a_dying_node_makes_probe_waits_fail_at_once_naming_it(marked, rig, probe, fake):
    rig(fake_config(fake, trigger_clock={'role': 'clock'},
                    robot_motion={'role': 'truth', 'exit_after_triggers': 5}),
        duration_s=600.0)
    started = time.monotonic()
    with pytest.raises(RigError, match='node robot_motion exited unexpectedly with code 3'):
        probe.wait_for('/rig/truth/odom', 1000, timeout_s=60.0)
    assert time.monotonic() - started < 20.0


# ---------------------------------------------------------------------------------------------
# The plugin inside a pytest run of its own

INNER = '''
import os
import pytest
from trackerpose_ros.config import merge_config

CONFIG = {config!r}
MARK = {mark!r}


def test_domain_is_set(ros_domain):
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain)


def test_environment_is_restored_afterwards():
    assert os.environ.get('ROS_DOMAIN_ID') == {outer_domain!r}


def test_failing_with_a_rig(rig, probe):
    running = rig(merge_config({{}}, CONFIG), duration_s=600.0)
    probe.wait_for('/rig/truth/odom', 5)
    assert False, 'the estimate is off'


def test_interrupted_with_a_rig(rig, probe, tmp_path):
    if not os.environ.get('INNER_WAIT_FOREVER'):
        pytest.skip('only in the Ctrl-C test')
    rig(merge_config({{}}, CONFIG), duration_s=600.0)
    probe.wait_for('/rig/truth/odom', 5)
    open(os.environ['INNER_READY'], 'w').write('up')
    probe.wait_for('/rig/truth/odom', 10**9, timeout_s=120.0)
'''


def inner_file(pytester, fake, mark):
    config = fake_config(fake, trigger_clock={'role': 'clock'}, robot_motion={'role': 'truth'})
    return pytester.makepyfile(test_inner=INNER.format(
        config=config, mark=mark, outer_domain=os.environ.get('ROS_DOMAIN_ID')))


def test_failure_report_holds_the_rig_logs_and_topic_summary(pytester, fake, marked):
    inner_file(pytester, fake, marked)
    result = pytester.runpytest_subprocess(*PLUGIN_ARGS, '-k', 'not interrupted',
                                           timeout=120)
    result.assert_outcomes(passed=2, failed=1)
    out = result.stdout.str()
    assert 'trackerpose rig 0' in out
    assert '--- robot_motion (last' in out and 'robot_motion is truth' in out
    assert '/rig/truth/odom' in out and 'nav_msgs/msg/Odometry' in out


def test_ctrl_c_mid_test_leaves_no_rig_process(pytester, fake, marked, tmp_path):
    inner_file(pytester, fake, marked)
    ready = tmp_path / 'ready'
    env = dict(os.environ, INNER_WAIT_FOREVER='1', INNER_READY=str(ready))
    proc = subprocess.Popen([sys.executable, '-m', 'pytest', *PLUGIN_ARGS, '-q', '-s',
                             '-k', 'interrupted', str(pytester.path)],
                            cwd=pytester.path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60.0
        while not ready.exists():
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, 'the inner rig did not come up'
            time.sleep(0.05)
        assert len(marked_processes(marked)) >= 3  # inner pytest + trigger_clock + robot_motion
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20.0)
    finally:
        proc.kill()
        proc.wait()
    assert wait_gone(marked, timeout_s=2.0) == []
    out = proc.stdout.read().decode()
    assert 'KeyboardInterrupt' in out

"""The rig's Fast DDS profile (``middleware.DDS_PROFILE``) in real processes: a reliable writer
hears within its 0.1 s heartbeat that a reader in another process has its samples (with Fast
DDS's default 3 s, after 2.6 s: a sample the transport dropped waited as long for its repair)."""

import subprocess
import sys
import textwrap

import pytest

from trackerpose_ros.orchestrator import child_environment

pytestmark = pytest.mark.integration

READER = textwrap.dedent('''
    import rclpy
    from sensor_msgs.msg import TimeReference
    from trackerpose_ros.nodes.qos import STREAM_QOS
    rclpy.init()
    node = rclpy.create_node('profile_reader')
    node.create_subscription(TimeReference, '/profile_check', lambda msg: None, STREAM_QOS)
    print('ready', flush=True)
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
''')
WRITER = textwrap.dedent('''
    import time
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import TimeReference
    from trackerpose_ros.nodes.qos import MATCH_SETTLE_S, STREAM_QOS
    rclpy.init()
    node = rclpy.create_node('profile_writer')
    publisher = node.create_publisher(TimeReference, '/profile_check', STREAM_QOS)
    deadline = time.monotonic() + 30.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(MATCH_SETTLE_S)
    results = []
    for trial in range(3):
        for k in range(100):
            publisher.publish(TimeReference())
        results.append(publisher.wait_for_all_acked(Duration(seconds=1.5)))
        time.sleep(0.37)  # another phase of the heartbeat
    print('acked', *results, flush=True)
''')


def test_a_reliable_writer_hears_within_a_second_that_another_process_has_its_samples(
        ros_domain):
    env = child_environment()
    reader = subprocess.Popen([sys.executable, '-c', READER], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        assert reader.stdout.readline().strip() == 'ready'
        writer = subprocess.run([sys.executable, '-c', WRITER], env=env, capture_output=True,
                                text=True, timeout=60)
        assert writer.returncode == 0, writer.stderr
        assert 'XMLPARSER' not in writer.stderr + writer.stdout  # the profile parses
        assert writer.stdout.split() == ['acked', 'True', 'True', 'True'], writer.stdout
    finally:
        reader.kill()
        reader.wait()


def test_a_process_of_ours_takes_the_rig_defaults_only_where_nothing_is_set():
    """Every node process (nodes.runner, bag.runner) applies them before rclpy.init: a node
    started by hand (ros2 run, trackerpose node) is on localhost, as in the rig."""
    from pathlib import Path

    from trackerpose_ros.middleware import DDS_PROFILE, use_rig_defaults

    env: dict[str, str] = {}
    use_rig_defaults(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text() == DDS_PROFILE
    mine = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'}
    use_rig_defaults(mine)
    assert mine == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                    'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'}

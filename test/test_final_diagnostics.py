"""Every node publishes its /diagnostics once more when it stops, so a recorded run ends with
each node's final counters: the real rig, recorded by ``trackerpose rig --record``."""

import subprocess
import sys

import pytest
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.integration

TRIGGERS = 300  # 0.3 s of lockstep at 1 kHz


def last_statuses(bag) -> dict[str, dict[str, str]]:
    """The values of each node's last /diagnostics status in ``bag``, by status name."""
    last = {}
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/diagnostics']
        for connection, _, raw in reader.messages(connections=connections):
            for status in reader.deserialize(raw, connection.msgtype).status:
                last[status.name] = {kv.key: kv.value for kv in status.values}
    return last


def test_a_recorded_run_ends_with_every_nodes_final_counters(ros_domain, tmp_path):
    """Before, the nodes' last second was never published: a 2.5 s run's last trigger_clock
    status said trigger 2344 and ekf_fusion's was a second old."""
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--clock', 'lockstep',
         '--duration', str(TRIGGERS / 1000), '--compose', '--record', 'bag'],
        capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    last = last_statuses(tmp_path / 'bag')
    # Counted per trigger by each node, so the run's last message must hold all of them.
    expected = {'/trigger_clock': ('trigger_index', TRIGGERS - 1),
                '/tracker_head': ('spherical_samples', TRIGGERS),
                '/fpga_centroid': ('blocks', TRIGGERS),
                '/mirror_controller': ('commands', TRIGGERS),
                '/environment_compensator': ('points', TRIGGERS),
                '/ekf_fusion': ('outputs', TRIGGERS),
                '/imu_publisher': ('last_trigger_index', TRIGGERS - 1)}
    for node, (key, count) in expected.items():
        assert int(last[node][key]) == count, (node, key, last[node])
    # The end of the run is no stall: the trigger clock's going away disarms the watchdogs.
    for node, values in last.items():
        assert int(values.get('trigger_timeouts', 0)) == 0, (node, values)

"""``trigger_clock``'s start-up line names the lockstep wait topics in lockstep mode only.

A realtime clock used to log ``lockstep on ['/tracker/head/command', '/psd/centroid',
'/fusion/odom']`` (the rig config sets the topics whatever the mode), as if it waited for them.
"""

import subprocess
import sys

import pytest

from trackerpose_ros.orchestrator import child_environment

pytestmark = pytest.mark.integration

TOPICS = ['/psd/centroid', '/fusion/odom']


def run_clock(*params: str) -> subprocess.CompletedProcess:
    argv = [sys.executable, '-m', 'trackerpose_ros.nodes.trigger_clock', '--ros-args',
            '-p', 'duration_s:=0.01', '-p', f'lockstep_wait_topics:={TOPICS}']
    for param in params:
        argv += ['-p', param]
    return subprocess.run(argv, env=child_environment(), capture_output=True, text=True,
                          timeout=60)


def start_line(log: str) -> str:
    return next(line for line in log.splitlines() if ' trigger at ' in line)


def test_realtime_start_line_does_not_name_the_lockstep_topics(ros_domain):
    run = run_clock('mode:=realtime')
    assert run.returncode == 0, run.stdout + run.stderr
    line = start_line(run.stdout + run.stderr)
    assert line.endswith('realtime trigger at 1000 Hz, /clock at 100 Hz, duration 0.01 s'), line
    assert 'lockstep' not in line


def test_lockstep_start_line_names_the_topics_it_waits_for(ros_domain):
    # Nobody publishes them here: the clock gives up after its start timeout (exit 1).
    run = run_clock('mode:=lockstep', 'start_timeout_s:=0.1')
    line = start_line(run.stdout + run.stderr)
    assert line.endswith(f'lockstep trigger at 1000 Hz, /clock at 100 Hz, duration 0.01 s, '
                         f'lockstep on {TOPICS}'), line

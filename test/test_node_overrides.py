"""A parameter set by name that the node does not declare stops it at start-up (exit 2, the
name and the closest declared ones); what other nodes or wildcard sections set is left alone.
Each case runs ``fpga_centroid`` as its own process in a test domain."""

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from trackerpose_ros.testing.domain import DomainLease
from trackerpose_ros.testing.output import rest_of_output

pytestmark = pytest.mark.integration

NODE = [sys.executable, '-m', 'trackerpose_ros.nodes.fpga_centroid', '--ros-args']
STARTED = 'lock threshold'  # the node's start-up INFO line


def run(ros_args: list[str], timeout_s: float = 30.0,
        ignore_sigint: bool = False) -> tuple[int, str]:
    """Start the node (with SIGINT inherited as ignored if ``ignore_sigint``); stop it with
    SIGINT once it has started. ``(exit code, output)``."""
    lease = DomainLease(range(100, 201))
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
        ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignore_sigint \
            else None
        process = subprocess.Popen([*NODE, *ros_args], env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, preexec_fn=ignore)
        lines = []
        deadline = time.monotonic() + timeout_s
        try:
            for line in process.stdout:
                lines.append(line)
                if STARTED in line:
                    # Started; the override check runs right after: give it a moment to fail.
                    time.sleep(1.0)
                    if process.poll() is None:
                        process.send_signal(signal.SIGINT)
                    break
                if time.monotonic() > deadline:
                    break
            try:
                rest = rest_of_output(process, timeout_s=15)
            except subprocess.TimeoutExpired:
                pytest.fail(f'the node did not stop within 15 s of SIGINT:\n{"".join(lines)}')
            lines.append(rest)
            code = process.returncode
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    finally:
        lease.release()
    return code, ''.join(lines)


def params_file(tmp_path, content) -> str:
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(content))
    return str(path)


def test_a_misspelt_command_line_parameter_is_refused_with_the_right_name():
    code, output = run(['-p', 'lock_treshold:=0.1'])
    assert code == 2, output
    assert 'unknown parameter lock_treshold' in output and 'did you mean lock_threshold' in output


def test_a_misspelt_parameter_in_the_nodes_section_of_a_params_file_is_refused(tmp_path):
    path = params_file(tmp_path, {'/fpga_centroid': {'ros__parameters': {
        'lock_threshold': 0.1, 'effective_lenght': 0.02}}})
    code, output = run(['--params-file', path])
    assert code == 2, output
    assert 'unknown parameter effective_lenght' in output and 'effective_length' in output


def test_wildcard_sections_and_other_nodes_parameters_are_not_this_nodes_business(tmp_path):
    path = params_file(tmp_path, {
        '/**': {'ros__parameters': {'shared_by_other_nodes': 1}},
        'mirror_controller': {'ros__parameters': {'hold_time_s': 0.1}},
        'fpga_centroid': {'ros__parameters': {'lock_threshold': 0.1}}})
    code, output = run(['--params-file', path, '-p', 'mirror_controller:no_such:=1'])
    assert code == 0, output
    assert 'lock threshold 0.1' in output and 'unknown parameter' not in output


def test_a_node_started_with_sigint_ignored_still_stops_on_sigint():
    """A script's ``node &`` starts it with SIGINT ignored (no job control); like an rclpy node
    it must still stop on ``kill -INT``, and cleanly (exit 0)."""
    code, output = run([], ignore_sigint=True)
    assert code == 0, output

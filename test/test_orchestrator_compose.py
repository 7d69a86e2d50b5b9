"""``trackerpose rig --compose``: which nodes share a process, and the commands that start them
(planning only; the bench's smoke run and the rig tests start composed rigs)."""

import subprocess
import sys

import pytest

from trackerpose_ros import config as cfg
from trackerpose_ros.graph import NODE_NAMES
from trackerpose_ros.orchestrator import (
    COMPOSE_MODULE,
    compose_groups,
    compose_option,
    plan_rig,
)

CONFIG = cfg.load_rig_config(cfg.default_config_path())


def test_default_groups_put_the_control_loop_and_the_sensors_in_one_process_each(tmp_path):
    plan = plan_rig(CONFIG, tmp_path, compose=[])
    by_name = {launch.name: launch for launch in plan.launches}
    loop = [n for n in cfg.node_names(CONFIG)  # in config order
            if n in ('tracker_head', 'psd_adc_emulator', 'fpga_centroid', 'mirror_controller')]
    loop_launch = by_name['+'.join(loop)]
    assert loop_launch.nodes == tuple(loop)
    assert loop_launch.argv[:3 + len(loop)] == (sys.executable, '-m', COMPOSE_MODULE, *loop)
    assert '__node:=' not in ' '.join(loop_launch.argv)  # would rename every node of the process
    assert plan.names[-1] == 'trigger_clock'
    assert by_name['trigger_clock'].nodes == ('trigger_clock',)
    started = [n for launch in plan.launches for n in launch.nodes]
    assert sorted(started) == sorted(cfg.node_names(CONFIG))  # every node once


def test_named_groups_keep_config_order_and_leave_the_rest_alone(tmp_path):
    plan = plan_rig(CONFIG, tmp_path, compose=[['fpga_centroid', 'psd_adc_emulator']])
    names = plan.names
    assert 'psd_adc_emulator+fpga_centroid' in names
    assert 'tracker_head' in names and 'robot_motion' in names


@pytest.mark.parametrize('groups, message', [
    ([['trigger_clock', 'robot_motion']], 'cannot be composed'),
    ([['robot_motion'], ['robot_motion', 'tracker_head']], 'more than one group'),
    ([['no_such_node']], 'not a node started here'),
])
def test_bad_groups_are_refused_naming_the_node(groups, message):
    with pytest.raises(ValueError, match=message):
        compose_groups(groups, cfg.node_names(CONFIG), cfg.node_names(CONFIG))


def test_a_replaced_node_runs_its_own_command_outside_the_groups(tmp_path):
    plan = plan_rig(CONFIG, tmp_path, compose=[], commands={'fpga_centroid': 'my_centroid'})
    fpga = next(launch for launch in plan.launches if 'fpga_centroid' in launch.nodes)
    assert fpga.name == 'fpga_centroid' and fpga.argv[0] == 'my_centroid'


def test_the_command_line_option_gives_groups():
    assert compose_option(None) is None
    assert compose_option(['']) == []
    assert compose_option(['a,b', 'c']) == [['a', 'b'], ['c']]


def test_compose_refuses_a_name_that_is_not_a_node_in_one_line():
    result = subprocess.run([sys.executable, '-m', COMPOSE_MODULE, 'tracker_head', 'bogus'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr == (f'compose: bogus is not a node of the rig '
                             f'(nodes: {", ".join(NODE_NAMES)})\n')

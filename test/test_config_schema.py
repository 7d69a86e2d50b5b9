"""Every shipped config and scenario is valid, and the schema matches what the nodes declare."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from trackerpose_ros.config import ParameterError
from trackerpose_ros.schema import check_config, node_parameters, render_defaults

CONFIG = Path(__file__).resolve().parents[1] / 'config'
FILES = [CONFIG / 'rig.yaml', *sorted((CONFIG / 'scenarios').glob('*.yaml'))]


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_shipped_config_files_have_only_known_and_valid_parameters(path):
    check_config(yaml.safe_load(path.read_text()) or {})


def test_rendered_defaults_are_a_valid_params_file_that_rebuilds_the_defaults():
    config = yaml.safe_load(render_defaults())
    check_config(config)
    from trackerpose_ros.core.tracker_head import TrackerHeadParams
    assert node_parameters(config, 'tracker_head')[TrackerHeadParams] == TrackerHeadParams()


def test_unknown_and_bad_keys_are_named():
    with pytest.raises(ValueError, match='tracker_head: head.warp'):
        check_config({'tracker_head': {'ros__parameters': {'head': {'warp': 1}}}})
    with pytest.raises(ValueError, match='unknown shared parameter.*robot.colour'):
        check_config({'/**': {'ros__parameters': {'robot': {'colour': 'red'}}}})
    with pytest.raises(ValueError, match=r'unknown shared parameter\(s\): sed \(did you mean '
                                         r'seed\?\)'):
        check_config({'/**': {'ros__parameters': {'sed': 3}}})
    with pytest.raises(ValueError, match='psd_adc_emulator.psd.samples_per_trigger'):
        check_config({'psd_adc_emulator': {'ros__parameters': {'psd': {
            'samples_per_trigger': 0}}}})


def test_a_bad_shared_value_is_named_in_the_shared_section_it_was_written_in(tmp_path):
    shared = {'/**': {'ros__parameters': {'trigger_rate_hz': -5.0}}}
    message = '/**.trigger_rate_hz [Hz] = -5.0 is outside the allowed range [1, 20000]'
    for node in ('trigger_clock', 'tracker_head'):
        with pytest.raises(ParameterError, match=re.escape(message)) as error:
            node_parameters({**shared, node: {'ros__parameters': {}}}, node)
        assert (error.value.section, error.value.names) == ('/**', ('trigger_rate_hz',))
    with pytest.raises(ParameterError, match=re.escape(message)):
        check_config(shared)  # a scenario of the shared section alone
    own = {**shared, 'trigger_clock': {'ros__parameters': {'trigger_rate_hz': 0.5}}}
    with pytest.raises(ParameterError, match=re.escape('trigger_clock.trigger_rate_hz [Hz] = 0.5')):
        node_parameters(own, 'trigger_clock')
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--set',
                             'all.trigger_rate_hz=-5', '--dry-run', '--run-dir', str(tmp_path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().endswith(message)
    assert 'trigger_clock.' not in result.stderr


def test_node_values_override_shared_ones_as_rcl_does():
    from trackerpose_ros.core.clock import RigTiming
    config = {'/**': {'ros__parameters': {'seed': 1}},
              'tracker_head': {'ros__parameters': {'seed': 7}}}
    assert node_parameters(config, 'tracker_head')[RigTiming].seed == 7
    assert node_parameters(config, 'psd_adc_emulator')[RigTiming].seed == 1


DECLARED = """
import importlib, json, os, sys
import rclpy
rclpy.init(args=['x', '--ros-args', '-p', 'duration_s:=0.0'])
names = {}
for name in sys.argv[1:]:
    node = importlib.import_module(f'trackerpose_ros.nodes.{name}').main.factory()
    names[name] = sorted(node._parameters)
    node.close() if hasattr(node, 'close') else None
    node.destroy_node()
rclpy.shutdown()
print(json.dumps(names))
"""


def test_each_node_declares_exactly_the_parameters_the_schema_lists(tmp_path):
    import dataclasses
    import json
    import os
    import subprocess
    import sys

    from trackerpose_ros.schema import NODE_GROUPS, SHARED_GROUPS

    env = dict(os.environ, ROS_DOMAIN_ID=str(170 + os.getpid() % 30),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = subprocess.run([sys.executable, '-c', DECLARED, *NODE_GROUPS], env=env, check=True,
                         capture_output=True, text=True, timeout=120).stdout
    declared = json.loads(out.strip().splitlines()[-1])
    shared = {p + f.name for p, cls in SHARED_GROUPS for f in dataclasses.fields(cls)}
    for node, groups in NODE_GROUPS.items():
        own = {p + f.name for p, cls in groups for f in dataclasses.fields(cls)}
        names = set(declared[node]) - {'use_sim_time', 'start_type_description_service'}
        assert own <= names, (node, own - names)
        assert names - own <= shared, (node, names - own - shared)

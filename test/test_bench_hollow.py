"""The hollow graph (trackerpose_ros.bench.hollow): the rig's topics without its computation.

Its topology is checked against the real nodes' own publishers and subscriptions (a second
source: the node classes), its start plan against the rig config's rates and compose groups,
and a lockstep run of it over real processes against the stamp grid (nothing may be lost).
"""

import json
import subprocess
import sys

import pytest

from trackerpose_ros import config as cfg
from trackerpose_ros.bench import rigrun
from trackerpose_ros.bench.hollow import HOLLOW_NODES, hollow_rig, strip_node_remap
from trackerpose_ros.graph import node_spec
from trackerpose_ros.orchestrator import DEFAULT_COMPOSE_GROUPS

# Topics every rclpy node or our Diagnostics helper has: not part of a node's data flow.
INFRASTRUCTURE = {'/rosout', '/parameter_events', '/diagnostics'}

TOPOLOGY = """
import importlib, json, sys
import rclpy
from trackerpose_ros.bench.hollow import HollowNode
rclpy.init(args=['x', '--ros-args', '-p', 'duration_s:=0.0'])
out = {}
for name in sys.argv[1:]:
    for kind, make in (('real', importlib.import_module(f'trackerpose_ros.nodes.{name}')
                        .main.factory), ('hollow', lambda: HollowNode(name, {}))):
        node = make()
        out.setdefault(name, {})[kind] = {
            'publishers': sorted([p.topic_name, p.msg_type.__name__] for p in node.publishers),
            'subscriptions': sorted([s.topic_name, s.msg_type.__name__]
                                    for s in node.subscriptions)}
        node.close() if hasattr(node, 'close') else None
        node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
"""


def _data_flow(entries):
    return {tuple(e) for e in entries if e[0] not in INFRASTRUCTURE}


def test_each_hollow_node_has_exactly_the_topics_of_the_real_node(ros_domain):
    out = subprocess.run([sys.executable, '-c', TOPOLOGY, *HOLLOW_NODES], check=True,
                         capture_output=True, text=True, timeout=180).stdout
    topology = json.loads(out.strip().splitlines()[-1])
    for name, kinds in topology.items():
        for side in ('publishers', 'subscriptions'):
            assert _data_flow(kinds['hollow'][side]) == _data_flow(kinds['real'][side]), \
                (name, side)
        samples_trigger = ['/rig/trigger', 'TimeReference'] in kinds['real']['subscriptions']
        assert HOLLOW_NODES[name].samples_trigger == samples_trigger == \
            node_spec(name).samples_trigger, name


def test_the_plan_starts_every_node_once_in_the_rig_layouts_at_the_sensor_rates():
    config = cfg.load_rig_config(cfg.default_config_path())
    for layout in ('separate', 'composed'):
        plan = hollow_rig(config, layout)
        started = [n for argv in plan.replace.values()
                   for n in argv[3:] if not n.startswith('--')]
        assert sorted(started) == sorted(HOLLOW_NODES)
        assert set(plan.remote) == set(started) - set(plan.replace)
        if layout == 'composed':
            # One process per default compose group, led by the group's first node in config order.
            assert len(plan.replace) == len(DEFAULT_COMPOSE_GROUPS)
            assert plan.process_name('tracker_head') == \
                'tracker_head+psd_adc_emulator+mirror_controller+fpga_centroid'
            assert plan.process_name('trigger_clock') == 'trigger_clock'  # the real one
        else:
            assert not plan.remote and len(plan.replace) == len(HOLLOW_NODES)
        argv = next(iter(plan.replace.values()))
        # Default rates (config/rig.yaml, 1 kHz trigger): IMU 500 Hz, encoders 250 Hz, env 10 Hz.
        assert {'--every=/imu/data=2', '--every=/joint_states=4',
                '--every=/env/humidity=100'} <= set(argv)
        for name in HOLLOW_NODES:
            assert plan.config[name]['samples_trigger'] == node_spec(name).samples_trigger
    with pytest.raises(ValueError, match='layout'):
        hollow_rig(config, 'threads')


def test_the_node_remap_the_orchestrator_adds_is_dropped_and_nothing_else():
    args = ['--ros-args', '-r', '__node:=tracker_head', '--params-file', 'p.yaml',
            '-r', 'chatter:=other']
    assert strip_node_remap(args) == ['--ros-args', '--params-file', 'p.yaml',
                                      '-r', 'chatter:=other']


@pytest.mark.integration
def test_a_lockstep_hollow_graph_delivers_every_sample_on_the_stamp_grid(ros_domain, tmp_path):
    config = cfg.load_rig_config(cfg.default_config_path())
    graph = hollow_rig(config, 'composed')
    result = rigrun.run_rig(graph.config, tmp_path / 'run', clock='lockstep', duration_s=0.5,
                            replace=graph.replace, remote=graph.remote, exclude=graph.exclude)
    assert result.outcome == 'trigger_clock reached the end of its duration'
    assert result.triggers_received == 500
    counted = 500 - rigrun.SETTLE_TRIGGERS
    # Per topic, the grid of its rate over the counted triggers (ceil: trigger 0 is on it).
    decimation = {'/imu/data': 2, '/joint_states': 4}
    for topic, loss in result.topics.items():
        if loss.expected is None:
            assert loss.received > 0, topic  # /tracker/spherical, /tracker/point
            continue
        every = 100 if topic.startswith('/env/') else decimation.get(topic, 1)
        assert loss.lost == 0, topic
        assert loss.expected == -(-counted // every), topic

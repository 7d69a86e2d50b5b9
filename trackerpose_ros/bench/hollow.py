"""The rig's graph without its computation: what rclpy alone costs for this graph on this machine.

A hollow node has the name, subscriptions (topic, type, QoS) and publications of one rig node
and publishes what that node publishes, when it does (on the trigger, decimated to the sensor's
rate, or on the input that drives it), with messages of the rig's sizes refilled per sample, as
the real nodes refill theirs; it computes nothing. The bench runs the hollow graph in the rig's
process layouts next to the rig (``trackerpose bench --parts hollow``): the figures of the
middleware floor for this exact graph (messages, fan-out, deserialisation), against which the
rig's own cost reads as the difference. :data:`HOLLOW_NODES` is checked against the real nodes'
publishers and subscriptions by ``test/test_bench_hollow.py``.

``python -m trackerpose_ros.bench.hollow NAME [NAME ...] [--every TOPIC=N ...] --ros-args ...``
runs the named hollow nodes in one process on one EventsExecutor (a ``-r __node:=…`` remap the
orchestrator adds is dropped: every node keeps its own name).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node

from trackerpose_ros.bag.loadgen import sample, set_stamp, stamp_of
from trackerpose_ros.bag.msgtypes import message_class
from trackerpose_ros.bench.rigrun import rig_timing, topic_plan
from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.config import SHARED, deep_merge
from trackerpose_ros.core.clock import TriggerClock
from trackerpose_ros.core.distance_modes import DistanceModeParams
from trackerpose_ros.graph import TOPIC_TYPES, TRIGGER_CLOCK
from trackerpose_ros.nodes.encoder_publisher import JOINT_NAMES
from trackerpose_ros.nodes.environment_compensator import READINGS
from trackerpose_ros.nodes.qos import COMMAND_QOS, STATUS_QOS, STREAM_QOS, TRIGGER_QOS
from trackerpose_ros.nodes.runner import run_nodes
from trackerpose_ros.nodes.tracker_head import AXES, SPHERICAL, StatusMessage
from trackerpose_ros.orchestrator import compose_groups

TRIGGER = '/rig/trigger'
QOS = {'stream': STREAM_QOS, 'status': STATUS_QOS, 'command': COMMAND_QOS}
ENV_TOPICS = tuple(topic for _, topic, _, _ in READINGS)


@dataclass(frozen=True)
class Topic:
    name: str
    qos: str = 'stream'

    @property
    def msgtype(self) -> str:
        return TOPIC_TYPES[self.name]


@dataclass(frozen=True)
class HollowSpec:
    """One rig node's topics: ``inputs`` it subscribes (besides ``/rig/trigger``), what it
    publishes per trigger (``on_trigger``) and per message of an input (``on_input``)."""

    inputs: tuple[Topic, ...] = ()
    on_trigger: tuple[Topic, ...] = ()
    on_input: Mapping[str, tuple[Topic, ...]] = field(default_factory=dict)

    @property
    def samples_trigger(self) -> bool:
        return bool(self.on_trigger)


# From the nodes' create_publisher / create_subscription calls (trackerpose_ros/nodes/).
HOLLOW_NODES: dict[str, HollowSpec] = {
    'robot_motion': HollowSpec(on_trigger=(Topic('/rig/truth/odom'),)),
    'tracker_head': HollowSpec(
        inputs=(Topic('/tracker/head/command', 'command'), Topic('/psd/centroid')),
        on_trigger=(Topic('/rig/truth/head'), Topic('/tracker/head/joint_states')),
        on_input={'/psd/centroid': (Topic('/tracker/status'), Topic('/tracker/spherical'))}),
    'psd_adc_emulator': HollowSpec(
        inputs=(Topic('/rig/truth/head'),),
        on_input={'/rig/truth/head': (Topic('/psd/adc'),)}),
    'fpga_centroid': HollowSpec(
        inputs=(Topic('/psd/adc'),), on_input={'/psd/adc': (Topic('/psd/centroid'),)}),
    'mirror_controller': HollowSpec(
        inputs=(Topic('/psd/centroid'), Topic('/tracker/head/joint_states'),
                Topic('/tracker/spherical'), Topic('/fusion/odom')),
        on_input={'/psd/centroid': (Topic('/tracker/head/command'),)}),
    'imu_publisher': HollowSpec(on_trigger=(Topic('/imu/data'),)),
    'encoder_publisher': HollowSpec(on_trigger=(Topic('/joint_states'),)),
    'environment_sensors': HollowSpec(
        on_trigger=tuple(Topic(name, 'status') for name in ENV_TOPICS)),
    'environment_compensator': HollowSpec(
        inputs=(Topic('/tracker/spherical'), Topic('/tracker/status'),
                *(Topic(name, 'status') for name in ENV_TOPICS)),
        on_input={'/tracker/spherical': (Topic('/tracker/point'),
                                         Topic('/tracker/point_cov'))}),
    'ekf_fusion': HollowSpec(
        inputs=(Topic('/tracker/point'), Topic('/tracker/status'), Topic('/imu/data'),
                Topic('/joint_states')),
        on_trigger=(Topic('/fusion/odom'),)),
}
# The joints of each JointState topic, as the nodes name them (CONTRACT.md); the others: AXES.
JOINTS = {'/tracker/spherical': SPHERICAL, '/joint_states': JOINT_NAMES}


def rig_sized(topic: Topic):
    """A message of ``topic``'s type with the rig's sizes (the 4 × 16 ADC block, the nodes'
    joint names, tracker_head's own status message)."""
    if topic.msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
        return StatusMessage(DistanceModeParams().mode).msg
    msg = sample(topic.msgtype)
    if topic.msgtype == 'sensor_msgs/msg/JointState':
        names = JOINTS.get(topic.name, AXES)
        msg.name, msg.position = list(names), [0.0] * len(names)
        if topic.name == '/joint_states':
            msg.velocity = [0.0] * len(names)  # the encoders' differenced rate
    return msg


class HollowNode(Node):
    """A rig node's topics and publishing pattern, without its computation.

    Parameters
    ----------
    name : str
        The rig node's name (a key of :data:`HOLLOW_NODES`).
    every : mapping
        Topic → decimation: publish an ``on_trigger`` topic on every N-th trigger (default 1).
    """

    def __init__(self, name: str, every: Mapping[str, int]) -> None:
        # The rig's params file gives it the real node's parameters: a stand-in takes them
        # (declared as given, so none counts as unknown) and uses none.
        super().__init__(name, automatically_declare_parameters_from_overrides=True)
        spec = HOLLOW_NODES[name]
        self._on_trigger = [self._stream(t, every.get(t.name, 1)) for t in spec.on_trigger]
        for topic in spec.inputs:
            streams = [self._stream(t, 1) for t in spec.on_input.get(topic.name, ())]
            self.create_subscription(message_class(topic.msgtype), topic.name,
                                     self._forward(streams), QOS[topic.qos])
        if spec.on_trigger:
            # Raw, as the nodes' TriggerInput: only the stamp is read.
            self.create_subscription(message_class('sensor_msgs/msg/TimeReference'), TRIGGER,
                                     self._on_raw_trigger, TRIGGER_QOS, raw=True)
        self._k = 0

    def _stream(self, topic: Topic, every: int) -> tuple:
        publisher = self.create_publisher(message_class(topic.msgtype), topic.name,
                                          QOS[topic.qos])
        return publisher, rig_sized(topic), every

    def _on_raw_trigger(self, raw: bytes) -> None:
        t_ns = header_stamp_ns(raw)
        for publisher, msg, every in self._on_trigger:
            if self._k % every == 0:
                set_stamp(msg, t_ns)
                publisher.publish(msg)
        self._k += 1

    @staticmethod
    def _forward(streams: list[tuple]) -> Callable:
        def callback(received) -> None:
            t_ns = stamp_of(received)
            for publisher, msg, _ in streams:
                set_stamp(msg, t_ns)
                publisher.publish(msg)
        return callback


@dataclass(frozen=True)
class HollowRig:
    """How ``trackerpose rig`` starts the hollow graph of a config (:func:`hollow_rig`)."""

    config: dict
    replace: dict[str, list[str]]
    remote: tuple[str, ...]
    exclude: tuple[str, ...]

    def process_name(self, leader: str) -> str:
        """The process started as ``leader``'s replacement, named like a composed rig process
        (``a+b+c``: every node it runs)."""
        argv = self.replace.get(leader)
        if argv is None:
            return leader
        return '+'.join(a for a in argv[3:] if not a.startswith('--'))


def hollow_rig(config: Mapping[str, Any], layout: str) -> HollowRig:
    """The hollow graph of ``config``'s nodes in ``layout`` (``separate``: a process per node;
    ``composed``: the groups of ``trackerpose rig --compose``), with the real trigger clock.

    Each process is started as the replacement of its first node; the other nodes of a group
    are ``remote`` to the orchestrator (waited for in the graph, counted in the lockstep
    wiring). Nodes without a hollow form (recorder, player) are excluded.
    """
    if layout not in ('separate', 'composed'):
        raise ValueError(f'layout must be separate or composed, got {layout!r}')
    names = [n for n in config if n in HOLLOW_NODES]
    exclude = tuple(n for n in config if n not in HOLLOW_NODES and n not in (SHARED,
                                                                            TRIGGER_CLOCK))
    # The sensors' decimations, from the rates the bench's listener checks the grid with.
    clock = TriggerClock(rig_timing(config))
    decimations = {topic: clock.decimation(rate_hz)
                   for topic, rate_hz in topic_plan(config, names).items() if rate_hz is not None}
    every = [f'--every={topic}={n}' for topic, n in decimations.items() if n > 1]
    groups = compose_groups([] if layout == 'composed' else None, names, names)
    groups += [[n] for n in names if not any(n in g for g in groups)]
    merged = deep_merge(config, {n: {'samples_trigger': HOLLOW_NODES[n].samples_trigger}
                                 for n in names})
    replace = {g[0]: [sys.executable, '-m', __name__, *g, *every] for g in groups}
    remote = tuple(n for g in groups for n in g[1:])
    return HollowRig(merged, replace, remote, exclude)


def _decimation(text: str) -> tuple[str, int]:
    topic, _, n = text.partition('=')
    if not topic.startswith('/') or not n.isdigit() or int(n) < 1:
        raise argparse.ArgumentTypeError(f'expected TOPIC=N with N >= 1, got {text!r}')
    return topic, int(n)


def strip_node_remap(ros_args: list[str]) -> list[str]:
    """``ros_args`` without ``-r __node:=…`` (it would rename every node of the process)."""
    out: list[str] = []
    skip = False
    for i, arg in enumerate(ros_args):
        if skip:
            skip = False
            continue
        if arg in ('-r', '--remap') and i + 1 < len(ros_args) \
                and ros_args[i + 1].startswith('__node:='):
            skip = True
            continue
        out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('names', nargs='+', choices=sorted(HOLLOW_NODES), metavar='NAME')
    parser.add_argument('--every', type=_decimation, action='append', default=[],
                        metavar='TOPIC=N', help='publish TOPIC on every N-th trigger')
    args = parser.parse_args(argv[:split])
    every = dict(args.every)
    factories = [(name, lambda n=name: HollowNode(n, every)) for name in args.names]
    return run_nodes(factories, [sys.argv[0], *strip_node_remap(argv[split:])])


if __name__ == '__main__':
    sys.exit(main())

"""The orchestrator (``trackerpose rig``): every node of the rig as its own process.

Life of a run:

1. :func:`plan_rig` turns a rig config into a :class:`RigPlan`: the nodes to start here (each
   section of the config, filtered by ``nodes``/``exclude``, minus ``remote`` ones that run on
   another host), their command lines, their restart policies, and the merged params file in the
   run directory. It wires the trigger clock: ``mode``, ``duration_s``, ``lockstep_wait_topics``
   (the ``lockstep_output`` of every participating node, unless set explicitly) and
   ``wait_for_subscribers`` (the participating nodes with ``samples_trigger`` plus the
   orchestrator's own ``/rig/trigger`` subscriptions).
2. :class:`Rig` starts every node except ``trigger_clock``, each in its own process group, waits
   until all of them (and the remote ones) are in the ROS graph and every trigger-sampling node is
   subscribed to ``/rig/trigger``, then starts ``trigger_clock`` (which itself waits for its
   ``wait_for_subscribers`` before trigger 0).
3. :meth:`Rig.poll` watches the processes: ``trigger_clock`` exiting 0 ends the run; any other
   exit is a failure, unless the node's restart policy restarts it.
4. :meth:`Rig.stop` sends SIGINT to every process group, SIGKILL after ``stop_timeout_s``. Children
   also get ``PR_SET_PDEATHSIG = SIGKILL``, so even a killed orchestrator leaves no orphans.

Children inherit the caller's environment; ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to
``LOCALHOST`` when unset (the rig must not put motor commands on a lab network by accident), and
without a Fast DDS profile file of the user's, the rig's (``middleware.DDS_PROFILE``: faster
discovery, and reliable writers that hear of lost samples within 0.1 s) is used; the
orchestrator sets both in its own environment too.
Every line a child prints is echoed as ``[node] line`` and written to ``RUN_DIR/logs/NODE.log``.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import ctypes
import importlib
import importlib.util
import os
import selectors
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from trackerpose_ros import config as cfg
from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.cli import bounded
from trackerpose_ros.core.params import from_mapping, param, validate
from trackerpose_ros.graph import NODE_NAMES, TRIGGER_CLOCK
from trackerpose_ros.middleware import use_rig_defaults
from trackerpose_ros.rig_health import EXIT_LOCKSTEP_TIMEOUTS, HealthListener
from trackerpose_ros.text_table import text_table
from trackerpose_ros.wiring import (
    node_role,
    set_param,
    wire_calibration,
    wire_tracker_model,
    wire_trigger_clock,
)

BAG_RECORDER = 'bag_recorder'
TRIGGER_TOPIC = '/rig/trigger'
# The reason of a run that ended as planned: the trigger clock exited after its duration.
CLOCK_ENDED = 'trigger_clock reached the end of its duration'
DISCOVERY_RANGES = ('localhost', 'subnet', 'off', 'system_default')
_PR_SET_PDEATHSIG = 1


class RigError(RuntimeError):
    """The rig could not start or a node failed; the message names the node."""


@dataclass(frozen=True)
class RestartPolicy:
    """Per-node restart policy (orchestrator keys of a section; ``/**`` gives the defaults)."""

    restart: str = param('never', 'restart the node when it exits with an error',
                         choices=('never', 'on-failure'))
    restart_limit: int = param(3, 'restarts allowed per node and run', low=0, high=1000)
    restart_backoff_s: float = param(1.0, 'delay before the first restart, doubled after each',
                                     's', low=0.0, high=600.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class NodeLaunch:
    """One process of the rig: its node name, command line and restart policy.

    A composed process (``--compose``) runs the nodes ``members``; its ``name`` joins them
    with ``+``.
    """

    name: str
    argv: tuple[str, ...]
    restart: RestartPolicy
    members: tuple[str, ...] = ()

    @property
    def nodes(self) -> tuple[str, ...]:
        """The rig nodes this process runs."""
        return self.members or (self.name,)


@dataclass(frozen=True)
class RigPlan:
    """Everything needed to start a rig; :func:`plan_rig` builds it."""

    config: dict[str, Any]
    launches: tuple[NodeLaunch, ...]
    remote: tuple[str, ...]
    run_dir: Path
    params_file: Path

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(launch.name for launch in self.launches)


@dataclass(frozen=True)
class RigExit:
    """How a run ended: the exit code for the shell and why."""

    code: int
    reason: str


# ---------------------------------------------------------------------------------------------
# Planning: config -> RigPlan (no processes, no ROS)


def _names(option: str, values: Iterable[str] | None, config: Mapping[str, Any]) -> list[str]:
    names = list(values or ())
    unknown = [n for n in names if n not in config or n == cfg.SHARED]
    if unknown:
        raise ValueError(f'{option}: {", ".join(unknown)} not in the rig config; nodes: '
                         f'{", ".join(cfg.node_names(config))}')
    return names


def apply_run_options(config: Mapping[str, Any], *, clock: str | None = None,
                      duration_s: float | None = None,
                      record_dir: str | Path | None = None,
                      pace: float | None = None) -> dict[str, Any]:
    """``--clock``, ``--duration``, ``--record`` and ``--pace`` as config changes."""
    out = cfg.deep_merge({}, config)
    if clock is not None or duration_s is not None or pace is not None:
        if TRIGGER_CLOCK not in out:
            raise ValueError('--clock/--duration/--pace need a trigger_clock section in the rig '
                             'config')
        if clock is not None:
            if clock not in ('realtime', 'lockstep'):
                raise ValueError(f'--clock {clock!r}: expected realtime or lockstep')
            out = set_param(out, TRIGGER_CLOCK, 'mode', clock)
        if duration_s is not None:
            if not duration_s > 0:
                raise ValueError(f'--duration {duration_s!r}: must be a positive number of seconds')
            out = set_param(out, TRIGGER_CLOCK, 'duration_s', float(duration_s))
        if pace is not None:
            if out[TRIGGER_CLOCK].get(cfg.PARAMS, {}).get('mode', 'realtime') != 'lockstep':
                raise ValueError('--pace paces lockstep: it needs --clock lockstep (realtime is '
                                 'paced by trigger_clock.real_time_factor)')
            if not pace > 0:
                raise ValueError(f'--pace {pace!r}: must be a positive real-time factor')
            out = set_param(out, TRIGGER_CLOCK, 'lockstep_max_real_time_factor', float(pace))
    if record_dir is not None:
        out = cfg.deep_merge(out, {BAG_RECORDER: {cfg.PARAMS: {
            'output': str(Path(record_dir).resolve()), 'all_topics': True}}})
    return out


def select_nodes(config: Mapping[str, Any], nodes: Iterable[str] | None = None,
                 exclude: Iterable[str] = (), remote: Iterable[str] = ()) -> list[str]:
    """The nodes to start here, in config order with ``trigger_clock`` last."""
    chosen = _names('--nodes', nodes, config) or cfg.node_names(config)
    dropped = set(_names('--exclude', exclude, config)) | set(_names('--remote', remote, config))
    local = [n for n in cfg.node_names(config) if n in chosen and n not in dropped]
    return sorted(local, key=lambda n: n == TRIGGER_CLOCK)


def node_command(name: str) -> list[str]:
    """The default command of a rig node: its module under ``trackerpose_ros.nodes``."""
    module = f'trackerpose_ros.nodes.{name}'
    if name not in NODE_NAMES or importlib.util.find_spec(module) is None:
        raise ValueError(f'node {name!r} has no executable (no module {module}); give it a '
                         f'command (--replace {name}=COMMAND or "command:" in its section)')
    return [sys.executable, '-m', module]


def _argv(command: str | Sequence[str]) -> list[str]:
    argv = shlex.split(command) if isinstance(command, str) else [str(a) for a in command]
    if not argv:
        raise ValueError('a node command must not be empty')
    return argv


def _restart_policy(config: Mapping[str, Any], name: str) -> RestartPolicy:
    keys = ('restart', 'restart_limit', 'restart_backoff_s')
    shared = {k: v for k, v in config.get(cfg.SHARED, {}).items() if k in keys}
    own = {k: v for k, v in config[name].items() if k in keys}
    policy = from_mapping(RestartPolicy, {**shared, **own}, context=f'section {name}')
    if name == TRIGGER_CLOCK and policy.restart != 'never':
        raise ValueError('section trigger_clock: restart must be never (a restarted clock '
                         'would start rig time again from trigger 0)')
    return policy


# Composition (``trackerpose rig --compose``): nodes of a group share one process and one
# EventsExecutor, so their messages skip the inter-process hop (NOTES.md: ~3x lower median
# latency). Default groups, chosen by ``trackerpose bench`` (README, performance table): the
# control loop, the other sensors, and the estimators, one process each (the estimators with the
# sensors lagged: one process gets one core at most, and a fair share of a loaded machine); the
# trigger clock stays alone (its pacing thread would share the GIL with the loop).
COMPOSE_MODULE = 'trackerpose_ros.nodes.compose'
DEFAULT_COMPOSE_GROUPS: tuple[tuple[str, ...], ...] = (
    ('tracker_head', 'psd_adc_emulator', 'fpga_centroid', 'mirror_controller'),
    ('robot_motion', 'imu_publisher', 'encoder_publisher', 'environment_sensors'),
    ('environment_compensator', 'ekf_fusion'),
)
NOT_COMPOSABLE = (TRIGGER_CLOCK, BAG_RECORDER, 'bag_player')


def compose_groups(groups: Sequence[Sequence[str]] | None, local: Sequence[str],
                   own_executable: Iterable[str]) -> list[list[str]]:
    """The groups of nodes to run composed, each in config order.

    ``groups=None`` composes nothing; an empty sequence means :data:`DEFAULT_COMPOSE_GROUPS`
    restricted to the ``local`` nodes that run their own executable (``own_executable``).
    Named groups must hold only such nodes, each in one group.
    """
    if groups is None:
        return []
    own = set(own_executable) - set(NOT_COMPOSABLE)
    if not groups:
        chosen = [[n for n in local if n in group and n in own] for group in DEFAULT_COMPOSE_GROUPS]
        return [g for g in chosen if g]
    seen: set[str] = set()
    out = []
    for group in groups:
        for name in group:
            if name not in local:
                raise ValueError(f'--compose: {name} is not a node started here')
            if name not in own:
                raise ValueError(f'--compose: {name} cannot be composed (its own command, or '
                                 f'one of {", ".join(NOT_COMPOSABLE)})')
            if name in seen:
                raise ValueError(f'--compose: {name} is in more than one group')
            seen.add(name)
        out.append([n for n in local if n in group])
    return [g for g in out if g]


def plan_rig(config: Mapping[str, Any], run_dir: str | Path, *,
             nodes: Iterable[str] | None = None, exclude: Iterable[str] = (),
             remote: Iterable[str] = (),
             commands: Mapping[str, str | Sequence[str]] | None = None,
             clock: str | None = None, duration_s: float | None = None,
             record_dir: str | Path | None = None,
             extra_trigger_subscribers: int = 0,
             compose: Sequence[Sequence[str]] | None = None,
             pace: float | None = None) -> RigPlan:
    """Resolve the nodes, their commands and the params file; write ``RUN_DIR/params.yaml``.

    Parameters
    ----------
    config : mapping
        A rig config (:func:`trackerpose_ros.config.load_rig_config` and friends).
    run_dir : path
        Directory for ``params.yaml`` and ``logs/``; created if missing.
    nodes, exclude : names, optional
        Start only ``nodes`` / all but ``exclude`` (the rig is then that subset).
    remote : names
        Nodes of the rig that run on another host: not started here, but waited for in the ROS
        graph and counted in the trigger clock's lockstep wiring.
    commands : mapping, optional
        Node name to a command (argv list or shell-like string) replacing its executable. The
        orchestrator appends ``--ros-args -r __node:=NAME --params-file FILE``. The parameters
        of the shared section and of the nodes run with their own executable are checked
        against :mod:`trackerpose_ros.schema` first (``ValueError`` naming the parameter).
    clock, duration_s, record_dir, pace
        ``--clock``, ``--duration``, ``--record``, ``--pace`` (see :func:`apply_run_options`).
    extra_trigger_subscribers : int
        ``/rig/trigger`` subscriptions of the caller's own process, added to the trigger clock's
        ``wait_for_subscribers``.
    compose : groups of names, optional
        Run each group in one process (:func:`compose_groups`; ``[]``: the default groups).
    """
    config = apply_run_options(config, clock=clock, duration_s=duration_s,
                               record_dir=record_dir, pace=pace)
    commands = dict(commands or {})
    _names('--replace', sorted(commands), config)
    for name, command in commands.items():
        # As a "command:" in its section: the wiring then leaves the replaced node's
        # parameters alone (they are the user's, not checked against our node's).
        config = cfg.deep_merge(config, {name: {'command': command}})
    config = wire_calibration(wire_tracker_model(config))
    if record_dir is not None and nodes is not None:
        nodes = [*nodes, BAG_RECORDER]
    local = select_nodes(config, nodes, exclude, remote)
    remote = _names('--remote', remote, config)
    for name in local:
        section = config.get(name) or {}
        if (name in commands or section.get('command')) and 'samples_trigger' not in section:
            # A replacement is the user's node: it is not assumed to sample /rig/trigger (its
            # section can say samples_trigger: true); it keeps the contract's lockstep output.
            config = cfg.deep_merge(config, {name: {'samples_trigger': False}})
    # The recorder subscribes to every topic, /rig/trigger included: wait for it too.
    config = wire_trigger_clock(config, [*local, *remote],
                                extra_trigger_subscribers + int(record_dir is not None))
    idle = sorted(set(commands) - set(local))
    if idle:
        # --exclude, --remote or --nodes leave them out: the replacement would silently not run.
        raise ValueError(f'--replace {", ".join(idle)}: not started here (left out by '
                         '--nodes, --exclude or --remote); drop one of the options')
    shared_keys = sorted({'command', 'samples_trigger', 'lockstep_output'}
                         & set(config.get(cfg.SHARED, {})))
    if shared_keys:
        raise ValueError(f'section /**: {", ".join(shared_keys)} may only be set per node')
    # schema imports every block: only when planning.
    from trackerpose_ros.schema import check_calibration_file, check_config

    own_sections = {n: s for n, s in config.items()
                    if n in local and n not in commands and 'command' not in s}
    own_config = {n: s for n, s in config.items() if n == cfg.SHARED or n in own_sections}
    check_config(own_config)
    _check_record_dir(record_dir)
    check_calibration_file(own_config)
    run_dir = Path(run_dir).resolve()
    params_file = cfg.write_params_file(config, run_dir / 'params.yaml')
    own = [n for n in local if n not in commands and config[n].get('command') is None]
    groups = {group[0]: group for group in compose_groups(compose, local, own)}
    grouped = {n for group in groups.values() for n in group}
    launches = []
    for name in local:
        if name in groups:
            group = groups[name]
            argv = [sys.executable, '-m', COMPOSE_MODULE, *group,
                    '--ros-args', '--params-file', str(params_file)]
            launches.append(NodeLaunch('+'.join(group), tuple(argv),
                                       _restart_policy(config, name), tuple(group)))
            continue
        if name in grouped:
            continue
        command = commands.get(name, config[name].get('command'))
        argv = _argv(command) if command is not None else node_command(name)
        argv += ['--ros-args', '-r', f'__node:={name}', '--params-file', str(params_file)]
        launches.append(NodeLaunch(name, tuple(argv), _restart_policy(config, name)))
    return RigPlan(config, tuple(launches), tuple(remote), run_dir, params_file)


def _check_record_dir(record_dir: str | Path | None) -> None:
    """What the recorder would only find out after every node has started: a ``--record``
    folder that exists already (a bag folder must be new)."""
    if record_dir is not None and Path(record_dir).exists():
        raise ValueError(f'--record {record_dir}: already exists; a bag folder must be new')


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of every node: the caller's, with the rig's defaults where unset
    (localhost discovery, the rig's Fast DDS profile)."""
    env = dict(os.environ if base is None else base)
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env['PYTHONUNBUFFERED'] = '1'
    use_rig_defaults(env)
    return env


# ---------------------------------------------------------------------------------------------
# ROS side: one rclpy node with an EventsExecutor in a background thread


class RosSession:
    """A private rclpy context, node and ``EventsExecutor`` spun in a daemon thread.

    Every rclpy call on the node goes through :meth:`call`, which runs it on the executor's thread
    (NOTES.md: ``EventsExecutor.spin()`` does not dispatch callbacks here; a ``spin_once`` loop
    does). The context does not install signal handlers and ignores ``sys.argv``.

    Parameters
    ----------
    name : str
        Node name prefix; the process id is appended.
    use_sim_time : bool
        Let ``node.get_clock()`` follow ``/clock`` (rig time).
    """

    _count = 0

    def __init__(self, name: str = 'trackerpose_rig', use_sim_time: bool = False) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        RosSession._count += 1
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            f'{name}_{os.getpid()}_{RosSession._count}', context=self.context,
            use_global_arguments=False, enable_rosout=False, start_parameter_services=False,
            parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running:
            try:
                self.executor.spin_once(timeout_sec=0.5)
            except Exception:  # a callback's bug must not stop every later call on the session
                traceback.print_exc(file=sys.stderr)

    def call(self, fn: Callable[..., Any], *args: Any, timeout_s: float = 10.0) -> Any:
        """Run ``fn(*args)`` on the executor thread and return its result."""
        if threading.current_thread() is self._thread:
            return fn(*args)
        future: Future = Future()

        def task() -> None:
            try:
                future.set_result(fn(*args))
            except BaseException as exc:  # handed over to the calling thread
                future.set_exception(exc)

        self.executor.create_task(task)
        self.executor.wake()
        return future.result(timeout=timeout_s)

    def close(self) -> None:
        """Stop the thread, destroy the node, shut the context down."""
        if not self._running:
            return
        self._running = False
        self.executor.wake()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def message_class(type_name: str) -> type:
    """The Python class of a ``'pkg/msg/Type'`` name."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _stamp_reader(msg_type: type) -> Callable[[bytes], float] | None:
    """For types whose first field is a Header or a Time: stamp [s] of a raw CDR message."""
    first = next(iter(msg_type.get_fields_and_field_types().values()), None)
    if first not in ('std_msgs/Header', 'builtin_interfaces/Time'):
        return None

    def stamp(raw: bytes) -> float:
        return header_stamp_ns(raw) * 1e-9

    return stamp


@dataclass
class TopicStats:
    """What one topic carried: counts, and first/last raw message for the stamps."""

    topic: str
    type_name: str
    stamp: Callable[[bytes], float] | None
    count: int = 0
    first: bytes | None = None
    last: bytes | None = None

    def on_message(self, raw: bytes) -> None:
        if self.first is None:
            self.first = raw
        self.last = raw
        self.count += 1

    def span_s(self) -> tuple[float, float] | None:
        if self.stamp is None or self.first is None:
            return None
        return self.stamp(self.first), self.stamp(self.last)

    def rate_hz(self) -> float | None:
        span = self.span_s()
        if span is None or self.count < 2 or span[1] <= span[0]:
            return None
        return (self.count - 1) / (span[1] - span[0])


def unmatched_subscriptions(node: Any, subscriptions: Iterable[Any], listener: str) -> list[str]:
    """The ``subscriptions`` of ``node`` that have not yet matched every publisher of their topic
    in the graph that they can match (a reliable reader matches no best-effort writer).

    Call on the node's executor thread. A subscription matched late misses what was published
    before: a rig started before an outside listener has matched (the trigger clock waits only
    for its own subscribers) loses the listener the first samples, and a short lockstep run
    can be over by then. ``listener`` names who waits, in the returned descriptions.
    """
    from rclpy.qos import ReliabilityPolicy

    waiting = []
    for subscription in subscriptions:
        topic = subscription.topic_name
        reliable = subscription.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        published = sum(not reliable or info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                        for info in node.get_publishers_info_by_topic(topic))
        matched = subscription.get_publisher_count()
        if matched < published:
            waiting.append(f'{topic} ({matched} of {published} publishers matched by the '
                           f'{listener})')
    return waiting


class TopicCounter:
    """Counts the messages of every topic in the graph with raw subscriptions (no deserialising).

    ``/rig/trigger`` and ``/clock`` are subscribed at once (they appear only when the trigger clock
    starts); other topics as they appear in the graph, checked once per ``discovery_period_s``.
    Subscriptions are best effort, so they match any publisher and never slow one down.
    """

    KNOWN = {TRIGGER_TOPIC: 'sensor_msgs/msg/TimeReference', '/clock': 'rosgraph_msgs/msg/Clock'}
    IGNORED = ('/rosout', '/parameter_events')

    def __init__(self, session: RosSession, discovery_period_s: float = 1.0) -> None:
        self.session = session
        self.stats: dict[str, TopicStats] = {}
        self._period_s = discovery_period_s
        self._timer = None
        self._subscriptions: list[Any] = []

    def start(self) -> None:
        self.session.call(self._start)

    def _start(self) -> None:
        for topic, type_name in self.KNOWN.items():
            self._subscribe(topic, type_name)
        self._timer = self.session.node.create_timer(self._period_s, self._discover)

    def _subscribe(self, topic: str, type_name: str) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        try:
            msg_type = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            self.stats[topic] = TopicStats(topic, f'{type_name} (not importable)', None)
            return
        stats = TopicStats(topic, type_name, _stamp_reader(msg_type))
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._subscriptions.append(self.session.node.create_subscription(
            msg_type, topic, stats.on_message, qos, raw=True))
        self.stats[topic] = stats

    def _discover(self) -> None:
        for topic, types in self.session.node.get_topic_names_and_types():
            if topic not in self.stats and topic not in self.IGNORED and types:
                self._subscribe(topic, types[0])

    def unmatched(self) -> list[str]:
        """Topics whose publishers in the graph this counter's subscription has not matched yet
        (call on the session thread). Discovers new topics first, so a rig that waits for an
        empty list counts every message of the nodes that are up from the first one."""
        self._discover()
        return unmatched_subscriptions(self.session.node, self._subscriptions, 'topic summary')

    def stop(self) -> None:
        """Stop counting: the subscriptions go, so a later rig in the same session is not heard
        here (nor counted by its trigger clock as a subscriber it waits for)."""
        self.session.call(self._unsubscribe)

    def _unsubscribe(self) -> None:
        if self._timer is not None:
            self.session.node.destroy_timer(self._timer)
            self._timer = None
        for subscription in self._subscriptions:
            self.session.node.destroy_subscription(subscription)
        self._subscriptions.clear()

    def table(self) -> str:
        """A text table: topic, type, count, rate over rig time, first and last stamp."""
        rows = [('topic', 'type', 'count', 'rate_hz', 'first_stamp_s', 'last_stamp_s')]
        for st in sorted(list(self.stats.values()), key=lambda s: s.topic):
            span, rate = st.span_s(), st.rate_hz()
            rows.append((st.topic, st.type_name, str(st.count),
                         '-' if rate is None else f'{rate:.1f}',
                         '-' if span is None else f'{span[0]:.6f}',
                         '-' if span is None else f'{span[1]:.6f}'))
        return text_table(rows)


# ---------------------------------------------------------------------------------------------
# Processes: spawning, log lines, stopping


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """``preexec_fn``: SIGKILL this child when the thread that started it dies."""
    libc = ctypes.CDLL(None, use_errno=True)

    def setup() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent_pid:
            os._exit(1)

    return setup


class LogPump:
    """One thread that reads every child's output, echoes ``[name] line`` and writes the logs."""

    def __init__(self, echo: TextIO | None, tail_lines: int = 200) -> None:
        self._echo = echo
        self._selector = selectors.DefaultSelector()
        self._wake_r, self._wake_w = os.pipe()
        self._selector.register(self._wake_r, selectors.EVENT_READ, None)
        self._lock = threading.Lock()
        self._pending: list[tuple[str, Any, Path, threading.Event]] = []
        self._open: dict[str, threading.Event] = {}
        self._tails: dict[str, deque[str]] = {}
        self._tail_lines = tail_lines
        self._running = True
        self._thread = threading.Thread(target=self._run, name='trackerpose-logs', daemon=True)
        self._thread.start()

    def add(self, name: str, pipe: Any, log_path: Path) -> None:
        """Start pumping ``pipe`` (a child's stdout) for node ``name``."""
        with self._lock:
            self._open[name] = threading.Event()
            self._pending.append((name, pipe, log_path, self._open[name]))
        os.write(self._wake_w, b'x')

    def say(self, name: str, line: str) -> None:
        """Echo and log a line of the orchestrator's own (``name`` is its log)."""
        with self._lock:
            self._tails.setdefault(name, deque(maxlen=self._tail_lines)).append(line)
            if self._echo is not None:
                self._echo.write(f'[{name}] {line}\n')
                self._echo.flush()

    def tail(self, name: str, lines: int = 20) -> list[str]:
        with self._lock:
            return list(self._tails.get(name, ()))[-lines:]

    def wait_closed(self, name: str, timeout_s: float) -> bool:
        """Wait until the child's output of ``name`` reached end of file."""
        event = self._open.get(name)
        return event is None or event.wait(timeout_s)

    def _emit(self, name: str, log: Any, lines: list[str]) -> None:
        log.write(''.join(f'{line}\n' for line in lines))
        log.flush()
        with self._lock:
            self._tails.setdefault(name, deque(maxlen=self._tail_lines)).extend(lines)
            if self._echo is not None:
                self._echo.write(''.join(f'[{name}] {line}\n' for line in lines))
                self._echo.flush()

    def _run(self) -> None:
        while self._running:
            for key, _ in self._selector.select():
                if key.data is None:
                    os.read(self._wake_r, 4096)
                    self._register_pending()
                    continue
                name, log, buffer, closed = key.data
                chunk = os.read(key.fd, 65536)
                if chunk:
                    buffer.extend(chunk)
                    *lines, rest = buffer.split(b'\n')
                    buffer[:] = rest
                    if lines:
                        self._emit(name, log, [b.decode(errors='replace') for b in lines])
                    continue
                if buffer:
                    self._emit(name, log, [buffer.decode(errors='replace')])
                self._selector.unregister(key.fd)
                os.close(key.fd)
                log.close()
                closed.set()

    def _register_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, []
        for name, pipe, log_path, closed in pending:
            fd = os.dup(pipe.fileno())
            pipe.close()
            log = log_path.open('a')
            self._selector.register(fd, selectors.EVENT_READ, (name, log, bytearray(), closed))

    def close(self) -> None:
        self._running = False
        os.write(self._wake_w, b'x')
        self._thread.join(timeout=2.0)
        for key in list(self._selector.get_map().values()):
            if key.data is not None:
                key.data[1].close()
                os.close(key.fd)
        self._selector.close()
        os.close(self._wake_r)
        os.close(self._wake_w)


@dataclass
class _Child:
    launch: NodeLaunch
    proc: subprocess.Popen | None = None
    restarts: int = 0
    restart_at: float | None = None
    pids: list[int] = field(default_factory=list)
    up: bool = False  # every node of it seen in the ROS graph (since its last spawn)


def describe_exit(code: int) -> str:
    """``'code 1'`` or ``'signal SIGKILL'`` for a ``Popen.returncode``."""
    if code < 0:
        try:
            return f'signal {signal.Signals(-code).name}'
        except ValueError:
            return f'signal {-code}'
    return f'code {code}'


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT/SIGTERM while stopping (main thread only), then deliver them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, _frame: caught.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


class Rig:
    """A running rig: its processes, its log pump and (optionally) its topic summary.

    Parameters
    ----------
    plan : RigPlan
        From :func:`plan_rig`.
    echo : text stream, optional
        Where ``[node] line`` output goes (``None``: only the log files).
    summary : bool
        Count every topic with a :class:`TopicCounter` (plan with ``extra_trigger_subscribers=1``).
    session : RosSession, optional
        The rclpy session to use; by default the rig makes (and closes) its own.
    listening : callable, optional
        Called on the session thread while the rig comes up; returns what an outside listener
        still waits for (e.g. topics whose publishers are not matched yet). The trigger clock
        starts once it returns nothing, so no listener misses the first samples.
    startup_timeout_s : float
        How long the nodes may take to appear in the ROS graph.
    stop_timeout_s : float
        Grace between SIGINT and SIGKILL when stopping.
    """

    def __init__(self, plan: RigPlan, *, echo: TextIO | None = None, summary: bool = False,
                 session: RosSession | None = None,
                 listening: Callable[[], list[str]] | None = None,
                 startup_timeout_s: float = 60.0, stop_timeout_s: float = 3.0) -> None:
        self.plan = plan
        self._listening = listening
        self.log_dir = plan.run_dir / 'logs'
        self._echo = echo
        self._want_summary = summary
        self._session = session
        self._own_session = session is None
        self._startup_timeout_s = startup_timeout_s
        self._stop_timeout_s = stop_timeout_s
        self._children = {launch.name: _Child(launch) for launch in plan.launches}
        self._lock = threading.RLock()
        self._pump: LogPump | None = None
        self.counter: TopicCounter | None = None
        self.health: HealthListener | None = None
        self.outcome: RigExit | None = None
        self._stopped = False
        self._started = False

    # -- public API

    @property
    def session(self) -> RosSession | None:
        return self._session

    def pids(self) -> dict[str, list[int]]:
        """Every pid started per node (restarts append)."""
        return {name: list(child.pids) for name, child in self._children.items()}

    def log_path(self, name: str) -> Path:
        return self.log_dir / f'{name}.log'

    def tail(self, name: str, lines: int = 20) -> list[str]:
        """The last lines a node printed."""
        return self._pump.tail(name, lines) if self._pump else []

    def start(self) -> None:
        """Start the nodes, wait until they are up, then start the trigger clock.

        Raises :class:`RigError` naming the node when one exits or does not appear in time; what
        was started is stopped again.
        """
        if self._started:
            raise RuntimeError('a Rig starts once')
        self._started = True
        self.log_dir.mkdir(parents=True, exist_ok=True)
        atexit.register(self.stop)
        try:
            use_rig_defaults()
            self._pump = LogPump(self._echo)
            self.say(f'run directory {self.plan.run_dir}; {network_summary()}')
            if self._session is None:
                self._session = RosSession()
            self.health = HealthListener(
                self._session, [n for launch in self.plan.launches for n in launch.nodes])
            self.health.start()
            if self._want_summary:
                self.counter = TopicCounter(self._session)
                self.counter.start()
            first = [n for n in self.plan.names if n != TRIGGER_CLOCK]
            for name in first:
                self._spawn(self._children[name])
            self._wait_up([*first, *self.plan.remote])
            if TRIGGER_CLOCK in self._children:
                self._spawn(self._children[TRIGGER_CLOCK])
            self.say('rig up: ' + ', '.join(self.plan.names)
                      + (f' (remote: {", ".join(self.plan.remote)})' if self.plan.remote else ''))
        except BaseException:
            self.stop()
            raise

    def poll(self) -> RigExit | None:
        """Reap exited nodes, restart per policy; the outcome once the run has ended."""
        with self._lock:
            if self.outcome is not None or self._stopped:
                return self.outcome
            now = time.monotonic()
            for child in self._children.values():
                if child.restart_at is not None and now >= child.restart_at:
                    child.restart_at = None
                    child.restarts += 1
                    self._spawn(child)
                if child.proc is None or child.proc.poll() is None:
                    continue
                outcome = self._exited(child)
                if outcome is not None:
                    self.outcome = outcome
                    self.say(outcome.reason)
                    break
            return self.outcome

    def wait(self, stop: threading.Event | None = None, timeout_s: float | None = None,
             period_s: float = 0.2) -> RigExit | None:
        """Poll until the run ends, ``stop`` is set or ``timeout_s`` passes (then ``None``)."""
        stop = stop or threading.Event()
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            outcome = self.poll()
            if outcome is not None:
                return outcome
            left = period_s if deadline is None else min(period_s, deadline - time.monotonic())
            if left <= 0 or stop.wait(left):
                return None

    def stop(self) -> None:
        """Stop every node: SIGINT to each group (the recorder's once the others have ended),
        SIGKILL after the grace period. Idempotent."""
        with self._lock, _signals_deferred():
            if self._stopped:
                return
            self._stopped = True
            atexit.unregister(self.stop)
            # The recorder last, so the bag gets what the nodes publish as they stop (their
            # final /diagnostics).
            recorders = [c for c in self._children.values() if c.launch.name == BAG_RECORDER]
            others = [c for c in self._children.values() if c not in recorders]
            for phase in (others, recorders):
                live = [c for c in phase if c.proc is not None and c.proc.poll() is None]
                for child in live:
                    # A node still starting (importing, not yet in the graph) would print a
                    # KeyboardInterrupt traceback for SIGINT; SIGTERM ends it quietly.
                    _killpg(child.proc.pid, signal.SIGINT if child.up else signal.SIGTERM)
                deadline = time.monotonic() + self._stop_timeout_s
                for child in live:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            for child in self._children.values():
                if child.proc is None:
                    continue
                if child.proc.poll() is None:
                    self.say(f'{child.launch.name} did not stop within '
                              f'{self._stop_timeout_s:g} s; killing it')
                _killpg(child.proc.pid, signal.SIGKILL)
                child.proc.wait()
            if self.health is not None:
                # After the nodes' final statuses (each waited for this reader's ack).
                self.health.stop()
            if self.counter is not None:
                self.counter.stop()
            if self._own_session and self._session is not None:
                self._session.close()
            if self._pump is not None:
                for name in self._children:
                    self._pump.wait_closed(name, 1.0)
                self._pump.close()

    def __enter__(self) -> Rig:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- internals

    def say(self, line: str) -> None:
        """Echo and log a line of the orchestrator's own, as ``[rig] line``."""
        if self._pump is not None:
            self._pump.say('rig', line)
        with (self.log_dir / 'rig.log').open('a') as log:
            log.write(line + '\n')

    def _spawn(self, child: _Child) -> None:
        name = child.launch.name
        if child.restarts:
            self.say(f'restarting {name} ({child.restarts}/{child.launch.restart.restart_limit})')
        child.up = False
        try:
            child.proc = subprocess.Popen(
                child.launch.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, env=child_environment(), start_new_session=True,
                preexec_fn=_die_with_parent(os.getpid()))
        except OSError as exc:  # no such file, not executable (a --replace command)
            hint = ' (chmod +x it, or give the interpreter: python FILE)' \
                if isinstance(exc, PermissionError) else ''
            raise RigError(f'node {name}: cannot start {shlex.join(child.launch.argv[:1])}: '
                           f'{exc.strerror}{hint}') from None
        child.pids.append(child.proc.pid)
        self._pump.add(name, child.proc.stdout, self.log_path(name))

    def _exited(self, child: _Child) -> RigExit | None:
        """Handle a reaped child; a :class:`RigExit` if that ends the run."""
        proc, name = child.proc, child.launch.name
        child.proc = None
        _killpg(proc.pid, signal.SIGKILL)  # whatever it left in its group
        self._pump.wait_closed(name, 1.0)
        code = proc.returncode
        if name == TRIGGER_CLOCK and code == 0:
            return RigExit(0, CLOCK_ENDED)
        policy = child.launch.restart
        if code != 0 and policy.restart == 'on-failure' and child.restarts < policy.restart_limit:
            delay_s = policy.restart_backoff_s * 2 ** child.restarts
            child.restart_at = time.monotonic() + delay_s
            self.say(f'node {name} exited with {describe_exit(code)}; restart in {delay_s:g} s')
            return None
        note = ' (restart limit reached)' if child.restarts else ''
        return RigExit(1, f'node {name} exited unexpectedly with {describe_exit(code)}{note}')

    def _graph(self) -> tuple[set[str], set[str]]:
        node = self._session.node
        names = {n for n, _ in node.get_node_names_and_namespaces()}
        subs = {i.node_name for i in node.get_subscriptions_info_by_topic(TRIGGER_TOPIC)}
        return names, subs

    def _wait_up(self, names: Sequence[str]) -> None:
        deadline = time.monotonic() + self._startup_timeout_s
        members = [m for n in names for m in (
            self._children[n].launch.nodes if n in self._children else (n,))]
        samplers = {n for n in members if node_role(self.plan.config, n)[0]}
        while True:
            for name in names:
                child = self._children.get(name)
                if child is not None and child.proc is not None and child.proc.poll() is not None:
                    self._pump.wait_closed(name, 1.0)
                    tail = '\n'.join(f'  [{name}] {line}' for line in self.tail(name))
                    raise RigError(f'node {name} exited during start-up with '
                                   f'{describe_exit(child.proc.returncode)}:\n{tail}')
            visible, subscribed = self._session.call(self._graph)
            for child in self._children.values():
                child.up = child.up or all(n in visible for n in child.launch.nodes)
            missing = [f'{n} (not in the ROS graph)' for n in members if n not in visible]
            missing += [f'{n} (not subscribed to {TRIGGER_TOPIC})' for n in sorted(samplers)
                        if n in visible and n not in subscribed]
            if not missing and self.counter is not None:
                missing = self._session.call(self.counter.unmatched)
            if not missing and self._listening is not None:
                missing = self._session.call(self._listening)
            if not missing:
                return
            if time.monotonic() > deadline:
                raise RigError(f'not up after {self._startup_timeout_s:g} s: '
                               f'{", ".join(missing)} (ROS_DOMAIN_ID='
                               f'{os.environ.get("ROS_DOMAIN_ID", "0")})')
            time.sleep(0.1)


def network_summary(env: Mapping[str, str] | None = None) -> str:
    """``ROS_DOMAIN_ID=… ROS_AUTOMATIC_DISCOVERY_RANGE=…`` as the nodes will see them."""
    env = child_environment(env)
    return (f'ROS_DOMAIN_ID={env.get("ROS_DOMAIN_ID", "0")} '
            f'ROS_AUTOMATIC_DISCOVERY_RANGE={env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}')


def _killpg(pgid: int, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signum)


# ---------------------------------------------------------------------------------------------
# Command line: trackerpose rig


def _split_names(text: str) -> list[str]:
    return [n.strip() for n in text.split(',') if n.strip()]


def replacement_option(text: str) -> tuple[str, str]:
    """``--replace NODE=COMMAND`` as ``(node, command)``."""
    name, sep, command = text.partition('=')
    if not sep or not name.strip() or not command.strip():
        raise argparse.ArgumentTypeError(f'{text!r}: expected NODE=COMMAND')
    return name.strip(), command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``trackerpose rig``."""
    parser.description = ('Start every node of the rig config as its own process, wait until '
                          'they are up, start the trigger clock, and stop everything when the '
                          'clock reaches its duration, a node fails, or on SIGINT/SIGTERM.')
    parser.add_argument('--config', type=Path, metavar='FILE',
                        help='rig config (default: config/rig.yaml)')
    parser.add_argument('--scenario', metavar='NAME',
                        help='merge config/scenarios/NAME.yaml (or a .yaml path) over it')
    parser.add_argument('--duration', type=float, metavar='S',
                        help="trigger_clock.duration_s, > 0 (default: the config's, where 0 runs "
                             'until SIGINT)')
    parser.add_argument('--clock', choices=('realtime', 'lockstep'), help='trigger_clock.mode')
    parser.add_argument('--pace', type=float, metavar='F',
                        help='with --clock lockstep: never faster than F rig seconds per wall '
                             'second (1 = real time; trigger_clock.lockstep_max_real_time_factor)')
    parser.add_argument('--seed', type=bounded(int, 0), metavar='N',
                        help='master seed of every random source (all.seed; default 42)')
    parser.add_argument('--set', nargs='+', action='extend', default=[], dest='sets',
                        metavar='NODE.PARAM=VALUE',
                        help='override a parameter (NODE "all" for every node; YAML value)')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--nodes', type=_split_names, metavar='A,B', help='start only these')
    group.add_argument('--exclude', type=_split_names, default=[], metavar='A,B',
                       help='start all but these')
    parser.add_argument('--remote', type=_split_names, default=[], metavar='A,B',
                        help='nodes of the rig running on another host: waited for, not started')
    parser.add_argument('--replace', type=replacement_option, action='append', default=[],
                        metavar='NODE=COMMAND', help='run COMMAND instead of the node executable')
    parser.add_argument('--compose', nargs='?', const='', action='append', metavar='A,B',
                        help='run nodes A,B in one process (repeat for more groups); alone: '
                             'the default groups (control loop; sensors; estimators)')
    parser.add_argument('--record', type=Path, metavar='DIR', help='record all topics to DIR')
    parser.add_argument('--run-dir', type=Path, metavar='DIR',
                        help='params file and logs (default: a fresh temporary directory, '
                             'removed after a run that ends normally)')
    parser.add_argument('--summary', action='store_true',
                        help='print per-topic counts, rates and stamps at the end')
    parser.add_argument('--domain-id', type=int, metavar='N', help='ROS_DOMAIN_ID of the rig')
    parser.add_argument('--discovery-range', choices=DISCOVERY_RANGES,
                        help='ROS_AUTOMATIC_DISCOVERY_RANGE (default: inherited, else localhost)')
    parser.add_argument('--startup-timeout', type=float, default=60.0, metavar='S',
                        help='how long nodes may take to appear in the ROS graph')
    parser.add_argument('--dry-run', action='store_true',
                        help='write the params file and print the commands; start nothing')


def build_config(config_path: Path | None, scenario: str | None,
                 sets: Sequence[str]) -> dict[str, Any]:
    """The rig config of the command line: file, then scenario, then ``--set`` items."""
    path = config_path or cfg.default_config_path()
    config = cfg.load_rig_config(path)
    if scenario:
        config = cfg.apply_scenario(config, scenario, path)
    return cfg.apply_set(config, sets)


def compose_option(values: Sequence[str] | None) -> list[list[str]] | None:
    """``--compose`` values as groups: ``None`` (not given), ``[]`` (default groups) or lists."""
    if values is None:
        return None
    if '' in values:
        return []
    return [_split_names(v) for v in values]


def _network_environment(args: argparse.Namespace) -> None:
    if args.domain_id is not None:
        if not 0 <= args.domain_id <= 232:
            raise ValueError(f'--domain-id {args.domain_id}: must be in 0..232')
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    if args.discovery_range is not None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = args.discovery_range.upper()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def _terminate(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


def _health_verdict(health: HealthListener | None, outcome: RigExit) -> RigExit:
    """Print the problems of the nodes' last statuses; a finished lockstep run whose trigger
    clock timed out becomes :data:`~trackerpose_ros.rig_health.EXIT_LOCKSTEP_TIMEOUTS`."""
    if health is None:
        return outcome
    problems = health.problems()
    if problems:
        print("trackerpose rig: problems in the nodes' last /diagnostics (as trackerpose report "
              'lists them):', file=sys.stderr)
        for line in problems:
            print(f'  {line}', file=sys.stderr)
    timeouts = health.lockstep_timeouts()
    if outcome.code == 0 and timeouts:
        print(f'trackerpose rig: error: lockstep timed out {timeouts} time(s): the trigger clock '
              'went on without every output, so this run is not reproducible (a node too slow '
              'or stalled; raise trigger_clock.lockstep_timeout_s if it is only slow)',
              file=sys.stderr)
        return RigExit(EXIT_LOCKSTEP_TIMEOUTS, 'lockstep timed out')
    return outcome


def run(args: argparse.Namespace) -> int:
    """``trackerpose rig``: 0 when the trigger clock reached its duration, 1 on a node failure,
    2 on a configuration error, 3 when a lockstep run finished but timed out waiting for
    outputs, 128 + signal number when stopped by SIGINT/SIGTERM."""
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix='trackerpose_rig_'))
    try:
        seed = [] if args.seed is None else [f'all.seed={args.seed}']
        sets = [*args.sets, *seed]
        config = build_config(args.config, args.scenario, sets)
        _network_environment(args)
        plan = plan_rig(config, run_dir, nodes=args.nodes, exclude=args.exclude,
                        remote=args.remote, commands=dict(args.replace), clock=args.clock,
                        duration_s=args.duration, record_dir=args.record,
                        extra_trigger_subscribers=int(args.summary),
                        compose=compose_option(args.compose), pace=args.pace)
    except (cfg.ParameterError, ValueError, FileNotFoundError) as exc:
        if args.run_dir is None:
            shutil.rmtree(run_dir, ignore_errors=True)  # ours, and nothing in it is of use
        where = cfg.locate(exc, args.config, args.scenario, sets) \
            if isinstance(exc, cfg.ParameterError) else exc
        print(f'trackerpose rig: error: {where}', file=sys.stderr)
        return 2
    if args.dry_run:
        print(f'params file: {plan.params_file}')
        print(f'network: {network_summary()}')
        for launch in plan.launches:
            print(f'{launch.name}: {shlex.join(launch.argv)}')
        return 0
    previous = signal.signal(signal.SIGTERM, _terminate)
    rig = Rig(plan, echo=sys.stdout, summary=args.summary,
              startup_timeout_s=args.startup_timeout)
    try:
        rig.start()
        if TRIGGER_CLOCK not in plan.names:
            rig.say('no trigger_clock here: running until SIGINT/SIGTERM or a node fails')
        outcome = rig.wait()
    except RigError as exc:
        outcome = RigExit(1, str(exc))
    except KeyboardInterrupt:
        outcome = RigExit(128 + signal.SIGINT, 'interrupted')
    except SystemExit as exc:
        outcome = RigExit(int(exc.code), 'terminated')
    finally:
        rig.stop()
        signal.signal(signal.SIGTERM, previous)
    if rig.counter is not None:
        print(rig.counter.table())
    outcome = _health_verdict(rig.health, outcome)
    if outcome.code == 1:
        print(f'trackerpose rig: error: {outcome.reason}', file=sys.stderr)
    if args.run_dir is None:
        if outcome.code == 0:
            shutil.rmtree(plan.run_dir, ignore_errors=True)
        else:
            print(f'trackerpose rig: params file and logs kept in {plan.run_dir}', file=sys.stderr)
    return outcome.code

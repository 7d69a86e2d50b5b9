"""The rig across two emulated hosts (``trackerpose bench --split``, ``test/test_two_hosts.py``).

:func:`run_hosts` runs one rig in network namespaces of a :class:`~trackerpose_ros.bench.netns
.HostPair`, each side started as on its own machine, with ``ip netns exec NS trackerpose rig``:

* single host (``host_b`` empty): the whole rig in namespace A, ``--discovery-range localhost``;
* split: ``host_b`` (default :data:`HOST_B`: the estimator and the controller) in namespace B
  with ``--nodes``, everything else in A with ``--remote`` naming B's nodes, so A's trigger
  clock counts their ``/rig/trigger`` subscriptions and waits in lockstep for their outputs;
  discovery over the veth pair by multicast (``--discovery-range subnet``) or by unicast to the
  other side (``discovery='static'``: localhost range plus ``ROS_STATIC_PEERS``).

A capture process (:mod:`trackerpose_ros.bench.capture`) in namespace A records the topics asked
for. All rig time comes from A's ``trigger_clock`` (``/rig/trigger``, ``/clock``); every node stamps
from it, so a split lockstep run gives the same series as a single-host one. Both sides get the
same config and clock mode (host B's orchestrator needs ``--clock lockstep`` too: it makes
``mirror_controller`` wait for the head encoders of each trigger).
"""

from __future__ import annotations

import contextlib
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from trackerpose_ros import config as cfg
from trackerpose_ros.bench.capture import READY, Capture, read_capture
from trackerpose_ros.bench.listener import trigger_latencies_ms
from trackerpose_ros.bench.netns import HostPair
from trackerpose_ros.bench.stats import distribution
from trackerpose_ros.core.clock import TriggerClockParams
from trackerpose_ros.graph import TOPIC_TYPES
from trackerpose_ros.orchestrator import TRIGGER_CLOCK, TRIGGER_TOPIC, apply_run_options
from trackerpose_ros.wiring import wire_trigger_clock

HOST_B = ('ekf_fusion', 'mirror_controller')
DISCOVERY = ('multicast', 'static')
LATENCY_TOPICS = ('/tracker/head/command', '/fusion/odom')
READY_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class HostsRun:
    """One rig run on the host pair, as seen by the capture process in namespace A."""

    layout: str
    host_a: tuple[str, ...]
    host_b: tuple[str, ...]
    captures: dict[str, Capture]
    exit_code: int
    veth_bytes: int
    run_dir: Path
    namespaces: tuple[str, str]

    def latencies_ms(self, topic: str) -> np.ndarray:
        """Trigger → ``topic`` latency [ms] per stamp (needs ``/rig/trigger`` captured)."""
        trigger, other = self.captures[TRIGGER_TOPIC], self.captures[topic]
        return trigger_latencies_ms((trigger.stamps_ns, trigger.receive_ns),
                                    (other.stamps_ns, other.receive_ns))

    def triggers_per_s(self) -> float | None:
        """Triggers received per wall second between the first and the last."""
        times = self.captures[TRIGGER_TOPIC].receive_ns
        return (len(times) - 1) / ((times[-1] - times[0]) * 1e-9) if len(times) > 1 else None

    def summary(self) -> dict[str, Any]:
        """JSON-ready: placement, veth traffic, trigger rate and latency distributions."""
        out: dict[str, Any] = {'host_a': list(self.host_a), 'host_b': list(self.host_b),
                               'exit_code': self.exit_code, 'veth_bytes_a_to_b': self.veth_bytes}
        if TRIGGER_TOPIC in self.captures:
            out['triggers_received'] = len(self.captures[TRIGGER_TOPIC].stamps_ns)
            out['triggers_per_s'] = self.triggers_per_s()
            out['latency'] = {t: distribution(self.latencies_ms(t)).as_dict()
                              for t in LATENCY_TOPICS if t in self.captures}
        return out


def trackerpose_command() -> list[str]:
    """The ``trackerpose`` console script of this interpreter, else ``python -m``."""
    script = Path(sys.executable).with_name('trackerpose')
    return [str(script)] if script.is_file() else [sys.executable, '-m', 'trackerpose_ros.cli']


def host_a_nodes(config: Mapping[str, Any], host_b: Sequence[str]) -> list[str]:
    """The nodes of ``config`` not in ``host_b`` (the trigger clock always on A)."""
    if TRIGGER_CLOCK in host_b:
        raise ValueError('host B cannot run trigger_clock: it runs with the capture on A')
    unknown = [n for n in host_b if n not in cfg.node_names(config)]
    if unknown:
        raise ValueError(f'host B: {", ".join(unknown)} not in the rig config')
    return [n for n in cfg.node_names(config) if n not in host_b]


def _trigger_subscribers(config: Mapping[str, Any], clock: str, extra: int) -> int:
    """The trigger clock's ``wait_for_subscribers`` with ``extra`` outside subscriptions."""
    wired = wire_trigger_clock(apply_run_options(config, clock=clock), cfg.node_names(config),
                               extra)
    return int(cfg.get_param(wired, TRIGGER_CLOCK, 'wait_for_subscribers'))


def _network(pair: HostPair, namespace: str, split: bool, discovery: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop('ROS_STATIC_PEERS', None)
    if split and discovery == 'static':
        env['ROS_STATIC_PEERS'] = pair.peer_of(namespace)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = ('SUBNET' if split and discovery == 'multicast'
                                            else 'LOCALHOST')
    return env


class _Processes:
    """The processes of one run: started in their own groups, all stopped in :meth:`stop`."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str],
              pipe: bool = False) -> subprocess.Popen:
        log = (self.run_dir / f'{name}.log').open('w')
        proc = subprocess.Popen(list(argv), env=dict(env), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE if pipe else log,
                                stderr=log, start_new_session=True)
        log.close()
        self.procs[name] = proc
        return proc

    def log(self, name: str, lines: int = 30) -> str:
        path = self.run_dir / f'{name}.log'
        text = path.read_text(errors='replace') if path.exists() else ''
        return '\n'.join(text.splitlines()[-lines:])

    def stop(self, name: str, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        """SIGINT to the group, SIGKILL after ``timeout_s``; the exit code."""
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            _signal_group(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                _signal_group(proc.pid, signal.SIGKILL)
                proc.wait()
        _signal_group(proc.pid, signal.SIGKILL)  # whatever it left in its group
        if proc.stdout is not None:
            proc.stdout.close()
        return proc.returncode

    def stop_all(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name)


def _signal_group(pgid: int, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signum)


def _wait_ready(proc: subprocess.Popen, timeout_s: float) -> None:
    with selectors.DefaultSelector() as selector:
        selector.register(proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if selector.select(left) and proc.stdout.readline().strip() == READY.encode():
                return
            if proc.poll() is not None:
                break
    raise RuntimeError(f'the capture process was not ready within {timeout_s:g} s')


def run_hosts(config: Mapping[str, Any], run_dir: Path, *, clock: str, duration_s: float,
              topics: Sequence[str], host_b: Sequence[str] = (), discovery: str = 'multicast',
              keep_raw: bool = False, timeout_s: float = 120.0,
              say: Callable[[str], None] = lambda line: None) -> HostsRun:
    """Run ``config`` for ``duration_s`` of rig time on a fresh :class:`HostPair`.

    Parameters
    ----------
    config : mapping
        The rig config (written to ``RUN_DIR/config.yaml``; both sides read it).
    clock : str
        ``'lockstep'`` or ``'realtime'``.
    topics : names
        Captured in namespace A (types from ``graph.TOPIC_TYPES``); with ``/rig/trigger`` the
        trigger clock waits for the capture's subscription too.
    host_b : names
        Nodes run in namespace B; empty: the whole rig in A (single host).
    discovery : str
        ``'multicast'`` (subnet range) or ``'static'`` (``ROS_STATIC_PEERS``), for a split.
    keep_raw : bool
        Keep the CDR bytes of every captured message.
    timeout_s : float
        Wall time the run may take after start-up; ``RuntimeError`` (with the logs) past it.
    """
    if discovery not in DISCOVERY:
        raise ValueError(f'discovery {discovery!r}: expected one of {", ".join(DISCOVERY)}')
    host_a = host_a_nodes(config, host_b)
    split = bool(host_b)
    layout = f'split ({discovery})' if split else 'single host'
    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    config_file = run_dir / 'config.yaml'
    config_file.write_text(yaml.safe_dump(dict(config), sort_keys=False))
    n_triggers = round(duration_s * float(cfg.get_param(config, cfg.SHARED, 'trigger_rate_hz')))
    rig = [*trackerpose_command(), 'rig', '--config', str(config_file), '--clock', clock]
    capture_file = run_dir / 'capture.json'
    capture = [sys.executable, '-m', 'trackerpose_ros.bench.capture', '--out',
               str(capture_file), *(['--raw'] if keep_raw else []),
               *(['--count', str(n_triggers)] if clock == 'lockstep' else []),
               *(f'{t}={TOPIC_TYPES[t]}' for t in topics)]
    extra = int(TRIGGER_TOPIC in topics)
    rig_a = [*rig, '--duration', f'{duration_s:g}', '--run-dir', str(run_dir / 'rig_a'),
             '--nodes', ','.join(host_a), '--discovery-range', 'subnet' if split and
             discovery == 'multicast' else 'localhost',
             '--set', f'trigger_clock.wait_for_subscribers='
             f'{_trigger_subscribers(config, clock, extra)}']
    if split:
        rig_a += ['--remote', ','.join(host_b)]
    rig_b = [*rig, '--run-dir', str(run_dir / 'rig_b'), '--nodes', ','.join(host_b),
             '--discovery-range', 'subnet' if discovery == 'multicast' else 'localhost']
    procs = _Processes(run_dir)
    with HostPair() as pair:
        try:
            env_a = _network(pair, pair.a, split, discovery)
            _wait_ready(procs.start('capture', pair.command(pair.a, capture), env_a, pipe=True),
                        READY_TIMEOUT_S)
            if split:
                procs.start('rig_b', pair.command(pair.b, rig_b),
                            _network(pair, pair.b, split, discovery))
            a = procs.start('rig_a', pair.command(pair.a, rig_a), env_a)
            say(f'{clock} rig, {layout}: A {pair.a} ({len(host_a)} nodes), B {pair.b} '
                f'({", ".join(host_b) or "-"}); {duration_s:g} s of rig time')
            try:
                exit_code = a.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                raise RuntimeError(f'{layout}: the rig still runs after {timeout_s:g} s\n'
                                   f'{procs.log("rig_a")}') from None
            if exit_code != 0:
                raise RuntimeError(f'{layout}: host A\'s rig exited with {exit_code}\n'
                                   f'--- rig_a ---\n{procs.log("rig_a")}\n'
                                   f'--- rig_b ---\n{procs.log("rig_b")}')
            if clock == 'lockstep':  # the capture exits by itself once everything arrived
                with contextlib.suppress(subprocess.TimeoutExpired):
                    procs.procs['capture'].wait(timeout=STOP_TIMEOUT_S)
            else:
                time.sleep(0.5)  # the last messages of a realtime run are still in flight
            procs.stop('capture')
            veth_bytes = pair.veth_bytes()
        finally:
            procs.stop_all()
    if not capture_file.is_file():
        raise RuntimeError(f'{layout}: the capture process wrote nothing\n{procs.log("capture")}')
    return HostsRun(layout, tuple(host_a), tuple(host_b), read_capture(capture_file), exit_code,
                    veth_bytes, run_dir, (pair.a, pair.b))


def split_bench(config: Mapping[str, Any], out_dir: Path, *, realtime_s: float,
                lockstep_s: float, host_b: Sequence[str] = HOST_B,
                say: Callable[[str], None] = lambda line: None) -> dict[str, Any]:
    """Single host versus split: realtime latencies and lockstep triggers per second.

    The realtime runs use the config's ``real_time_factor``. ``cost_ms`` (per clock mode) is
    split minus single host, per latency topic, at the median and the 99th percentile.
    """
    topics = [TRIGGER_TOPIC, *LATENCY_TOPICS]
    rtf = float(config.get(TRIGGER_CLOCK, {}).get(cfg.PARAMS, {}).get(
        'real_time_factor', TriggerClockParams().real_time_factor))
    out: dict[str, Any] = {'network': 'two network namespaces joined by a veth pair, '
                           'multicast discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET)',
                           'real_time_factor': rtf}
    for clock, duration in (('realtime', realtime_s), ('lockstep', lockstep_s)):
        runs = {}
        for label, b in (('single_host', ()), ('split', tuple(host_b))):
            run = run_hosts(config, out_dir / f'{clock}_{label}', clock=clock,
                            duration_s=duration, topics=topics, host_b=b, say=say)
            runs[label] = run.summary()
        runs['duration_s'] = duration
        runs['cost_ms'] = {t: {q: _difference(runs, t, q) for q in ('p50_ms', 'p99_ms')}
                           for t in LATENCY_TOPICS}
        out[clock] = runs
    return out


def _difference(runs: Mapping[str, Any], topic: str, key: str) -> float | None:
    single = runs['single_host'].get('latency', {}).get(topic, {}).get(key)
    split = runs['split'].get('latency', {}).get(topic, {}).get(key)
    return None if single is None or split is None else split - single

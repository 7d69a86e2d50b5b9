"""The rig as ``trackerpose rig`` starts it, watched from outside: rate, loss, latency, CPU, RSS.

One run (:func:`run_rig`) plans the config with :func:`~trackerpose_ros.orchestrator.plan_rig`
(the bench's listener counts as one more ``/rig/trigger`` subscriber), subscribes a
:class:`~trackerpose_ros.bench.listener.StampListener` to the rig's topics, starts the rig and
samples ``/proc`` of every node process (:class:`~trackerpose_ros.bench.procstat.ProcSampler`)
until the trigger clock reaches its duration, then keeps the rig up until the listener has the
counted samples (:data:`DRAIN_TIMEOUT_S` at most). Loss is counted on the stamp grid: a topic of a
node at ``rate_hz`` carries the stamps ``t_k`` with ``k % (trigger_rate / rate) == 0``; the last
:data:`SETTLE_TRIGGERS` triggers are left out (still in flight when the clock stops).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackerpose_ros import config as cfg
from trackerpose_ros.bench.listener import StampListener, grid_loss
from trackerpose_ros.bench.procstat import ProcSampler
from trackerpose_ros.bench.stats import Distribution, distribution
from trackerpose_ros.core.clock import RigTiming, TriggerClock
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.graph import TOPIC_TYPES
from trackerpose_ros.orchestrator import CLOCK_ENDED, TRIGGER_TOPIC, Rig, RosSession, plan_rig

SETTLE_TRIGGERS = 100
SAMPLE_PERIOD_S = 0.5
# How long a rig whose trigger clock has ended stays up for the listener to receive the counted
# samples [s of wall time]: a sample the transport dropped (the listener's shared-memory queue
# full while the bench process was busy) is resent at the writer's next heartbeat and holds back
# every later sample of its topic until then: every 0.1 s with the rig's Fast DDS profile, 3 s
# with Fast DDS's default (WriterTimes.heartbeat_period, eProsima Fast DDS API reference), which a
# profile of the user's may keep. Stopping the rig at once counted 350 of 400 lost (CI).
DRAIN_TIMEOUT_S = 5.0
# Topic → (publishing node, its rate parameter or None for one message per trigger).
GRID_TOPICS: dict[str, tuple[str, str | None]] = {
    TRIGGER_TOPIC: ('trigger_clock', None),
    '/rig/truth/odom': ('robot_motion', None),
    '/rig/truth/head': ('tracker_head', None),
    '/tracker/head/joint_states': ('tracker_head', None),
    '/tracker/status': ('tracker_head', None),
    '/psd/adc': ('psd_adc_emulator', None),
    '/psd/centroid': ('fpga_centroid', None),
    '/tracker/head/command': ('mirror_controller', None),
    '/fusion/odom': ('ekf_fusion', None),
    '/imu/data': ('imu_publisher', 'rate_hz'),
    '/joint_states': ('encoder_publisher', 'rate_hz'),
    '/env/temperature': ('environment_sensors', 'rate_hz'),
    '/env/pressure': ('environment_sensors', 'rate_hz'),
    '/env/humidity': ('environment_sensors', 'rate_hz'),
    '/env/illuminance': ('environment_sensors', 'rate_hz'),
}
# Published only for good samples: counted, not checked against the grid.
COUNTED_TOPICS: dict[str, str] = {
    '/tracker/spherical': 'tracker_head',
    '/tracker/point': 'environment_compensator',
}
# Latencies the bench reports: trigger → the loop's command, the fused pose, and the centroid
# (the control path up to the controller's input).
LATENCY_TOPICS = ('/tracker/head/command', '/fusion/odom', '/psd/centroid')


@dataclass(frozen=True)
class TopicLoss:
    expected: int | None
    received: int
    lost: int | None

    def as_dict(self) -> dict:
        return {'expected': self.expected, 'received': self.received, 'lost': self.lost}


@dataclass(frozen=True)
class RigRunResult:
    """What one rig run looked like from outside."""

    clock: str
    duration_s: float
    processes: tuple[str, ...]
    triggers_expected: int
    triggers_received: int
    wall_s: float
    startup_s: float
    topics: dict[str, TopicLoss]
    latency: dict[str, Distribution]
    cpu_cores: dict[str, float | None]
    peak_rss_mib: dict[str, float]
    listener_cpu_cores: float | None
    outcome: str
    latencies_ms: dict[str, list[float]] = field(repr=False, default_factory=dict)

    @property
    def achieved_rate_hz(self) -> float | None:
        """Triggers received per wall second between the first and the last."""
        return (self.triggers_received - 1) / self.wall_s if self.wall_s > 0 else None

    @property
    def total_cpu_cores(self) -> float | None:
        values = [v for v in self.cpu_cores.values() if v is not None]
        return sum(values) if values else None

    def as_dict(self) -> dict:
        return {'clock': self.clock, 'duration_s': self.duration_s,
                'processes': list(self.processes),
                'triggers_expected': self.triggers_expected,
                'triggers_received': self.triggers_received,
                'achieved_rate_hz': self.achieved_rate_hz, 'wall_s': self.wall_s,
                'startup_s': self.startup_s,
                'topics': {t: v.as_dict() for t, v in self.topics.items()},
                'latency': {t: d.as_dict() for t, d in self.latency.items()},
                'cpu_cores': dict(self.cpu_cores), 'total_cpu_cores': self.total_cpu_cores,
                'peak_rss_mib': dict(self.peak_rss_mib),
                'total_peak_rss_mib': sum(self.peak_rss_mib.values()),
                'listener_cpu_cores': self.listener_cpu_cores, 'outcome': self.outcome}


def _rate_param(config: Mapping[str, Any], node: str, name: str) -> float:
    """A node's rate parameter: from the config, else the default of its parameter group."""
    from trackerpose_ros.schema import node_parameters

    for group in node_parameters(config, node).values():
        if hasattr(group, name):
            return float(getattr(group, name))
    raise KeyError(f'{node} has no parameter {name}')


def topic_plan(config: Mapping[str, Any], started: Sequence[str]) -> dict[str, float | None]:
    """The topics to listen to for the ``started`` nodes of ``config``: topic → its rate [Hz]
    (``None`` for topics published only for good samples)."""
    rate_hz = float(cfg.get_param(config, cfg.SHARED, 'trigger_rate_hz')) \
        if _has_shared(config, 'trigger_rate_hz') else RigTiming().trigger_rate_hz
    plan: dict[str, float | None] = {}
    for topic, (node, param) in GRID_TOPICS.items():
        if node in started:
            plan[topic] = rate_hz if param is None else _rate_param(config, node, param)
    for topic, node in COUNTED_TOPICS.items():
        if node in started:
            plan[topic] = None
    return plan


def _has_shared(config: Mapping[str, Any], name: str) -> bool:
    return name in config.get(cfg.SHARED, {}).get(cfg.PARAMS, {})


def rig_timing(config: Mapping[str, Any]) -> RigTiming:
    """The trigger grid of a rig config (its shared ``seed``, ``trigger_rate_hz``,
    ``start_time_s``)."""
    shared = config.get(cfg.SHARED, {}).get(cfg.PARAMS, {})
    return from_mapping(RigTiming, {k: shared[k] for k in ('seed', 'trigger_rate_hz',
                                                           'start_time_s') if k in shared})


def last_counted_stamps(topics: Mapping[str, float | None], timing: RigTiming,
                        duration_s: float) -> dict[str, int]:
    """Per topic on the stamp grid (rate not ``None``), the stamp of its last counted sample
    [ns] in a run of ``duration_s``."""
    clock = TriggerClock(timing)
    counted = round(duration_s * timing.trigger_rate_hz) - SETTLE_TRIGGERS
    last = {}
    for topic, rate in topics.items():
        if rate is not None and counted > 0:
            decimation = clock.decimation(rate)
            last[topic] = clock.stamp_ns((counted - 1) // decimation * decimation)
    return last


def run_rig(config: Mapping[str, Any], run_dir: Path, *, clock: str, duration_s: float,
            compose: Sequence[Sequence[str]] | None = None,
            nodes: Sequence[str] | None = None, exclude: Sequence[str] = (),
            replace: Mapping[str, str | Sequence[str]] | None = None,
            remote: Sequence[str] = (), startup_timeout_s: float = 120.0,
            say: Callable[[str], None] = lambda line: None) -> RigRunResult:
    """Run the rig of ``config`` for ``duration_s`` of rig time with the ``clock`` mode.

    ``replace`` and ``remote`` are ``plan_rig``'s ``commands`` and ``remote``: a replacement
    process may run the ``remote`` nodes too (:mod:`trackerpose_ros.bench.hollow`).
    """
    plan = plan_rig(config, run_dir, nodes=nodes, exclude=exclude, commands=replace,
                    remote=remote, clock=clock, duration_s=duration_s,
                    extra_trigger_subscribers=1, compose=compose)
    timing = rig_timing(plan.config)
    topics = topic_plan(plan.config, [*(n for launch in plan.launches for n in launch.nodes),
                                      *plan.remote])
    session = RosSession('trackerpose_bench')
    sampler = ProcSampler()
    try:
        listener = StampListener(session, {t: TOPIC_TYPES[t] for t in topics})
        listener.start()
        rig = Rig(plan, session=session, listening=listener.unmatched,
                  startup_timeout_s=startup_timeout_s)
        started = time.perf_counter()
        own_cpu = [(time.perf_counter(), time.process_time())]
        try:
            rig.start()
            say(f'{clock} rig up ({", ".join(plan.names)}); running {duration_s:g} s of rig '
                'time')
            while (outcome := rig.wait(timeout_s=SAMPLE_PERIOD_S)) is None:
                sampler.sample(rig.pids())
                own_cpu.append((time.perf_counter(), time.process_time()))
            if outcome.reason == CLOCK_ENDED:
                listener.wait_for_stamps(last_counted_stamps(topics, timing, duration_s),
                                         DRAIN_TIMEOUT_S)
        finally:
            rig.stop()
        span = listener.trigger_span_ns()
    finally:
        session.close()
    first_s, last_s = (span[0] * 1e-9, span[1] * 1e-9) if span else (started, started)
    trigger_clock = TriggerClock(timing)
    n = round(duration_s * timing.trigger_rate_hz)
    counted = max(0, n - SETTLE_TRIGGERS)
    period_ns = trigger_clock.stamp_ns(1) - trigger_clock.stamp_ns(0)
    losses = {}
    for topic, rate in topics.items():
        stamps, _ = listener.series(topic)
        if rate is None:
            losses[topic] = TopicLoss(None, int(stamps.size), None)
            continue
        decimation = trigger_clock.decimation(rate)
        expected, lost = grid_loss(stamps, trigger_clock.t0_ns, period_ns, decimation, counted)
        losses[topic] = TopicLoss(expected, int(stamps.size), lost)
    latencies = {t: listener.latencies_ms(t) for t in LATENCY_TOPICS if t in topics}
    inside = [s for s in own_cpu if first_s <= s[0] <= last_s + SAMPLE_PERIOD_S]
    listener_cpu = ((inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])
                    if len(inside) >= 2 and inside[-1][0] > inside[0][0] else None)
    return RigRunResult(
        clock=clock, duration_s=duration_s, processes=plan.names, triggers_expected=n,
        triggers_received=listener.count(TRIGGER_TOPIC), wall_s=last_s - first_s,
        startup_s=first_s - started, topics=losses,
        latency={t: distribution(v) for t, v in latencies.items()},
        cpu_cores={name: sampler.cpu_cores(name, first_s, last_s + SAMPLE_PERIOD_S)
                   for name in sampler.names},
        peak_rss_mib={name: sampler.peak_rss(name) for name in sampler.names},
        listener_cpu_cores=listener_cpu, outcome=outcome.reason if outcome else 'stopped',
        latencies_ms={t: v.tolist() for t, v in latencies.items()})


"""``trackerpose bench --soak``: the realtime rig for a long run; memory and rates over time.

The rig runs as ``trackerpose rig --compose`` starts it, in realtime mode at
``real_time_factor`` :data:`SOAK_REAL_TIME_FACTOR` unless the config sets one: on two cores the
composed rig keeps every topic complete at 0.25 (README, "Performance") and loses 40–70 % of the
loop at 1.0, and a soak at a rate the machine cannot keep would measure the backlog, not the
rig; lockstep would make every rate follow the machine's load. ``duration_s`` is wall time.

Every :attr:`SoakSettings.sample_period_s` the resident set (``VmRSS``) of each node process
(with its descendants) and the number of messages received per topic are sampled; an outside
listener keeps, per topic on the stamp grid, one bit per trigger (a bitmap, so a 30-minute run
at 1 kHz costs ~2 MB per topic, not a list of stamps). Reported per process: RSS after the
warm-up and at the end, the growth between the first and the last window after the warm-up
[MiB] and the least-squares slope [MiB/h] against :data:`MEMORY_BOUND_MIB_PER_H`; per topic: the
message rate in each window and the drift between the first and the last window after the
warm-up, and the samples lost by stamp grid over the whole run and after the warm-up (the
last :data:`~trackerpose_ros.bench.rigrun.SETTLE_TRIGGERS` left out; the verdict counts the
latter). Rates and memory are taken up to the last trigger.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trackerpose_ros import config as cfg
from trackerpose_ros.bench.procstat import PROC, children_map, descendants
from trackerpose_ros.bench.rigrun import SETTLE_TRIGGERS, rig_timing, topic_plan
from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.core.clock import TriggerClock
from trackerpose_ros.graph import TOPIC_TYPES
from trackerpose_ros.orchestrator import (
    Rig,
    RosSession,
    message_class,
    plan_rig,
    unmatched_subscriptions,
)

SOAK_REAL_TIME_FACTOR = 0.25
# A node's memory may grow at most this much per hour after the warm-up (a leak of one small
# object per trigger at 1 kHz, ~100 B, would be ~340 MiB/h).
MEMORY_BOUND_MIB_PER_H = 20.0
RATE_DRIFT_BOUND = 0.05
LOCKSTEP_TOPICS = ('/psd/centroid', '/tracker/head/command', '/fusion/odom')


@dataclass(frozen=True)
class SoakSettings:
    duration_s: float = 1800.0
    """Wall time of the run [s]."""
    warmup_s: float = 120.0
    """Wall time after the first trigger before memory and rates are compared [s]."""
    window_s: float = 60.0
    """Rate window [s]."""
    sample_period_s: float = 1.0
    compose: bool = True
    clock: str = 'realtime'
    """``realtime`` (at ``real_time_factor``) or ``lockstep`` (rates follow the machine; loss
    and each topic's rate relative to the trigger's stay meaningful)."""

    def __post_init__(self) -> None:
        if self.clock not in ('realtime', 'lockstep'):
            raise ValueError(f'soak clock {self.clock!r}: realtime or lockstep')
        if not self.duration_s >= self.warmup_s + 2 * self.window_s:
            raise ValueError(f'soak duration {self.duration_s:g} s must exceed the warm-up '
                             f'({self.warmup_s:g} s) plus two rate windows '
                             f'({self.window_s:g} s each)')


def soak_settings(duration_s: float) -> SoakSettings:
    """Settings of a soak of ``duration_s`` wall seconds: warm-up a quarter of it (at most
    120 s), windows an eighth (at most 60 s)."""
    if not duration_s > 0:
        raise ValueError(f'soak duration {duration_s!r} s: must be positive')
    return SoakSettings(duration_s=duration_s, warmup_s=min(120.0, duration_s / 4),
                        window_s=min(60.0, duration_s / 8))


def rss_mib(pids: set[int]) -> float | None:
    """Sum of ``VmRSS`` of ``pids`` [MiB] (``None`` if none is alive)."""
    total, alive = 0.0, False
    for pid in pids:
        try:
            lines = (PROC / str(pid) / 'status').read_text().splitlines()
        except (FileNotFoundError, ProcessLookupError):
            continue
        for line in lines:
            if line.startswith('VmRSS:'):
                total += int(line.split()[1]) / 1024.0
                alive = True
    return total if alive else None


class GridListener:
    """Counts the messages of each topic and marks, on the stamp grid, which triggers came."""

    def __init__(self, session: RosSession, topics: Mapping[str, float | None],
                 clock: TriggerClock, n_triggers: int) -> None:
        self.session = session
        self.counts = dict.fromkeys(topics, 0)
        self.seen = {t: bytearray(n_triggers) for t, rate in topics.items() if rate is not None}
        self._topics = dict(topics)
        self._t0_ns = clock.t0_ns
        self._period_ns = clock.stamp_ns(1) - clock.t0_ns
        self._n = n_triggers
        self._subscriptions: list[Any] = []

    def start(self) -> None:
        self.session.call(self._subscribe)

    def _subscribe(self) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic in self._topics:
            self._subscriptions.append(self.session.node.create_subscription(
                message_class(TOPIC_TYPES[topic]), topic, self._callback(topic), qos, raw=True))

    def unmatched(self) -> list[str]:
        """Topics whose publishers in the graph this listener has not matched yet (call on the
        session thread; the rig starts its trigger clock only once it is empty, so no first
        samples are lost to a late match)."""
        return unmatched_subscriptions(self.session.node, self._subscriptions, 'soak listener')

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        seen, counts = self.seen.get(topic), self.counts

        def on_message(raw: bytes) -> None:
            counts[topic] += 1
            if seen is not None:
                k, rest = divmod(header_stamp_ns(raw) - self._t0_ns, self._period_ns)
                if rest == 0 and 0 <= k < self._n:
                    seen[k] = 1
        return on_message

    def lost(self, topic: str, decimation: int, first: int, end: int) -> tuple[int, int]:
        """``(expected, lost)`` grid samples of ``topic`` of the triggers ``first…end-1``."""
        first = -(-first // decimation) * decimation
        marks = np.frombuffer(bytes(self.seen[topic][first:end]), dtype=np.uint8)[::decimation]
        return int(marks.size), int(np.count_nonzero(marks == 0))


def _window_means(times: np.ndarray, values: np.ndarray, start: float,
                  window: float) -> tuple[float | None, float | None]:
    """Mean of ``values`` in the first and in the last ``window`` after ``start``."""
    after = times >= start
    first = after & (times < start + window)
    last = times >= times[-1] - window
    if not first.any() or not last.any():
        return None, None
    return float(values[first].mean()), float(values[last].mean())


def memory_report(times_s: np.ndarray, rss: Mapping[str, list[float | None]],
                  settings: SoakSettings) -> dict[str, dict[str, float | None]]:
    """Per process: RSS after the warm-up and at the end, growth [MiB], slope [MiB/h]."""
    out = {}
    for name, values in rss.items():
        v = np.array([np.nan if x is None else x for x in values], dtype=float)
        ok = np.isfinite(v) & (times_s >= settings.warmup_s)
        t, v = times_s[ok], v[ok]
        if t.size < 2:
            out[name] = {'rss_start_mib': None, 'rss_end_mib': None, 'growth_mib': None,
                         'slope_mib_per_h': None}
            continue
        first, last = _window_means(t, v, settings.warmup_s, settings.window_s)
        slope = float(np.polyfit(t, v, 1)[0]) * 3600.0
        out[name] = {'rss_start_mib': first, 'rss_end_mib': last,
                     'growth_mib': None if first is None else last - first,
                     'slope_mib_per_h': slope}
    return out


def _drift(rates: np.ndarray) -> float | None:
    return float(rates[-1] / rates[0] - 1.0) if rates.size >= 2 and rates[0] > 0 else None


def rate_report(times_s: np.ndarray, counts: Mapping[str, list[int]],
                settings: SoakSettings, trigger_topic: str) -> dict[str, dict[str, Any]]:
    """Per topic: the rate [msg/s] of each window; the drift between the first and the last
    full window after the warm-up, of the rate and of the rate relative to the trigger's
    (``drift_vs_trigger``: a topic falling behind the rig, whatever the machine's pace)."""
    edges = np.arange(0.0, times_s[-1] + 1e-9, settings.window_s)
    mids = edges[1:] - settings.window_s / 2
    after = edges[:-1] >= settings.warmup_s

    def window_rates(values: list[int]) -> np.ndarray:
        return np.diff(np.interp(edges, times_s, np.asarray(values, dtype=float))) \
            / settings.window_s
    trigger = window_rates(counts[trigger_topic])
    out = {}
    for topic, values in counts.items():
        rates = window_rates(values)
        relative = np.divide(rates, trigger, out=np.zeros_like(rates), where=trigger > 0)
        out[topic] = {'window_mid_s': mids.tolist(), 'rate_hz': rates.tolist(),
                      'drift': _drift(rates[after]), 'drift_vs_trigger': _drift(relative[after])}
    return out


def run_soak(config: Mapping[str, Any], out_dir: Path, settings: SoakSettings,
             say: Callable[[str], None] = lambda line: None) -> dict[str, Any]:
    """Run the soak; the report (JSON-ready)."""
    if 'real_time_factor' not in config.get('trigger_clock', {}).get(cfg.PARAMS, {}):
        config = cfg.apply_set(config, [f'trigger_clock.real_time_factor='
                                        f'{SOAK_REAL_TIME_FACTOR}'])
    rtf = float(cfg.get_param(config, 'trigger_clock', 'real_time_factor'))
    timing = rig_timing(config)
    rig_duration_s = settings.duration_s * rtf if settings.clock == 'realtime' else 0.0
    plan = plan_rig(config, out_dir / 'soak_rig', clock=settings.clock,
                    duration_s=rig_duration_s or None,
                    extra_trigger_subscribers=1, compose=[] if settings.compose else None)
    topics = topic_plan(plan.config, [n for launch in plan.launches for n in launch.nodes])
    clock = TriggerClock(timing)
    # Lockstep runs until stopped; its triggers are marked up to a bound it cannot reach.
    n = round((rig_duration_s or settings.duration_s * 10.0) * timing.trigger_rate_hz)
    session = RosSession('trackerpose_soak')
    times: list[float] = []
    rss: dict[str, list[float | None]] = {}
    counts: dict[str, list[int]] = {t: [] for t in topics}
    try:
        listener = GridListener(session, topics, clock, n)
        listener.start()
        rig = Rig(plan, session=session, listening=listener.unmatched,
                  startup_timeout_s=120.0)
        try:
            rig.start()
            say(f'soak: realtime rig ×{rtf:g} up ({", ".join(plan.names)}); '
                f'{settings.duration_s:g} s wall')
            start = None
            next_say = 0.0
            while (outcome := rig.wait(timeout_s=settings.sample_period_s)) is None:
                if start is not None and settings.clock == 'lockstep' \
                        and time.perf_counter() - start >= settings.duration_s:
                    break
                if start is None:
                    if listener.counts[next(iter(topics))] == 0:
                        continue
                    start = time.perf_counter()
                now = time.perf_counter() - start
                children = children_map()
                for name, pids in rig.pids().items():
                    rss.setdefault(name, [None] * len(times)).append(
                        rss_mib(descendants(pids, children)))
                times.append(now)
                for topic in topics:
                    counts[topic].append(listener.counts[topic])
                if now >= next_say:
                    say(f'soak: {now:.0f} s, RSS {sum(v[-1] or 0 for v in rss.values()):.0f} '
                        'MiB')
                    next_say += 60.0
        finally:
            rig.stop()
    finally:
        session.close()
    # Up to the last trigger: the samples after it see the rig stopping, not running.
    triggers = np.array(counts[next(iter(topics))])
    end = int(np.argmax(triggers == triggers[-1])) + 1 if triggers.size else 0
    t = np.array(times[:end])
    counts = {topic: values[:end] for topic, values in counts.items()}
    rss = {name: values[:end] for name, values in rss.items()}
    counted = max(0, (n if rig_duration_s else listener.counts[next(iter(topics))])
                  - SETTLE_TRIGGERS)
    warm_at = int(np.searchsorted(t, settings.warmup_s))
    warm = min(counted, int(triggers[warm_at]) if warm_at < t.size else counted)
    lost = {}
    for topic, rate in topics.items():
        if rate is not None:
            decimation = clock.decimation(rate)
            expected, missing = listener.lost(topic, decimation, 0, counted)
            after, missing_after = listener.lost(topic, decimation, warm, counted)
            lost[topic] = {'expected': expected, 'received': listener.counts[topic],
                           'lost': missing, 'expected_after_warmup': after,
                           'lost_after_warmup': missing_after}
    memory = memory_report(t, rss, settings)
    rates = rate_report(t, counts, settings, next(iter(topics)))
    return {
        'settings': asdict(settings), 'real_time_factor': rtf if settings.clock == 'realtime'
        else None, 'rig_duration_s': float(triggers[end - 1]) / timing.trigger_rate_hz
        if end else 0.0,
        'processes': list(plan.names), 'outcome': outcome.reason if outcome else 'stopped',
        'bounds': {'memory_mib_per_h': MEMORY_BOUND_MIB_PER_H, 'rate_drift': RATE_DRIFT_BOUND},
        'memory': memory, 'rates': rates, 'lost': lost,
        'samples': {'time_s': t.tolist(), 'rss_mib': rss},
        'verdict': verdict(memory, rates, lost, settings.clock == 'realtime')}


def verdict(memory: Mapping[str, Mapping[str, float | None]],
            rates: Mapping[str, Mapping[str, Any]],
            lost: Mapping[str, Mapping[str, int]], paced: bool = True) -> dict[str, list[str]]:
    """What exceeded its bound: processes, drifting topics (the absolute rate only when
    ``paced`` by the wall clock), topics that lost samples after the warm-up."""
    return {
        'memory_growth': [n for n, m in memory.items() if m['slope_mib_per_h'] is not None
                          and m['slope_mib_per_h'] > MEMORY_BOUND_MIB_PER_H],
        'rate_drift': [t for t, r in rates.items() if paced and t in lost
                       and r['drift'] is not None
                       and abs(r['drift']) > RATE_DRIFT_BOUND],
        'rate_drift_vs_trigger': [t for t, r in rates.items() if t in lost
                                  and r['drift_vs_trigger'] is not None
                                  and abs(r['drift_vs_trigger']) > RATE_DRIFT_BOUND],
        'lost_samples': [t for t, v in lost.items() if v['lost_after_warmup']]}


def table(report: Mapping[str, Any]) -> str:
    """Markdown: memory per process, rate and loss per topic."""
    lines = [f'Soak: {_mode(report)} rig, {report["settings"]["duration_s"]:g} s wall '
             f'({report["rig_duration_s"]:g} s rig time), warm-up '
             f'{report["settings"]["warmup_s"]:g} s; {report["outcome"]}.', '',
             f'| process | RSS after warm-up [MiB] | RSS at end [MiB] | growth [MiB] | slope '
             f'[MiB/h] (bound {MEMORY_BOUND_MIB_PER_H:g}) |', '|---|---|---|---|---|']

    def f(v, digits=1):
        return '–' if v is None else f'{v:.{digits}f}'
    for name, m in report['memory'].items():
        lines.append(f'| {name} | {f(m["rss_start_mib"])} | {f(m["rss_end_mib"])} | '
                     f'{f(m["growth_mib"])} | {f(m["slope_mib_per_h"])} |')
    lines += ['', f'| topic | rate first → last window [msg/s] | drift | drift vs trigger '
              f'(bound {RATE_DRIFT_BOUND:.0%}) | expected | lost | lost after warm-up |',
              '|---|---|---|---|---|---|---|']
    for topic, r in report['rates'].items():
        after = [x for x, mid in zip(r['rate_hz'], r['window_mid_s'], strict=True)
                 if mid >= report['settings']['warmup_s']]
        loss = report['lost'].get(topic, {})
        drift, relative = ('–' if r[k] is None else f'{r[k]:+.2%}'
                           for k in ('drift', 'drift_vs_trigger'))
        first_last = f'{f(after[0])} → {f(after[-1])}' if after else '–'
        lines.append(f'| {topic} | {first_last} | {drift} | {relative} | '
                     f'{loss.get("expected", "–")} | {loss.get("lost", "–")} | '
                     f'{loss.get("lost_after_warmup", "–")} |')
    bad = {k: v for k, v in report['verdict'].items() if v}
    lines += ['', 'Within every bound.' if not bad else
              'Out of bounds: ' + '; '.join(f'{k}: {", ".join(v)}' for k, v in bad.items())]
    return '\n'.join(lines) + '\n'


def _mode(report: Mapping[str, Any]) -> str:
    rtf = report['real_time_factor']
    return 'lockstep' if rtf is None else f'realtime ×{rtf:g}'


def write(report: Mapping[str, Any], json_path: Path, figure_path: Path) -> None:
    """The report as JSON and the figure: RSS per process and rate per topic over time."""
    json_path.write_text(json.dumps(report, indent=1))
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_mem, ax_rate) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    t = np.array(report['samples']['time_s'])
    for name, values in report['samples']['rss_mib'].items():
        ax_mem.plot(t, [np.nan if v is None else v for v in values], label=name)
    warmup = report['settings']['warmup_s']
    for ax in (ax_mem, ax_rate):
        ax.axvline(warmup, color='grey', linestyle=':', linewidth=1)
    ax_mem.set_ylabel('RSS [MiB]')
    ax_mem.legend(fontsize=7)
    for topic, r in report['rates'].items():
        ax_rate.step(r['window_mid_s'], r['rate_hz'], where='mid', label=topic)
    ax_rate.set_ylabel('messages per wall second')
    ax_rate.set_xlabel('wall time since the first trigger [s]')
    ax_rate.set_yscale('log')
    ax_rate.legend(fontsize=6, ncol=2)
    fig.suptitle(f'soak: {_mode(report)} rig')
    fig.tight_layout()
    fig.savefig(figure_path, dpi=110)
    plt.close(fig)


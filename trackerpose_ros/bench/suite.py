"""The whole bench in one run: settings, the order of the measurements, the report dictionary.

Every figure is measured in the same run, one after the other (never two at once: they would
share the two cores), with the machine's load average noted at the start of each, since other
work on the machine shows in every figure.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from trackerpose_ros.bench import costs, hollow, middleware, netns, rigrun, split
from trackerpose_ros.bench.stats import ratio

PARTS = ('throughput', 'chain', 'hollow', 'realtime', 'lockstep', 'startup', 'offline', 'ekf',
         'recorder')
# Measured only when asked for (``--split``): needs root for network namespaces.
OPTIONAL_PARTS = ('split',)
LAYOUTS = tuple(middleware.LAYOUTS)
COMMAND_TOPIC = '/tracker/head/command'
CENTROID_TOPIC = '/psd/centroid'


@dataclass(frozen=True)
class BenchSettings:
    """Durations and sizes of each measurement."""

    throughput_rates_hz: tuple[float, ...] = (2000.0, 5000.0, 10000.0, 20000.0)
    throughput_step_s: float = 2.0
    chain_rate_hz: float = 1000.0
    chain_duration_s: float = 10.0
    realtime_duration_s: float = 60.0
    lockstep_duration_s: float = 10.0
    startup_repeats: int = 3
    offline_duration_s: float = 60.0
    ekf_triggers: int = 2000
    recorder_scales: tuple[float, ...] = (1.0, 2.0, 4.0)
    recorder_step_s: float = 5.0
    layouts: tuple[str, ...] = LAYOUTS
    parts: tuple[str, ...] = PARTS
    split_realtime_s: float = 20.0
    split_lockstep_s: float = 3.0

    def __post_init__(self) -> None:
        unknown = [p for p in self.parts if p not in PARTS + OPTIONAL_PARTS]
        unknown += [lay for lay in self.layouts if lay not in LAYOUTS]
        if unknown:
            raise ValueError(f'unknown bench part(s) or layout(s): {", ".join(unknown)}; parts: '
                             f'{", ".join(PARTS + OPTIONAL_PARTS)}; layouts: '
                             f'{", ".join(LAYOUTS)}')


FULL = BenchSettings()
QUICK = BenchSettings(throughput_rates_hz=(2000.0, 5000.0, 10000.0), throughput_step_s=1.0,
                      chain_duration_s=3.0, realtime_duration_s=10.0, lockstep_duration_s=3.0,
                      offline_duration_s=10.0, ekf_triggers=500, recorder_scales=(1.0, 2.0),
                      recorder_step_s=2.0, split_realtime_s=5.0, split_lockstep_s=1.0)


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    model = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    memory_gib = os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2 ** 30

    def version(name: str) -> str | None:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    return {'cpu': model, 'cores': os.cpu_count(), 'memory_gib': round(memory_gib, 1),
            'kernel': platform.release(), 'python': platform.python_version(),
            'rclpy': version('ros-jazzy-rclpy'), 'numpy': version('numpy'),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}


def _section(fn: Callable[[], dict], say: Callable[[str], None], title: str) -> dict:
    load = os.getloadavg()
    say(f'{title} (load average {load[0]:.2f})')
    start = time.perf_counter()
    out = fn()
    out['load_avg_1min_before'] = round(load[0], 2)
    out['load_avg_1min_after'] = round(os.getloadavg()[0], 2)
    out['bench_wall_s'] = round(time.perf_counter() - start, 2)
    return out


def _compose(layout: str) -> list | None:
    return [] if layout == 'composed' else None


def run_bench(config: Mapping[str, Any], settings: BenchSettings, out_dir: Path,
              say: Callable[[str], None] = lambda line: None,
              replace: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Run the parts of ``settings`` in order; the report (JSON-ready, plus the latency
    samples under the key ``'_samples'`` for the figure).

    ``replace`` (node → command, as ``trackerpose rig --replace``) swaps nodes of the rig runs
    (``realtime``, ``lockstep``) for the user's own; the hollow graph keeps the rig's shape.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    s = settings
    replace = dict(replace or {})
    report: dict[str, Any] = {'machine': machine(), 'settings': asdict(s),
                              'started': time.strftime('%Y-%m-%d %H:%M:%S %z'),
                              'nodes': [n for n in config if n != '/**'], 'replaced': replace}
    samples: dict[str, list[float]] = {}
    if 'throughput' in s.parts:
        report['throughput'] = _section(
            lambda: middleware.throughput(out_dir / 'throughput', s.throughput_rates_hz,
                                          s.throughput_step_s).as_dict(),
            say, 'publisher -> subscriber throughput')
    if 'chain' in s.parts:
        report['chain'] = {}
        for layout in s.layouts:
            def one(layout=layout):
                result = middleware.chain(out_dir / 'chain', layout, s.chain_rate_hz,
                                          s.chain_duration_s)
                samples[f'bare chain ({layout})'] = result.latencies_ms
                return result.as_dict()
            report['chain'][layout] = _section(one, say, f'bare 4-delivery chain ({layout})')
    for mode, duration in (('realtime', s.realtime_duration_s),
                           ('lockstep', s.lockstep_duration_s)):
        if 'hollow' not in s.parts:
            break
        report[f'hollow_{mode}'] = {}
        for layout in s.layouts:
            def one(mode=mode, layout=layout, duration=duration):
                graph = hollow.hollow_rig(config, layout)
                result = rigrun.run_rig(graph.config, out_dir / f'hollow_{mode}_{layout}',
                                        clock=mode, duration_s=duration, replace=graph.replace,
                                        remote=graph.remote, exclude=graph.exclude, say=say)
                if mode == 'realtime' and COMMAND_TOPIC in result.latencies_ms:
                    samples[f'hollow graph trigger -> {COMMAND_TOPIC} ({layout})'] = \
                        result.latencies_ms[COMMAND_TOPIC]
                out = result.as_dict()
                out['processes'] = [graph.process_name(p) for p in out['processes']]
                for key in ('cpu_cores', 'peak_rss_mib'):
                    out[key] = {graph.process_name(p): v for p, v in out[key].items()}
                return out
            report[f'hollow_{mode}'][layout] = _section(
                one, say, f'{mode} hollow graph, no computation ({layout})')
    for mode, part, duration in (('realtime', 'realtime', s.realtime_duration_s),
                                 ('lockstep', 'lockstep', s.lockstep_duration_s)):
        if part not in s.parts:
            continue
        report[f'rig_{mode}'] = {}
        for layout in s.layouts:
            def one(mode=mode, layout=layout, duration=duration):
                result = rigrun.run_rig(config, out_dir / f'rig_{mode}_{layout}', clock=mode,
                                        duration_s=duration, compose=_compose(layout),
                                        replace=replace, say=say)
                if mode == 'realtime':
                    for topic, values in result.latencies_ms.items():
                        samples[f'rig trigger -> {topic} ({layout})'] = values
                return result.as_dict()
            report[f'rig_{mode}'][layout] = _section(one, say, f'{mode} rig ({layout})')
    if 'startup' in s.parts:
        report['startup'] = _section(
            lambda: {'nodes': costs.node_startup(config, s.startup_repeats)}, say,
            'node start-up (module import in a fresh interpreter)')
    if 'offline' in s.parts:
        def offline():
            # The faster of two runs per layout: the two vCPUs here differ by up to 1.5×.
            from trackerpose_ros import compilation

            def best(parallel: bool) -> costs.OfflineResult:
                return min((costs.offline_runner(config, s.offline_duration_s, parallel)
                            for _ in range(2)), key=lambda r: r.wall_s)
            return {**best(True).as_dict(), 'one_process': best(False).as_dict(),
                    'build': compilation.mode}
        report['offline'] = _section(offline, say, 'offline runner')
    if 'ekf' in s.parts:
        report['ekf_us'] = _section(lambda: costs.ekf_costs(config, s.ekf_triggers), say,
                                    'EKF update cost')
    if 'recorder' in s.parts:
        def recorder():
            steps = costs.recorder_throughput(out_dir, s.recorder_scales, s.recorder_step_s)
            lossless = [st.offered_per_s for st in steps if st.lost == 0]
            return {'steps': [st.as_dict() for st in steps],
                    'max_lossless_msgs_per_s': max(lossless) if lossless else None}
        report['recorder'] = _section(recorder, say, 'recorder throughput')
    if 'split' in s.parts:
        report['split'] = _section(lambda: _split(config, s, out_dir / 'split', say), say,
                                   'rig split across two network namespaces')
    report['ratios'] = ratios(report)
    report['_samples'] = samples
    return report


def _split(config: Mapping[str, Any], s: BenchSettings, out_dir: Path,
           say: Callable[[str], None]) -> dict[str, Any]:
    reason = netns.unavailable()
    if reason is not None:
        say(f'split rig skipped: {reason}')
        return {'skipped': reason}
    return split.split_bench(config, out_dir, realtime_s=s.split_realtime_s,
                             lockstep_s=s.split_lockstep_s, say=say)


def ratios(report: Mapping[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per layout: rig trigger → command (and → centroid) latency over the bare chain's; the
    rig over its hollow graph (same topics, no computation): command latency, CPU, and lockstep
    triggers per second."""
    out: dict[str, dict[str, float | None]] = {}
    for layout, rig in report.get('rig_realtime', {}).items():
        bare = report.get('chain', {}).get(layout, {}).get('latency', {})
        for topic, key in ((COMMAND_TOPIC, 'command'), (CENTROID_TOPIC, 'centroid')):
            latency = rig['latency'].get(topic, {})
            out.setdefault(layout, {}).update({
                f'{key}_p50': ratio(latency.get('p50_ms'), bare.get('p50_ms')),
                f'{key}_p99': ratio(latency.get('p99_ms'), bare.get('p99_ms'))})
        floor = report.get('hollow_realtime', {}).get(layout)
        if floor is not None:
            latency = rig['latency'].get(COMMAND_TOPIC, {})
            hollow_latency = floor['latency'].get(COMMAND_TOPIC, {})
            out[layout].update({
                'command_p50_vs_hollow': ratio(latency.get('p50_ms'),
                                               hollow_latency.get('p50_ms')),
                'cpu_vs_hollow': ratio(rig['total_cpu_cores'], floor['total_cpu_cores'])})
    for layout, rig in report.get('rig_lockstep', {}).items():
        floor = report.get('hollow_lockstep', {}).get(layout)
        if floor is not None:
            out.setdefault(layout, {})['lockstep_rate_vs_hollow'] = ratio(
                rig['achieved_rate_hz'], floor['achieved_rate_hz'])
    return out

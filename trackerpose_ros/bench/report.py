"""The bench report as a README-ready Markdown table, a JSON file and a latency figure."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from trackerpose_ros.bench.rigrun import LATENCY_TOPICS

# Topics whose loss the targets of issue 9 are about: the control path and the fusion inputs.
KEY_TOPICS = ('/rig/trigger', '/rig/truth/head', '/psd/adc', '/psd/centroid',
              '/tracker/head/command', '/tracker/status', '/imu/data', '/joint_states',
              '/fusion/odom')


def _f(value: float | None, digits: int = 2, unit: str = '') -> str:
    return '–' if value is None else f'{value:.{digits}f}{unit}'


def _dist(d: Mapping[str, Any] | None) -> str:
    if not d or d.get('count', 0) == 0:
        return '–'
    return f'{d["p50_ms"]:.2f} / {d["p99_ms"]:.2f} / {d["max_ms"]:.1f} ms'


def _load(section: Mapping[str, Any]) -> str:
    return f'{section["load_avg_1min_before"]:.1f}'


def json_ready(report: Mapping[str, Any]) -> dict[str, Any]:
    """The report without the latency samples."""
    return {k: v for k, v in report.items() if not k.startswith('_')}


def write_json(report: Mapping[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_ready(report), indent=2) + '\n')


def table(report: Mapping[str, Any]) -> str:
    """Markdown: the machine, one row per figure (with the load average it was measured at),
    then the loss per topic and CPU/RSS per process of each realtime rig run."""
    m = report['machine']
    lines = [f'Machine: {m["cpu"]}, {m["cores"]} cores, {m["memory_gib"]} GiB, Linux '
             f'{m["kernel"]}, Python {m["python"]}, rclpy {m["rclpy"]}, numpy {m["numpy"]}, '
             f'{m["rmw"]}; {report["started"]}.', '',
             *([f'Rig runs with replaced nodes: '
                f'{", ".join(f"{n} = `{c}`" for n, c in report["replaced"].items())}.', '']
               if report.get('replaced') else []),
             '| figure | value | load avg (1 min) |', '|---|---|---|']

    def row(figure: str, value: str, section: Mapping[str, Any]) -> None:
        lines.append(f'| {figure} | {value} | {_load(section)} |')

    if 'throughput' in report:
        t = report['throughput']
        steps = ', '.join(f'{r:g}: {n}/{s}' for r, s, n in zip(t['rates_hz'], t['sent'],
                                                                t['received'], strict=True))
        row('pub → sub throughput, no loss (Imu, separate processes)',
            f'{_f(t["max_lossless_hz"], 0)} msg/s (received/sent: {steps})', t)
    for layout, c in report.get('chain', {}).items():
        row(f'bare 4-delivery chain at {c["rate_hz"]:g} Hz, {layout}: p50 / p99 / max',
            f'{_dist(c["latency"])} (lost {c["lost"]})', c)
    for layout, r in report.get('hollow_realtime', {}).items():
        lost = {t: v['lost'] for t, v in r['topics'].items() if t in KEY_TOPICS and v['lost']}
        row(f'hollow graph (rig topics, no computation), realtime, {layout}: trigger rate, CPU, '
            'lost', f'{_f(r["achieved_rate_hz"], 1)} Hz, {_f(r["total_cpu_cores"])} cores, lost: '
            + (', '.join(f'{t} {n}' for t, n in lost.items()) or 'none'), r)
        row(f'hollow graph, realtime, {layout}: trigger → /tracker/head/command p50 / p99 / max',
            _dist(r['latency'].get('/tracker/head/command')), r)
    for layout, r in report.get('hollow_lockstep', {}).items():
        row(f'hollow graph, lockstep, {layout}: triggers per wall second',
            f'{_f(r["achieved_rate_hz"], 0)} /s', r)
    for layout, r in report.get('rig_realtime', {}).items():
        lost = {t: v['lost'] for t, v in r['topics'].items() if t in KEY_TOPICS}
        row(f'realtime rig, {layout}: achieved trigger rate',
            f'{_f(r["achieved_rate_hz"], 1)} Hz ({r["triggers_received"]}/'
            f'{r["triggers_expected"]})', r)
        row(f'realtime rig, {layout}: lost samples (control path, fusion inputs)',
            ', '.join(f'{t} {n}' for t, n in lost.items()) or '–', r)
        for topic in LATENCY_TOPICS:
            if topic in r['latency']:
                row(f'realtime rig, {layout}: trigger → {topic} p50 / p99 / max',
                    _dist(r['latency'][topic]), r)
        ratio = report.get('ratios', {}).get(layout, {})
        row(f'realtime rig, {layout}: trigger → command / bare chain (p50, p99)',
            f'{_f(ratio.get("command_p50"))}×, {_f(ratio.get("command_p99"))}× (centroid: '
            f'{_f(ratio.get("centroid_p50"))}×, {_f(ratio.get("centroid_p99"))}×)', r)
        if 'cpu_vs_hollow' in ratio:
            row(f'realtime rig, {layout}: over its hollow graph (command p50, CPU)',
                f'{_f(ratio["command_p50_vs_hollow"])}×, {_f(ratio["cpu_vs_hollow"])}×', r)
        row(f'realtime rig, {layout}: CPU (all nodes) / listener', f'{_f(r["total_cpu_cores"])}'
            f' cores / {_f(r["listener_cpu_cores"])} cores', r)
        row(f'realtime rig, {layout}: peak RSS (all nodes)',
            f'{r["total_peak_rss_mib"]:.0f} MiB', r)
    for layout, r in report.get('rig_lockstep', {}).items():
        share = report.get('ratios', {}).get(layout, {}).get('lockstep_rate_vs_hollow')
        row(f'lockstep rig, {layout}: triggers per wall second',
            f'{_f(r["achieved_rate_hz"], 0)} /s'
            + ('' if share is None else f' ({_f(share)}× its hollow graph)'), r)
    for mode in ('rig_realtime', 'rig_lockstep'):
        for layout, r in report.get(mode, {}).items():
            row(f'{mode.replace("_", " ").replace("rig", "rig start", 1)}, {layout}: processes '
                'started → first trigger received', f'{_f(r["startup_s"], 1)} s', r)
    if 'startup' in report:
        nodes = report['startup']['nodes']
        slowest = max(nodes, key=lambda n: nodes[n]['import_s'])
        row('node module import in a fresh interpreter: slowest, sum over the rig\'s nodes',
            f'{_f(nodes[slowest]["import_s"])} s ({slowest}), '
            f'{_f(sum(v["import_s"] for v in nodes.values()), 1)} s', report['startup'])
    if 'split' in report:
        _split_rows(report['split'], row)
    if 'offline' in report:
        o = report['offline']
        one = o['one_process']
        row(f'offline runner ({o["build"]})', f'{o["real_time_factor"]:.1f}× real time with '
            f'its scenario side in a second process ({o["duration_s"]:g} s in '
            f'{o["wall_s"]:.2f} s wall); {one["real_time_factor"]:.1f}× in one process '
            f'({one["cpu_real_time_factor"]:.1f}× per CPU second); the faster of two runs each',
            o)
    if 'ekf_us' in report:
        e = report['ekf_us']
        row('EKF cost per step (median)', ', '.join(
            f'{k} {v:.0f} µs' for k, v in e.items() if not k.startswith(('load', 'bench'))), e)
    if 'recorder' in report:
        r = report['recorder']
        row('recorder, all topics, no loss', f'{_f(r["max_lossless_msgs_per_s"], 0)} msg/s', r)
    for layout, r in report.get('rig_realtime', {}).items():
        lines += ['', f'Realtime rig, {layout}: {r["duration_s"]:g} s at the configured '
                  f'trigger rate, processes {", ".join(r["processes"])}.', '',
                  '| topic | expected | received | lost |', '|---|---|---|---|']
        for topic, v in r['topics'].items():
            lines.append(f'| {topic} | {v["expected"] if v["expected"] is not None else "–"} '
                         f'| {v["received"]} | {v["lost"] if v["lost"] is not None else "–"} |')
        lines += ['', '| process | CPU [cores] | peak RSS [MiB] |', '|---|---|---|']
        for name, cores in r['cpu_cores'].items():
            lines.append(f'| {name} | {_f(cores)} | {r["peak_rss_mib"][name]:.0f} |')
    if 'startup' in report:
        lines += ['', 'Node start-up: module import in a fresh interpreter (fastest of the '
                  'repeats), the whole interpreter run, peak RSS after the import.', '',
                  '| node | import [s] | interpreter [s] | RSS [MiB] | scipy subpackages |',
                  '|---|---|---|---|---|']
        for name, v in report['startup']['nodes'].items():
            lines.append(f'| {name} | {_f(v["import_s"])} | {_f(v["process_s"])} | '
                         f'{v["rss_mib"]:.0f} | {", ".join(v["scipy"]) or "–"} |')
    return '\n'.join(lines) + '\n'


def _split_rows(split: Mapping[str, Any], row) -> None:
    """Single host → split across two network namespaces (``trackerpose bench --split``)."""
    what = 'rig split over a veth pair (ekf_fusion, mirror_controller on host B)'
    if 'skipped' in split:
        row(what, f'skipped: {split["skipped"]}', split)
        return
    lockstep = split['lockstep']
    for clock in ('realtime', 'lockstep'):
        mode = f'realtime ×{split["real_time_factor"]:g}' if clock == 'realtime' else clock
        for topic in ('/tracker/head/command', '/fusion/odom'):
            single = split[clock]['single_host'].get('latency', {}).get(topic)
            remote = split[clock]['split'].get('latency', {}).get(topic)
            cost = split[clock]['cost_ms'][topic]
            row(f'{what}, {mode}: trigger → {topic} p50 / p99 / max, single host → split',
                f'{_dist(single)} → {_dist(remote)} (cost p50 {_f(cost["p50_ms"])} ms, p99 '
                f'{_f(cost["p99_ms"])} ms)', split)
    row(f'{what}, lockstep: triggers per wall second, single host → split',
        f'{_f(lockstep["single_host"].get("triggers_per_s"), 0)} → '
        f'{_f(lockstep["split"].get("triggers_per_s"), 0)} /s', split)


# Left edge of the latency figure's log axis [ms].
EDGE_MS = 1e-3


def figure(report: Mapping[str, Any], path: Path) -> Path | None:
    """Empirical distribution functions of every latency sample of the run (log time axis)."""
    samples = {k: v for k, v in report.get('_samples', {}).items() if v}
    if not samples:
        return None
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(10.0, 5.2))
    for label, values in samples.items():
        x = np.sort(np.asarray(values, dtype=float))
        y = np.arange(1, x.size + 1) / x.size
        # The listener takes an output before its trigger when it is itself behind: such
        # samples (≤ 1 µs) sit at the left edge of the log axis, and the legend counts them.
        early = int(np.count_nonzero(x < EDGE_MS))
        note = f', {early} ≤ {EDGE_MS * 1e3:g} µs (listener behind)' if early else ''
        ax.step(np.maximum(x, EDGE_MS), y, where='post', label=f'{label} (n={x.size}{note})')
    ax.set_xscale('log')
    ax.set_xlabel('latency [ms]')
    ax.set_ylabel('fraction of messages ≤ latency')
    ax.axhline(0.99, color='grey', lw=0.5, ls=':')
    ax.axhline(0.5, color='grey', lw=0.5, ls=':')
    ax.grid(True, which='both', alpha=0.3)
    ax.set_title('Latency: bare chain (source → 3 forwarders → source), hollow graph and rig '
                 '(outside listener)',
                 fontsize=9)
    ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches='tight')  # the legend below the axes
    plt.close(fig)
    return path

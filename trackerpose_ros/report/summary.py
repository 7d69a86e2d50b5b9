"""The numbers of a run report: errors of each estimate against truth, and a markdown summary."""

from __future__ import annotations

import math

import numpy as np

from trackerpose_ros.report.checks import EXPECTED_FRAMES
from trackerpose_ros.report.extract import QUANTITY, RunData, TopicSummary
from trackerpose_ros.report.series import (
    CHI2_3_DOF_95,
    NS_PER_S,
    Comparison,
    compare,
    consistency,
    lock_fraction,
)

# Position estimates compared with /rig/truth/odom, in report order: raw, compensated, fused.
ESTIMATES = ('spherical', 'measured', 'fused')
UM_PER_M = 1e6
# Display units of quantities not shown in SI.
SCALE = {'pressure': (0.01, 'hPa'), 'humidity': (100.0, '%'), 'voltage': (1e3, 'mV'),
         'current': (1e3, 'mA')}
# Significant digits of the controller effort levels.
EFFORT_DIGITS = 3


def comparisons(run: RunData, tolerance_ns: int = 0) -> dict[str, Comparison]:
    """Each estimate the bag has against the truth (none without ``/rig/truth/odom``)."""
    if not run.has('truth'):
        return {}
    truth = run.series['truth']
    return {key: compare(run.series[key], truth, tolerance_ns)
            for key in ESTIMATES if run.has(key)}


def _s(ns: int | None) -> str:
    return '-' if ns is None else f'{ns / NS_PER_S:.6f}'


def _stamp_span(t: TopicSummary) -> tuple[str, str]:
    """First and last stamp; ``-`` for a topic stamped from several clocks."""
    if t.mixed_clocks:
        return '-', '-'
    return _s(t.first_stamp_ns), _s(t.last_stamp_ns)


def _um(values) -> str:
    return ' / '.join(f'{UM_PER_M * v:.2f}' for v in np.atleast_1d(values))


def _rate(hz: float) -> str:
    return '-' if math.isnan(hz) else f'{hz:.1f}'


def _topic_table(run: RunData) -> list[str]:
    lines = ['| topic | type | count | rate [Hz] | first stamp [s] | last stamp [s] '
             '| receive rate [Hz] |',
             '|---|---|---:|---:|---:|---:|---:|']
    for t in sorted(run.topics, key=lambda t: t.name):
        first, last = _stamp_span(t)
        lines.append(f'| {t.name} | {t.msgtype} | {t.count} | {_rate(t.stamp_rate_hz)} '
                     f'| {first} | {last} '
                     f'| {_rate(t.receive_rate_hz)} |')
    lines.append('')
    lines.append('*rate* and stamps: `header.stamp` (rig time; `-` for types without a header or '
                 'stamps from several clocks, e.g. wall time or 0 among rig-time stamps); '
                 '*receive rate*: the recorder\'s receive times.')
    return lines


def _wrong_frames(run: RunData, topic: str) -> str:
    check = run.checks.frames.get(topic)
    return '-' if check is None else str(check.wrong_count)


def _problems(run: RunData) -> list[str]:
    """The Problems section: wrong frames and troubled nodes; none when all is well."""
    problems = run.checks.problems()
    if not problems:
        return []
    return ['## Problems', '', *(f'- **{p}**' for p in problems), '',
            'Frames are checked against the rig\'s contract (' + ', '.join(
                f'{topic}: `{frame}`' + (f' → `{child}`' if child else '')
                for topic, (frame, child) in EXPECTED_FRAMES.items()) + '); node status is the '
            'last one on /diagnostics; a counter is trouble when > 0 and its name has one of '
            'the words rejected, timeout(s), missed, late, missing, future, duplicate(s), '
            'out_of_order.',
            '']


def _error_table(run: RunData, comps: dict[str, Comparison]) -> list[str]:
    if not comps:
        reason = run.missing.get('truth') if not run.has('truth') else 'no estimate in the bag'
        return [f'No comparison: {reason}.']
    lines = ['| estimate | topic | matched | RMSE [µm] | mean [µm] | max [µm] '
             '| RMSE x / y / z [µm] | bias x / y / z [µm] | unmatched | NaN | wrong frame |',
             '|---|---|---:|---:|---:|---:|---|---|---:|---:|---:|']
    for key, c in comps.items():
        topic = QUANTITY[key].topic
        wrong = _wrong_frames(run, topic)
        if c.stats is None:
            lines.append(f'| {key} | {topic} | 0 | - | - | - | - | - | {c.unmatched} '
                         f'| {c.non_finite} | {wrong} |')
            continue
        s = c.stats
        lines.append(f'| {key} | {topic} | {s.count} | {_um(s.rmse_m)} | {_um(s.mean_m)} '
                     f'| {_um(s.max_m)} | {_um(s.rmse_axes_m)} | {_um(s.bias_m)} '
                     f'| {c.unmatched} | {c.non_finite} | {wrong} |')
    lines.append('')
    lines.append('Errors are estimate − truth at equal stamps; *unmatched*: samples without a '
                 'truth sample at their stamp; *NaN*: matched samples without a value; '
                 '*wrong frame*: messages in another frame than the rig\'s (listed under '
                 'Problems when there are any; `-`: not checked), '
                 f'{_wrong_frames(run, QUANTITY["truth"].topic)} of the truth.')
    return lines


# Estimates that state a position covariance, checked against the truth (report.series.nees).
COVARIANCE_ESTIMATES = ('point_cov', 'fused')


def _consistency_table(run: RunData) -> list[str]:
    if not run.has('truth'):
        return [f'No check: {run.missing.get("truth")}.']
    lines = ['| estimate | topic | matched | mean NEES | within χ²₃ 95 % | max NEES '
             '| worst 1 s: mean NEES (from [s]) |', '|---|---|---:|---:|---:|---:|---|']
    for key in COVARIANCE_ESTIMATES:
        c = consistency(run.series[key], run.series['truth']) if run.has(key) else None
        if c is None:
            lines.append(f'| {key} | {QUANTITY[key].topic} | 0 | - | - | - | - |')
            continue
        lines.append(f'| {key} | {QUANTITY[key].topic} | {c.count} | {c.mean_nees:.2f} '
                     f'| {100 * c.within_95:.1f} % | {c.max_nees:.3g} '
                     f'| {c.worst_window_nees:.2f} ({c.worst_window_start_s:.3f}) |')
    lines.append('')
    lines.append('NEES = eᵀ Σ⁻¹ e of the position error e at equal stamps with the covariance Σ '
                 'the message states (samples with a non-finite or singular one left out). A '
                 f'consistent estimate has mean 3 and 95 % within {CHI2_3_DOF_95:.2f}; more '
                 'means the stated uncertainty is too small (the worst second shows where).')
    return lines


def _spot(run: RunData) -> list[str]:
    if not run.has('centroid'):
        return [f'No spot trace: {run.missing["centroid"]}.']
    c = run.series['centroid']
    x, y, signal = (c.column(n) for n in ('x', 'y', 'signal'))
    locked = np.isfinite(x)
    lines = [f'- lock: {100 * lock_fraction(x):.2f} % of {len(c)} samples']
    if locked.any():
        for name, v in (('x', x[locked]), ('y', y[locked])):
            lines.append(f'- {name}: mean {UM_PER_M * v.mean():.2f} µm, std '
                         f'{UM_PER_M * v.std():.2f} µm, max |{name}| '
                         f'{UM_PER_M * np.abs(v).max():.2f} µm (locked samples)')
    # The offset-corrected signal of a dark PSD scatters around 0: 3 significant digits show it
    # (a fixed 4 decimals printed "min -0.0000").
    lines.append(f'- normalised signal: mean {_sig(float(np.nanmean(signal)), 3)}, '
                 f'min {_sig(float(np.nanmin(signal)), 3)}')
    return lines


def _sig(value: float, digits: int) -> str:
    """``value`` with ``digits`` significant digits in fixed notation: -0.00176 → ``-0.00176``,
    -12.38 → ``-12.4``, 4527.7 → ``4530``."""
    if value == 0 or not math.isfinite(value):
        return f'{value:g}'
    decimals = digits - 1 - math.floor(math.log10(abs(value)))
    return f'{round(value, decimals):.{max(decimals, 0)}f}'


def _levels(run: RunData, keys: tuple[str, ...], rms: bool = False,
            digits: int | None = None) -> list[str]:
    """Mean, min, max (and rms) of each column; ``digits`` significant digits each, or ``%.6g``
    when ``None``."""
    def fmt(v: float) -> str:
        return f'{v:.6g}' if digits is None else _sig(float(v), digits)

    lines = []
    for key in (k for k in keys if run.has(k)):
        q, series = QUANTITY[key], run.series[key]
        factor, unit = SCALE.get(key, (1.0, q.unit))
        for label in series.labels:
            v = series.column(label) * factor
            v = v[np.isfinite(v)]
            if not len(v):
                continue
            name = q.what if len(series.labels) == 1 else f'{q.what}, {label}'
            extra = f', rms {fmt(np.sqrt(np.mean(v ** 2)))} {unit}' if rms else ''
            lines.append(f'- {name}: mean {fmt(v.mean())} {unit}, min {fmt(v.min())} {unit}, '
                         f'max {fmt(v.max())} {unit}{extra} ({len(v)} samples)')
    return lines or ['(none in the bag)']


def markdown(run: RunData, comps: dict[str, Comparison], figures: list[str]) -> str:
    """The report text: bag, problems (if any), topics, errors, spot, effort, environment,
    what is missing."""
    duration = (run.end_ns - run.start_ns) / NS_PER_S
    count = sum(t.count for t in run.topics)
    lines = ['# Rig run report', '',
             f'Bag `{run.path}` ({run.storage_id}): {count} messages on {len(run.topics)} '
             f'topics, receive time {_s(run.start_ns)} … {_s(run.end_ns)} s '
             f'({duration:.3f} s).', '',
             *_problems(run),
             '## Topics', '', *_topic_table(run), '',
             f'## Position error against {QUANTITY["truth"].topic}', '',
             *_error_table(run, comps), '',
             f'## Stated uncertainty against {QUANTITY["truth"].topic}', '',
             *_consistency_table(run), '',
             f'## PSD spot ({QUANTITY["centroid"].topic})', '', *_spot(run), '',
             '## Controller effort', '', *_levels(run, ('voltage', 'current'), rms=True,
                                                digits=EFFORT_DIGITS), '',
             '## Environment', '',
             *_levels(run, ('temperature', 'pressure', 'humidity', 'illuminance')), '']
    if run.missing:
        lines += ['## Not in this bag', '']
        lines += [f'- {key} ({QUANTITY[key].what}): {why}' for key, why in run.missing.items()]
        lines.append('')
    if figures:
        lines += ['## Figures', '', *(f'- [{name}]({name})' for name in figures), '']
    return '\n'.join(lines)

"""The figures of a run report (matplotlib, no pyplot): each draws what the bag has.

A figure is made when the bag has any of its quantities; a panel whose quantity is missing says so.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.report.extract import QUANTITY, XYZ, RunData
from trackerpose_ros.report.series import Comparison
from trackerpose_ros.report.summary import ESTIMATES, SCALE, UM_PER_M

COLOURS = {'truth': 'k', 'measured': 'tab:blue', 'spherical': 'tab:orange',
           'fused': 'tab:green'}
LABELS = {'truth': 'truth', 'measured': 'measured (/tracker/point)',
          'spherical': 'spherical, raw n0 (/tracker/spherical)', 'fused': 'fused (/fusion/odom)'}
_LINE = {'lw': 0.8}
# Estimates whose per-axis error positions.png shows.
AXIS_ERRORS = ('measured', 'fused')


def _gapped(t_s: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t_s`` and ``values`` with a NaN row inserted where samples are missing (a step longer
    than 1.5 times the median), so a line is broken there instead of bridging the gap."""
    steps = np.diff(t_s)
    if not len(steps):
        return t_s, values
    gaps = np.flatnonzero(steps > 1.5 * np.median(steps)) + 1
    return np.insert(t_s, gaps, np.nan), np.insert(values, gaps, np.nan, axis=0)


def _absent(ax, *keys: str) -> None:
    topics = ', '.join(QUANTITY[k].topic for k in keys)
    ax.text(0.5, 0.5, f'no {topics} in this bag', ha='center', va='center',
            transform=ax.transAxes, color='tab:gray')


def _truth_panel(ax, run: RunData, axis: int) -> None:
    if not run.has('truth'):
        _absent(ax, 'truth')
        return
    t, v = _gapped(run.series['truth'].t_s, run.series['truth'].values[:, axis])
    ax.plot(t, v, color=COLOURS['truth'], label=LABELS['truth'], **_LINE)
    ax.set_ylabel(f'truth {XYZ[axis]} [m]')


def _axis_error_panel(ax, comps: dict[str, Comparison], axis: int) -> None:
    """One component of ``estimate − truth`` [µm] of the estimates in :data:`AXIS_ERRORS`."""
    drawn = False
    for key in AXIS_ERRORS:
        c = comps.get(key)
        if c is not None and c.stats is not None:
            t, v = _gapped(c.t_s, c.error_m[:, axis])
            ax.plot(t, UM_PER_M * v, color=COLOURS[key], label=f'{key} − truth', **_LINE)
            drawn = True
    if not drawn:
        ax.text(0.5, 0.5, 'no measured or fused sample matches a truth stamp', ha='center',
                va='center', transform=ax.transAxes, color='tab:gray')
    ax.set_ylabel(f'error {XYZ[axis]} [µm]')


def _error_panel(ax, comps: dict[str, Comparison]) -> None:
    drawn = False
    for key, c in comps.items():
        if c.stats is not None:
            t, norm = _gapped(c.t_s, c.norm_m)
            ax.plot(t, UM_PER_M * norm, color=COLOURS[key],
                    label=f'{key}: RMSE {UM_PER_M * c.stats.rmse_m:.1f} µm', **_LINE)
            drawn = True
    if not drawn:
        ax.text(0.5, 0.5, 'no estimate sample matches a truth stamp', ha='center',
                va='center', transform=ax.transAxes, color='tab:gray')
        return
    ax.set_ylabel('|estimate − truth| [µm]')
    ax.legend(fontsize=7)


def _histogram_panel(ax, comps: dict[str, Comparison]) -> None:
    for key, c in comps.items():
        if c.stats is not None:
            ax.hist(UM_PER_M * c.norm_m, bins=50, histtype='step', color=COLOURS[key],
                    label=key)
    ax.set_xlabel('|estimate − truth| [µm]')
    ax.set_ylabel('samples')
    ax.legend(fontsize=7)


def _spot_panel(ax, run: RunData) -> None:
    if not run.has('centroid'):
        _absent(ax, 'centroid')
        return
    c = run.series['centroid']
    for label, colour in (('x', 'tab:blue'), ('y', 'tab:red')):
        ax.plot(c.t_s, UM_PER_M * c.column(label), color=colour, label=f'spot {label}',
                **_LINE)
    unlocked = ~np.isfinite(c.column('x'))
    if unlocked.any():
        ax.fill_between(c.t_s, 0, 1, where=unlocked, step='mid', color='tab:gray', alpha=0.3,
                        transform=ax.get_xaxis_transform(), label='no lock')
    ax.set_ylabel('PSD spot [µm]')
    ax.legend(fontsize=7)


def _signal_panel(ax, run: RunData) -> None:
    if not run.has('centroid'):
        _absent(ax, 'centroid')
        return
    c = run.series['centroid']
    ax.plot(c.t_s, c.column('signal'), color='tab:purple', label='normalised signal', **_LINE)
    ax.step(c.t_s, np.isfinite(c.column('x')).astype(float), where='mid', color='k',
            label='lock (1 = locked)', **_LINE)
    ax.set_ylabel('signal, lock')
    ax.legend(fontsize=7)


def _axes_panel(ax, run: RunData, key: str) -> None:
    if not run.has(key):
        _absent(ax, key)
        return
    s, q = run.series[key], QUANTITY[key]
    factor, unit = SCALE.get(key, (1.0, q.unit))
    for label, colour in zip(s.labels, ('tab:blue', 'tab:red'), strict=False):
        ax.plot(s.t_s, factor * s.column(label), color=colour, label=label, **_LINE)
    ax.set_ylabel(f'{q.what} [{unit}]')
    ax.legend(fontsize=7)


def _environment_panel(ax, run: RunData, key: str) -> None:
    if not run.has(key):
        _absent(ax, key)
        return
    s, q = run.series[key], QUANTITY[key]
    factor, unit = SCALE.get(key, (1.0, q.unit))
    ax.plot(s.t_s, factor * s.values[:, 0], color='tab:blue', marker='.', ms=3, **_LINE)
    ax.set_ylabel(f'{key} [{unit}]')


def _figure(rows: int, cols: int, title: str, height_in: float = 2.2,
            sharex: bool | None = None) -> tuple[Figure, list]:
    """Panels in row order; they share the x axis (rig time) when ``sharex``, by default when
    there is one column."""
    fig = Figure(figsize=(9.0, height_in * rows), layout='constrained')
    share = cols == 1 if sharex is None else sharex
    axes = list(np.atleast_1d(fig.subplots(rows, cols, squeeze=False, sharex=share)).ravel())
    fig.suptitle(title, fontsize=10)
    return fig, axes


def _last_x_label(axes: list) -> None:
    axes[-1].set_xlabel('rig time [s]')


def positions(run: RunData, comps: dict[str, Comparison]) -> Figure | None:
    """Left: truth x, y, z [m]; right: measured − truth and fused − truth per axis [µm]."""
    if not any(run.has(k) for k in ('truth', *ESTIMATES)):
        return None
    fig, axes = _figure(3, 2, 'SMR position in tracker: truth [m] and estimate − truth [µm]',
                        sharex=True)
    for axis in range(3):
        _truth_panel(axes[2 * axis], run, axis)
        _axis_error_panel(axes[2 * axis + 1], comps, axis)
    if axes[1].get_lines():
        axes[1].legend(fontsize=7)
    for ax in axes[-2:]:
        ax.set_xlabel('rig time [s]')
    return fig


def errors(run: RunData, comps: dict[str, Comparison]) -> Figure | None:
    """Top: |estimate − truth| over rig time; bottom: its histogram (independent x axes)."""
    if not comps:
        return None
    fig, axes = _figure(2, 1, 'Position error against /rig/truth/odom (matched by stamp)',
                        height_in=2.8, sharex=False)
    _error_panel(axes[0], comps)
    axes[0].set_xlabel('rig time [s]')
    _histogram_panel(axes[1], comps)
    return fig


def spot(run: RunData, comps: dict[str, Comparison]) -> Figure | None:
    if not run.has('centroid'):
        return None
    fig, axes = _figure(2, 1, 'PSD spot trace (/psd/centroid)')
    _spot_panel(axes[0], run)
    _signal_panel(axes[1], run)
    _last_x_label(axes)
    return fig


def effort(run: RunData, comps: dict[str, Comparison]) -> Figure | None:
    if not run.has('voltage') and not run.has('current'):
        return None
    fig, axes = _figure(2, 1, 'Controller effort: head command voltages and motor currents')
    _axes_panel(axes[0], run, 'voltage')
    _axes_panel(axes[1], run, 'current')
    _last_x_label(axes)
    return fig


ENVIRONMENT = ('temperature', 'pressure', 'humidity', 'illuminance')


def environment(run: RunData, comps: dict[str, Comparison]) -> Figure | None:
    if not any(run.has(k) for k in ENVIRONMENT):
        return None
    fig, axes = _figure(4, 1, 'Environment (/env/*)', height_in=1.6)
    for key, ax in zip(ENVIRONMENT, axes, strict=True):
        _environment_panel(ax, run, key)
    _last_x_label(axes)
    return fig


def overview(run: RunData, comps: dict[str, Comparison]) -> Figure:
    """Four panels: position error, spot trace, motor current, temperature."""
    fig, axes = _figure(2, 2, f'Rig run {run.path.name}', height_in=2.6)
    if comps:
        _error_panel(axes[0], comps)
    else:
        _absent(axes[0], 'truth')
    _spot_panel(axes[1], run)
    _axes_panel(axes[2], run, 'current')
    _environment_panel(axes[3], run, 'temperature')
    for ax in axes:
        ax.set_xlabel('rig time [s]')
    return fig


FIGURES: dict[str, Callable[[RunData, dict[str, Comparison]], Figure | None]] = {
    'overview': overview, 'positions': positions, 'errors': errors, 'spot': spot,
    'effort': effort, 'environment': environment}

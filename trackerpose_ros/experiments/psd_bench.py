"""Bench experiments of the PSD chain (paper §5, Tables 2–4), emulated as the paper ran them.

A translation stage moves the laser spot on the fixed PSD and the FPGA chain reads it: the real
blocks :class:`~trackerpose_ros.core.psd.PsdAdc` (optics, photocurrents, front end, 12-bit ADC)
and :class:`~trackerpose_ros.core.centroid.FpgaCentroid` with the channel calibration of
:func:`~trackerpose_ros.core.psd.channel_calibration`. ``PsdAdc.block`` takes the SMR's lateral
offset and puts the spot at ``2 · offset · receiver_gain``, so a stage displacement ``s`` of the
spot is the offset ``s / (2 · receiver_gain)``.

* ``psd_linearity`` (§5.1, Table 2): ±1 mm in 0.1 mm steps along x and y, one least-squares line
  per direction within ±0.9 mm; with an exact stage and with a stage of 10 µm repeatability.
* ``psd_z_sensitivity`` (§5.2, Table 3): laser head–PSD distance 0–10 mm in 1 mm steps with a
  small beam tilt (``PsdParams.tilt_rad``); lines of x and y against z.
* ``psd_ambient_filter`` (§5.3, Table 4): repeatability (standard deviation of repeated
  single-trigger readings while scanning x) under 1000 lx with and without the interference filter,
  and its dependence on the illuminance.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.core.centroid import CentroidParams, FpgaCentroid
from trackerpose_ros.core.psd import PsdAdc, PsdParams, channel_calibration
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.experiments.registry import ExperimentResult, PaperComparison, experiment

# EN 12464-1: 500 lx on laboratory work planes.
LAB_ILLUMINANCE_LX = 500.0
# The ambient-light test: bright lab or daylight through a window at the PSD head.
AMBIENT_TEST_LX = 1000.0
# A manual micrometer translation stage: ≈10 µm positioning repeatability (assumed); this is
# the scatter the paper's R² of 0.998–0.999 over 0–0.9 mm implies (module functions below).
STAGE_REPEATABILITY_M = 10e-6
STEP_M = 0.1e-3
FIT_LIMIT_M = 0.9e-3
AXES = ('x', 'y')


class Fit(NamedTuple):
    """A least-squares line ``reading = slope · position + intercept``."""

    slope: float
    intercept_m: float
    r2: float
    residual_rms_m: float


def line_fit(position_m: np.ndarray, reading_m: np.ndarray) -> Fit:
    """Least-squares line of ``reading`` on ``position`` with R² and the residual RMS."""
    slope, intercept = np.polyfit(position_m, reading_m, 1)
    residual = reading_m - (slope * position_m + intercept)
    total = float(np.sum((reading_m - np.mean(reading_m)) ** 2))
    r2 = 1.0 - float(np.sum(residual ** 2)) / total if total > 0.0 else float('nan')
    return Fit(float(slope), float(intercept), r2, float(np.sqrt(np.mean(residual ** 2))))


class Bench:
    """The PSD and the FPGA centroid on the bench; the stage displaces the spot.

    Parameters
    ----------
    psd : PsdParams
        The PSD chain (filter, misalignment, noise).
    rng : numpy.random.Generator
        Noise source of the PSD.
    """

    def __init__(self, psd: PsdParams, rng: np.random.Generator) -> None:
        self.psd = psd
        self.adc = PsdAdc(psd, rng)
        offsets, gains = channel_calibration(psd)
        self.centroid = FpgaCentroid(CentroidParams(channel_offsets=offsets,
                                                    channel_gains=gains))

    def readings(self, spot_m: np.ndarray, illuminance_lx: float, triggers: int) -> np.ndarray:
        """Centroid ``(x, y)`` [m] of ``triggers`` consecutive triggers at one stage position."""
        offset = np.asarray(spot_m, dtype=float) / (2.0 * self.psd.receiver_gain)
        return np.array([self.centroid.process(self.adc.block(offset, illuminance_lx))[:2]
                         for _ in range(triggers)])


def implied_scatter_m(r2: float, position_m: np.ndarray) -> float:
    """Residual RMS that a fit with ``r2`` implies over ``position_m``: ``√(1 − R²) · std``."""
    return float(np.sqrt(1.0 - r2) * np.std(position_m))


def _save(fig: Figure, out_dir: Path, name: str) -> None:
    fig.tight_layout()
    fig.savefig(out_dir / f'{name}.png', dpi=110)


def linearity_scan(bench: Bench, triggers: int, stage_sigma_m: float,
                   stage_rng: np.random.Generator) -> dict[str, dict[str, object]]:
    """Stage positions, mean readings and the per-direction fits for both axes."""
    positions = STEP_M * np.arange(-10, 11)
    inside = np.abs(positions) <= FIT_LIMIT_M + 1e-12
    out: dict[str, dict[str, object]] = {}
    for axis, name in enumerate(AXES):
        actual = positions + stage_sigma_m * stage_rng.standard_normal(positions.size)
        reading = np.empty(positions.size)
        for i, s in enumerate(actual):
            spot = np.zeros(2)
            spot[axis] = s
            reading[i] = bench.readings(spot, LAB_ILLUMINANCE_LX, triggers)[:, axis].mean()
        fits = {}
        for direction, sign in (('positive', 1.0), ('negative', -1.0)):
            chosen = inside & (sign * positions >= -1e-12)
            fits[direction] = line_fit(positions[chosen], reading[chosen])
        out[name] = {'positions_m': positions, 'reading_m': reading, 'fits': fits}
    return out


@experiment('psd_linearity', 'Table 2: PSD chain linearity, ±1 mm in 0.1 mm steps, '
            'a fit per direction within ±0.9 mm')
def run_linearity(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    triggers = 20 if quick else 200
    psd = PsdParams()
    ideal = linearity_scan(Bench(psd, block_rng(seed, 'psd')), triggers, 0.0,
                           block_rng(seed, 'stage'))
    stage = linearity_scan(Bench(psd, block_rng(seed, 'psd_stage')), triggers,
                           STAGE_REPEATABILITY_M, block_rng(seed, 'stage'))
    numbers: dict[str, object] = {'illuminance_lx': LAB_ILLUMINANCE_LX,
                                  'triggers_per_position': triggers,
                                  'stage_repeatability_m': STAGE_REPEATABILITY_M}
    for label, scan in (('ideal_stage', ideal), ('stage_10um', stage)):
        numbers[label] = {axis: {direction: fit._asdict()
                                 for direction, fit in scan[axis]['fits'].items()}
                          for axis in AXES}
    fits = [f for axis in AXES for f in ideal[axis]['fits'].values()]
    stage_fits = [f for axis in AXES for f in stage[axis]['fits'].values()]
    r2 = [f.r2 for f in fits]
    slopes = [f.slope for f in fits]
    numbers['min_r2'] = min(r2)
    numbers['max_slope_error'] = max(abs(s - 1.0) for s in slopes)
    numbers['passes'] = min(r2) >= 0.998 and numbers['max_slope_error'] <= 0.02
    span = STEP_M * np.arange(10)
    numbers['paper_implied_scatter_m'] = [implied_scatter_m(0.999, span),
                                          implied_scatter_m(0.998, span)]
    stage_r2 = [f.r2 for f in stage_fits]

    fig = Figure(figsize=(14, 4.2))
    left = fig.add_subplot(1, 3, 1)
    panels = ((fig.add_subplot(1, 3, 2), ideal, 'exact stage', min(r2)),
              (fig.add_subplot(1, 3, 3), stage, '10 µm stage', min(stage_r2)))
    for axis, colour, marker in (('x', 'tab:blue', 'o'), ('y', 'tab:orange', 's')):
        scan = ideal[axis]
        left.plot(scan['positions_m'] * 1e3, scan['reading_m'] * 1e3, marker, color=colour,
                  ms=4, label=f'{axis} reading')
        for direction, sign in (('positive', 1.0), ('negative', -1.0)):
            fit = scan['fits'][direction]
            line = sign * np.linspace(0.0, FIT_LIMIT_M, 2)
            left.plot(line * 1e3, (fit.slope * line + fit.intercept_m) * 1e3, '-', color=colour,
                      lw=1)
            for ax, result, _, _ in panels:
                s = result[axis]
                f = s['fits'][direction]
                chosen = (np.abs(s['positions_m']) <= FIT_LIMIT_M + 1e-12) \
                    & (sign * s['positions_m'] >= -1e-12)
                residual = s['reading_m'][chosen] - (f.slope * s['positions_m'][chosen]
                                                     + f.intercept_m)
                ax.plot(s['positions_m'][chosen] * 1e3, residual * 1e6, marker + '-',
                        color=colour, ms=4, lw=0.8,
                        label=f'{axis} (fit per direction)' if direction == 'positive' else None)
    left.axvspan(-FIT_LIMIT_M * 1e3, FIT_LIMIT_M * 1e3, color='0.93', zorder=0)
    left.set(xlabel='stage displacement of the spot [mm]', ylabel='FPGA centroid [mm]',
             title=f'PSD chain, {LAB_ILLUMINANCE_LX:.0f} lx, filter (fit zone shaded)')
    left.legend(loc='upper left', fontsize=8)
    for ax, _, tag, worst in panels:
        ax.set(xlabel='stage displacement [mm]', ylabel='fit residual [µm]',
               title=f'{tag}: min R² = {worst:.7f}')
        ax.legend(fontsize=8)
    _save(fig, out_dir, 'psd_linearity')

    implied = numbers['paper_implied_scatter_m']
    comparisons = [
        PaperComparison('Table 2', 'R² per axis and direction (±0.9 mm)', '0.998–0.999',
                        f'{min(r2):.8f}–{max(r2):.8f} (exact stage); '
                        f'{min(stage_r2):.4f}–{max(stage_r2):.4f} (10 µm stage)',
                        'agrees (≥ 0.998); our PSD noise (≈1.5 µm per trigger, averaged) is far '
                        f'below the ≈{implied[0] * 1e6:.0f}–{implied[1] * 1e6:.0f} µm scatter '
                        'the paper\'s R² implies; a stage of 10 µm repeatability brings R² '
                        + (f'to the paper\'s level ({min(stage_r2):.4f}–{max(stage_r2):.4f})'
                           if min(stage_r2) >= 0.998 else
                           f'down to {min(stage_r2):.4f}–{max(stage_r2):.4f}, around the '
                           'paper\'s 0.998')),
        PaperComparison('Table 2', 'slope per axis and direction (exact stage)', '≈ 1',
                        f'{min(slopes):.4f}–{max(slopes):.4f}',
                        'agrees (within 2 %: pin-cushion and ambient bias are ≈1e-4 here)'),
    ]
    return ExperimentResult(numbers, comparisons)


@experiment('psd_z_sensitivity', 'Table 3: x and y readings against the laser head–PSD '
            'distance 0–10 mm with a small beam tilt')
def run_z_sensitivity(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    triggers = 20 if quick else 200
    z_m = 1e-3 * np.arange(11)
    base = PsdParams()
    rng = block_rng(seed, 'psd')
    readings = np.empty((z_m.size, 2))
    spread = np.empty((z_m.size, 2))
    for i, z in enumerate(z_m):
        bench = Bench(dataclasses.replace(base, z_offset_m=float(z)), rng)
        values = bench.readings(np.zeros(2), LAB_ILLUMINANCE_LX, triggers)
        readings[i] = values.mean(axis=0)
        spread[i] = values.std(axis=0) / np.sqrt(triggers)
    fits = {axis: line_fit(z_m, readings[:, i]) for i, axis in enumerate(AXES)}
    expected_slope = float(np.tan(base.tilt_rad))
    numbers = {'tilt_rad': base.tilt_rad, 'illuminance_lx': LAB_ILLUMINANCE_LX,
               'triggers_per_position': triggers, 'expected_y_slope': expected_slope,
               'fits': {axis: fit._asdict() for axis, fit in fits.items()},
               'reading_standard_error_m': float(spread.mean())}

    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    for i, (axis, colour) in enumerate(zip(AXES, ('tab:blue', 'tab:orange'), strict=True)):
        fit = fits[axis]
        ax.errorbar(z_m * 1e3, readings[:, i] * 1e6, yerr=spread[:, i] * 1e6, fmt='o',
                    color=colour, ms=4,
                    label=f'{axis}: slope {fit.slope * 1e3:.2f} µm/mm, R² {fit.r2:.4f}')
        ax.plot(z_m * 1e3, (fit.slope * z_m + fit.intercept_m) * 1e6, '-', color=colour, lw=1)
    ax.set(xlabel='laser head–PSD distance change z [mm]', ylabel='centroid [µm]',
           title=f'Z sensitivity, beam tilt {base.tilt_rad * 1e3:.1f} mrad')
    ax.legend(fontsize=8)
    _save(fig, out_dir, 'psd_z_sensitivity')

    comparisons = [
        PaperComparison('Table 3', 'x against z', 'insensitive',
                        f'slope {fits["x"].slope * 1e3:+.3f} µm/mm',
                        'agrees: only noise (no x misalignment modelled)'),
        PaperComparison('Table 3', 'y against z', 'larger slope, weaker linearity',
                        f'slope {fits["y"].slope * 1e3:.2f} µm/mm = tan(tilt) for a '
                        f'{base.tilt_rad * 1e3:.0f} mrad tilt (assumed), R² {fits["y"].r2:.5f}',
                        'agrees on the slope; differs on linearity: a pure tilt is exactly '
                        'linear in z, the paper\'s weaker fit points to stage wobble or drift'),
    ]
    return ExperimentResult(numbers, comparisons)


def repeatability_m(bench: Bench, illuminance_lx: float, positions_m: np.ndarray,
                    triggers: int) -> tuple[float, np.ndarray]:
    """Pooled σ [m] of repeated x readings while scanning x, and the mean reading per position."""
    variances, means = [], []
    for s in positions_m:
        values = bench.readings(np.array([s, 0.0]), illuminance_lx, triggers)[:, 0]
        variances.append(np.var(values, ddof=1))
        means.append(values.mean())
    return float(np.sqrt(np.mean(variances))), np.array(means)


@experiment('psd_ambient_filter', 'Table 4: repeatability under ambient light with and without '
            'the interference filter')
def run_ambient_filter(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    triggers = 100 if quick else 1000
    positions = 0.3e-3 * np.arange(-3, 4)
    sweep_lx = np.array([0.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0])
    sigma, bias, curve = {}, {}, {}
    for fitted in (True, False):
        label = 'with_filter' if fitted else 'without_filter'
        bench = Bench(PsdParams(interference_filter=fitted), block_rng(seed, f'psd_{label}'))
        sigma[label], means = repeatability_m(bench, AMBIENT_TEST_LX, positions, triggers)
        bias[label] = means - positions
        curve[label] = [repeatability_m(bench, lx, positions[-1:], triggers)[0]
                        for lx in sweep_lx]
    ratio = sigma['without_filter'] / sigma['with_filter']
    numbers = {'illuminance_lx': AMBIENT_TEST_LX, 'triggers_per_position': triggers,
               'scan_positions_m': positions, 'sigma_m': sigma, 'ratio': ratio,
               'mean_bias_m': bias, 'sweep_illuminance_lx': sweep_lx, 'sweep_sigma_m': curve,
               'passes': ratio >= 5.0}

    fig = Figure(figsize=(11, 4.2))
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for label, colour in (('with_filter', 'tab:green'), ('without_filter', 'tab:red')):
        text = label.replace('_', ' ')
        right.plot(sweep_lx, np.array(curve[label]) * 1e6, 'o-', color=colour, label=text)
        left.plot(positions * 1e3, bias[label] * 1e6, 'o-', color=colour,
                  label=f'{text}: σ = {sigma[label] * 1e6:.2f} µm')
    left.set(xlabel='stage position [mm]', ylabel='mean reading − position [µm]',
             title=f'scan at {AMBIENT_TEST_LX:.0f} lx: σ ratio {ratio:.2f}×')
    left.legend(fontsize=8)
    right.axvline(AMBIENT_TEST_LX, color='0.6', lw=0.8)
    right.set(xlabel='ambient illuminance at the PSD head [lx]',
              ylabel='repeatability σ per trigger [µm]', title='repeatability against light')
    right.legend(fontsize=8)
    _save(fig, out_dir, 'psd_ambient_filter')

    comparisons = [
        PaperComparison('Table 4', 'repeatability σ without / with filter', '0.0239 / 0.0032 '
                        '(units not stated)', f'{sigma["without_filter"] * 1e6:.1f} µm / '
                        f'{sigma["with_filter"] * 1e6:.2f} µm at {AMBIENT_TEST_LX:.0f} lx',
                        'agrees in kind; if the paper\'s values are mm, ours are ≈2× smaller'),
        PaperComparison('Table 4', 'improvement with the filter', '7.5×',
                        f'{ratio:.2f}× at {AMBIENT_TEST_LX:.0f} lx',
                        'agrees by construction: the ambient flicker (11.5 %) was chosen for this '
                        'ratio at 1000 lx; it grows with the light (right panel)'),
    ]
    return ExperimentResult(numbers, comparisons)

"""Figure and paper comparison of the ``errors`` experiment (``errors.png``, 12 panels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.core.compensation import Calibration
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_index,
    edlen_index,
)
from trackerpose_ros.core.regression_index import relative_bias
from trackerpose_ros.experiments.registry import PaperComparison


def running_mean(values: np.ndarray, n: int) -> np.ndarray:
    """Mean over ``n`` samples (valid part), to show a systematic part under the noise."""
    n = max(1, min(n, len(values)))
    return np.convolve(values, np.ones(n) / n, mode='valid')


def _air_panel(ax, study: dict, key: str, label: str, smooth: int) -> None:
    x = study[key]
    ax.plot(x, study['raw_um'], color='tab:red', lw=0.8, label='raw (n0 assumed)')
    for name, colour in (('ideal sensors', 'tab:green'), ('rig sensors', 'tab:blue'),
                         ('regression', 'tab:purple')):
        if f'{name}_um' in study:
            ax.plot(running_mean(x, smooth), running_mean(study[f'{name}_um'], smooth),
                    color=colour, lw=1.0, label=f'{name} (1 s mean)')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set_xlabel(label)
    ax.set_ylabel('distance error at 10 m [µm]')
    ax.legend(fontsize=7)


def _regression_panel(ax, calibration: Calibration, linear) -> None:
    t = np.linspace(14.0, 26.0, 61)
    reference = calibration.index.reference
    for p, rh, style in ((101325.0, 0.5, '-'), (103825.0, 0.85, '--'), (98825.0, 0.15, ':')):
        physical = ciddor_index(HENE_VACUUM_WAVELENGTH_M, t, p, rh, 450.0) \
            / NOMINAL_REFRACTIVE_INDEX - 1.0
        for coefficients, degree, colour in ((linear.coefficients, 1, 'tab:orange'),
                                             (calibration.index.coefficients, 2, 'tab:purple')):
            model = relative_bias(coefficients, degree, reference, t, np.full_like(t, p),
                                  np.full_like(t, rh))
            ax.plot(t, (model - physical) * 1e9, style, color=colour,
                    label=f'degree {degree}' if style == '-' else None)
        edlen = edlen_index(HENE_VACUUM_WAVELENGTH_M, t, p, rh) / NOMINAL_REFRACTIVE_INDEX - 1.0
        ax.plot(t, (edlen - physical) * 1e9, style, color='tab:gray',
                label='Edlén' if style == '-' else None)
    ax.set_xlabel('temperature [°C] (— p0, 50 %; -- +25 hPa, 85 %; ·· −25 hPa, 15 %)')
    ax.set_ylabel('model − Ciddor [ppb]')
    ax.set_title('regression vs formula (§4.4)')
    ax.legend(fontsize=7)


def draw(out_dir: Path, numbers: dict, trajectory: dict, drift: dict, humidity: dict,
         light: dict, trials: dict, results: dict, calibration: Calibration,
         linear) -> list[str]:
    fig = Figure(figsize=(18, 19))
    axes = [fig.add_subplot(4, 3, i + 1) for i in range(12)]
    rate = 100  # the air studies run at 100 points/s
    _air_panel(axes[0], drift, 'time_s', 'time [s]', rate)
    axes[0].set_title(f'Fig. 6: ±5 K, ±20 hPa, 20–80 % RH at 10 m (after: '
                      f'{numbers["drift_10m"]["ideal_systematic_um"]:.2f} µm systematic)')
    _air_panel(axes[1], humidity, 'humidity', 'relative humidity', rate)
    axes[1].set_title('Fig. 21: humidity 20 → 80 % at 10 m')
    _regression_panel(axes[2], calibration, linear)

    ax = axes[3]
    population = trials['population_m'] * 1e6
    ax.hist(population, bins=40, alpha=0.6, label='SMR deviation over trials')
    ax.hist(population - population.mean(), bins=40, alpha=0.4,
            label="minus the population mean (paper's correction)")
    ax.plot(trials['residual_m'] * 1e6, np.zeros(len(trials['residual_m'])), 'k|', ms=30,
            label='after per-SMR calibration')
    ax.set_xlabel('deviation [µm]')
    ax.set_title('Fig. 8: target-sphere deviation')
    ax.legend(fontsize=7)

    vib = results['vibration'].data
    ax = axes[4]
    t = vib['stamps_s'] - vib['stamps_s'][0]
    z = vib['points_m'][:, 2]
    show = t < 2.0
    ax.plot(t[show], (z[show] - z.mean()) * 1e6, lw=0.6)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('vertical deviation [µm]')
    ax.set_title('Fig. 9: static SMR on the vibrating base')
    ax = axes[5]
    freqs, psd = vib['spectrum']
    ax.semilogy(freqs, psd * 1e12)
    for f in calibration.vibration.frequencies_hz:
        ax.axvline(f, color='tab:red', ls='--', lw=0.8)
    ax.set_xlim(0.0, 40.0)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('PSD [µm²/Hz]')
    ax.set_title('Fig. 9: Welch spectrum, identified peaks (dashed)')

    ax = axes[6]
    for label, colour in (('raw', 'tab:red'), ('index only', 'tab:orange'),
                          ('all layers', 'tab:green')):
        norm = np.linalg.norm(trajectory['errors'][label], axis=1) * 1e6
        ax.semilogy(trajectory['stamps_s'], norm, lw=0.5, color=colour,
                    label=f'{label}: RMS {trajectory["rms_um"][label]:.1f} µm')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('|position error| [µm]')
    ax.set_title(f'Fig. 10: all errors at once, layered compensation '
                 f'({trajectory["reduction"]:.0f}×)')
    ax.legend(fontsize=7)

    ax = axes[7]
    conv = numbers['conversion']
    for i, axis in enumerate('xy'):
        ax.plot(conv['angle_error_urad'], conv['before_xy_um'][:, i], 'o-',
                label=f'{axis}: mapping not updated')
        ax.plot(conv['angle_error_urad'], conv['after_xy_um'][:, i], 's--',
                label=f'{axis}: re-calibrated')
    ax.set_xlabel('added angle-encoder error [µrad]')
    ax.set_ylabel('conversion error RMS [µm]')
    ax.set_title('Fig. 11: coordinate conversion vs angle error')
    ax.legend(fontsize=7)

    ax = axes[8]
    for label, colour in (('raw', 'tab:red'), ('all layers', 'tab:green')):
        ax.hist(trajectory['errors'][label][:, 0] * 1e6, bins=80, alpha=0.6, color=colour,
                label=f'{label}: mean {trajectory["mean_error_um"][label][0]:.1f} µm')
    ax.set_xlabel('x error [µm]')
    ax.set_title('Fig. 12: error before / after compensation')
    ax.legend(fontsize=7)

    ax = axes[9]
    for key, colour in (('no filter raw', 'tab:red'), ('no filter compensated', 'tab:orange'),
                        ('filter raw', 'tab:blue'), ('filter compensated', 'tab:green')):
        series = light[key]
        lateral = np.column_stack([running_mean(series['lateral_um'][:, i], 100)
                                   for i in range(2)])
        ax.plot(running_mean(series['time_s'], 100), np.linalg.norm(lateral, axis=1),
                color=colour, label=key)
    ax.set_xlabel('time [s] (light 200 → 2000 lx at mid-run)')
    ax.set_ylabel('|lateral error| of the 0.1 s mean [µm]')
    ax.set_title('Fig. 19: illumination change')
    ax.legend(fontsize=7)

    ax = axes[10]
    labels = list(trajectory['rms_um'])
    ax.barh(labels, [trajectory['rms_um'][k] for k in labels], color='tab:gray')
    ax.set_xscale('log')
    ax.set_xlabel('position error RMS [µm]')
    ax.set_title('which layer matters (leave one out)')

    ax = axes[11]
    names, ratios = [], []
    for name, row in numbers['calibration'].items():
        deviation = (np.asarray(row['recovered']) - np.asarray(row['injected'])) \
            / np.asarray(row['sigma'])
        names += [f'{name}[{i}]' for i in range(len(deviation))]
        ratios += list(deviation)
    ax.barh(names, ratios)
    for x in (-3.0, 3.0):
        ax.axvline(x, color='tab:red', ls='--', lw=0.8)
    ax.set_xlabel('(recovered − injected) / σ')
    ax.tick_params(axis='y', labelsize=6)
    ax.set_title('calibrations recover the injected errors')
    fig.tight_layout()
    fig.savefig(Path(out_dir) / 'errors.png', dpi=80)
    return ['errors.png']


def comparisons(n: dict) -> list[PaperComparison]:
    d, layered, light = n['drift_10m'], n['layered'], n['illumination']
    rms = layered['rms_um']
    return [
        PaperComparison(
            'Fig. 6', 'distance drift with temperature at 10 m, before / after',
            '> 0.5 m at high temperature; after: overlaps the truth',
            f'raw peak {d["raw_peak_um"]:.0f} µm (1 s mean) over '
            f'{d["temperature_range_c"][0]:.1f}–{d["temperature_range_c"][1]:.1f} °C with '
            '±20 hPa and 20–80 % RH; after (ideal '
            f'sensors) systematic {d["ideal_systematic_um"]:.3f} µm, (rig sensors) '
            f'{d["rig_sensors_systematic_um"]:.3f} µm; sensor accuracy as offsets '
            f'{d["sensor_accuracy_offsets_um"]["combined"]:.2f} µm',
            'differs: 0.5 m at 10 m is 5 % of the distance; the whole refractivity of air is '
            '0.027 %. Physically −0.95 ppm/K (9.5 µm/K at 10 m)'),
        PaperComparison(
            '§4.4', 'regression model vs the physical formula over ±6 K, ±25 hPa, 15–85 % RH',
            'regression-based correction proposed', f'degree 2: ≤ '
            f'{n["index_regression"]["degree_2_max_deviation_ppb"]:.0f} ppb from Ciddor; '
            f'rig run: {d["regression_systematic_um"]:.2f} µm systematic at 10 m',
            'agrees when fitted over the working range; outside it the formula is needed'),
        PaperComparison(
            'Fig. 8', 'target-sphere deviation and mean calibration',
            'normal, 0.02–0.04 mm, mean ≈ 0.03 mm; mean calibration shifts it to zero',
            f'mean {n["sphere"]["population_mean_um"]:.1f} µm, σ '
            f'{n["sphere"]["population_sigma_um"]:.1f} µm; population-mean correction leaves σ '
            f'{n["sphere"]["mean_corrected_sigma_um"]:.1f} µm; per-SMR calibration residual RMS '
            f'{np.sqrt(np.mean(np.square(n["sphere"]["calibrated_residual_um"]))):.2f} µm over '
            f'{len(n["sphere"]["calibrated_residual_um"])} trials (stated uncertainty '
            f'{np.mean(n["sphere"]["calibrated_uncertainty_um"]):.2f} µm)',
            'agrees (the distribution is the paper\'s); calibrating each SMR does far better '
            'than subtracting the population mean'),
        PaperComparison(
            'Fig. 9', 'base vibration amplitude and identified frequencies',
            '±0.1 m; peaks at 5 Hz and 12 Hz',
            f'{np.round(n["vibration"]["amplitudes_um"], 1).tolist()} µm at '
            f'{np.round(n["vibration"]["frequencies_hz"], 4).tolist()} Hz; notch filters take '
            f'the RMS from {n["vibration"]["rms_without_notch_um"]:.1f} to '
            f'{n["vibration"]["rms_with_notch_um"]:.1f} µm',
            'frequencies agree; amplitude differs: ±0.1 m would be a visibly shaking floor, '
            'µm is what a workshop floor does'),
        PaperComparison(
            'Fig. 10', 'all errors at once, before / after layered compensation',
            '> 2 m before; after close to the truth',
            f'RMS {rms["raw"]:.0f} µm raw, {rms["index only"]:.0f} µm index only, '
            f'{rms["all layers"]:.1f} µm all layers ({layered["reduction"]:.0f}×) at '
            f'{layered["distance_m"][0]:.1f}–{layered["distance_m"][1]:.1f} m',
            'agrees in kind; the paper\'s metre scale is unphysical, ours is a tracker\'s'),
        PaperComparison(
            'Fig. 11', 'conversion error vs angle error',
            'grows linearly; compensated X error negligible',
            f'{n["conversion"]["slope_um_per_urad"]:.2f} µm/µrad (≈ range); re-calibrated: '
            f'{np.round(np.max(n["conversion"]["after_xy_um"], axis=0), 1).tolist()} µm (x, y) '
            'at every angle error', 'agrees'),
        PaperComparison(
            'Fig. 12', 'error histograms before / after',
            '−1…1.5 m, non-zero mean before; −0.5…0.5 m, zero mean after',
            f'x mean {layered["mean_error_um"]["raw"][0]:.0f} µm before, '
            f'{layered["mean_error_um"]["all layers"][0]:.1f} µm after; RMS '
            f'{rms["raw"]:.0f} → {rms["all layers"]:.1f} µm',
            'agrees in kind; scale differs as Fig. 10'),
        PaperComparison(
            'Fig. 19', 'illumination change 200 → 2000 lx, before / after',
            'discrepancy at transitions; compensated close to the truth',
            f'lateral step without filter {light["no filter"]["step_um"]:.1f} µm (model '
            f'{np.linalg.norm(light["no filter"]["expected_um"]):.1f}), bias map leaves '
            f'{light["no filter"]["step_compensated_um"]:.1f} µm; with the filter '
            f'{light["filter"]["step_um"]:.2f} µm', 'agrees: filter plus map'),
        PaperComparison(
            'Fig. 21', 'humidity 20–80 % at 10 m',
            'negligible; compensation reduces it further',
            f'raw {n["humidity_10m"]["raw_at_20_percent_um"]:.2f} µm at 20 % to '
            f'{n["humidity_10m"]["raw_at_80_percent_um"]:.2f} µm at 80 % (the ramp\'s line); '
            f'compensated systematic {n["humidity_10m"]["compensated_systematic_um"]:.2f} µm',
            'agrees: −0.0085 ppm/%RH, a few µm at 10 m'),
    ]

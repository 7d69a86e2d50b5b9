"""Tracking control (issue 3; paper Figs. 13–17): PID vs LQR vs fuzzy on the closed-loop rig.

Every run is the offline runner (it reproduces the lockstep graph) in ``closed_loop`` pointing,
the loop closed through the emulated PSD optics, front end, ADC and FPGA centroid, with the
``mirror_controller`` of ``core.mirror_control`` and its default parameters; per controller:

- tracking (Fig. 13): the default trajectory (60 s), RMS and largest spot displacement, locked
  share;
- step (Figs. 14–16): ``config/scenarios/step.yaml`` (0.5 mm spot step along PSD x): rise time,
  overshoot, 2 % settling time of the spot;
- occlusion: ``config/scenarios/occlusion.yaml`` (beam blocked 5.0–5.5 s): time from the beam's
  return to the first locked centroid and until the spot stays within the ±0.9 mm linear range;
- disturbance (Fig. 17): ``config/scenarios/vibration.yaml``: the 5 Hz and 12 Hz spot amplitudes
  against those the vibration would cause with the head not following (the rejection);
- phase margin of the linear loop (PID; LQR with its observer; the fuzzy controller's linear PD
  core) on the rig's timing (the command of trigger k drives the motor over [t_k, t_k+1]), with
  0–3 triggers of extra command delay (a late command in a realtime run).

``--quick``: 1 s of tracking, 0.15 s of step, a 0.1 s occlusion at τ = 0.3 s, 0.6 s of vibration.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.control_metrics import step_metrics, tracking_metrics
from trackerpose_ros.core.head_model import axis_model
from trackerpose_ros.core.lqr import LqrController
from trackerpose_ros.core.mirror_control import CONTROLLERS, ControllerParams
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.spherical import cartesian_to_spherical, lateral_offset_m
from trackerpose_ros.core.tracker_head import axis_motor_params
from trackerpose_ros.experiments.registry import ExperimentResult, PaperComparison, experiment
from trackerpose_ros.sim.rig import Recording, Rig, rig_params

LINEAR_RANGE_M = 0.9e-3     # the PSD chain's linear range (paper Table 2)
STEP_M = 0.5e-3             # spot step of config/scenarios/step.yaml
# (tracking, step, occlusion start, occlusion end, vibration) durations/instants [s].
TIMES = {False: (60.0, 0.3, 5.0, 5.5, 3.0), True: (1.0, 0.15, 0.3, 0.4, 0.6)}
VIBRATION_HZ = (5.0, 12.0)
EXTRA_DELAYS = (0, 1, 2, 3)


def closed_loop_rig(scenario: str | None, controller: str, seed: int,
                    overrides: tuple[str, ...] = ()) -> Rig:
    """The offline closed-loop rig of ``scenario`` (None: the default trajectory)."""
    config = load_rig_config(default_config_path())
    if scenario is not None:
        config = apply_scenario(config, scenario)
    config = apply_scenario(config, 'default')
    return Rig(rig_params(apply_set(config, [f'all.seed={seed}',
                                             f'mirror_controller.controller={controller}',
                                             *overrides])))


def spot_record(rig: Rig, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Scenario times (n,) and PSD spots (n, 2) [m] of a run."""
    recording = rig.run(duration_s, recording=Recording())
    tau = recording.stamps('/psd/centroid') - rig.params.scenario.timing.start_time_s
    return tau, recording.values('/psd/centroid')[:, :2]


def sine_amplitude(tau: np.ndarray, signal: np.ndarray, frequency_hz: float) -> float:
    """Amplitude of the ``frequency_hz`` component (least squares with offset and slope)."""
    w = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.sin(w * tau), np.cos(w * tau), np.ones_like(tau), tau])
    coef, *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return float(math.hypot(coef[0], coef[1]))


def open_loop_vibration_spot(scenario: Scenario, tau: np.ndarray, gain: float) -> np.ndarray:
    """Spot (n, 2) [m] the base vibration alone causes if the head points at the SMR's
    direction without vibration."""
    errors = scenario.params.errors
    zero = (0.0,) * len(errors.vibration_frequencies_hz)
    still = Scenario(dataclasses.replace(scenario.params, errors=dataclasses.replace(
        errors, vibration_amplitudes_m=zero, vibration_tilt_amplitudes_rad=zero)))
    out = np.empty((tau.size, 2))
    for i, t in enumerate(tau):
        _, az, el = cartesian_to_spherical(still.instrument_target_m(float(t)))
        out[i] = 2.0 * gain * lateral_offset_m(scenario.instrument_target_m(float(t)), az, el)
    return out


def _pd_frf(z: np.ndarray, kp: float, ki: float, kd: float, tf_s: float, dt_s: float
            ) -> np.ndarray:
    """Frequency response of the discrete PID of ``core.pid`` (error → voltage)."""
    return kp + ki * dt_s / (z - 1.0) + kd * (z - 1.0) / ((tf_s + dt_s) * z - tf_s)


def _lqr_frf(z: np.ndarray, controller: LqrController) -> np.ndarray:
    """Frequency response of ``core.lqr``'s compensator (error → voltage)."""
    a, b, c, d = controller.compensator()
    eye = np.eye(a.shape[0])
    return np.array([(c @ np.linalg.solve(zi * eye - a, b) + d)[0, 0] for zi in z])


def phase_margins_deg(params: ControllerParams, dt_s: float) -> dict[str, list[float]]:
    """Phase margin [deg] of each controller's linear loop (azimuth axis) per extra delay."""
    motor = axis_motor_params(params.model)[0]
    a, b, c = axis_model(motor, dt_s, include_delay=False)
    w = np.logspace(-1, math.log10(math.pi / dt_s * 0.999), 4000)
    z = np.exp(1j * w * dt_s)
    plant = np.array([(c @ np.linalg.solve(zi * np.eye(3) - a, b))[0, 0] for zi in z])
    p, f = params.pid, params.fuzzy
    frf = {'pid': _pd_frf(z, p.kp_v_per_rad, p.ki_v_per_rad_s, p.kd_v_s_per_rad,
                          p.derivative_time_constant_s, dt_s),
           'lqr': _lqr_frf(z, LqrController(params.lqr, motor, dt_s)),
           'fuzzy': _pd_frf(z, f.output_scale_v / f.error_scale_rad, 0.0,
                            f.output_scale_v / f.rate_scale_radps,
                            f.derivative_time_constant_s, dt_s)}
    out = {}
    for name, controller in frf.items():
        margins = []
        for n in EXTRA_DELAYS:
            loop = controller * plant * z ** (-n)
            mag = np.abs(loop)
            cross = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
            pm = [((180.0 + math.degrees(np.angle(loop[i]))) + 180.0) % 360.0 - 180.0
                  for i in cross]
            margins.append(min(pm) if pm else math.nan)
        out[name] = margins
    return out


def run_controller(name: str, seed: int, quick: bool) -> dict[str, Any]:
    track_s, step_s, occ_start, occ_end, vib_s = TIMES[quick]
    out: dict[str, Any] = {}
    tau, spot = spot_record(closed_loop_rig(None, name, seed), track_s)
    m = tracking_metrics(spot)
    out['tracking'] = dict(rms_m=m.rms_m, max_m=m.max_m, locked_fraction=m.locked_fraction)
    out['tracking_trace'] = (tau[::10], np.hypot(spot[::10, 0], spot[::10, 1]))
    tau, spot = spot_record(closed_loop_rig('step', name, seed), step_s)
    s = step_metrics(tau[2:], spot[2:, 0], 0.0, initial=-STEP_M)
    out['step'] = dict(rise_time_s=s.rise_time_s, overshoot_percent=s.overshoot_percent,
                       settling_time_s=s.settling_time_s, steady_state_error_m=s.steady_state_error)
    out['step_trace'] = (tau, spot[:, 0])
    rig = closed_loop_rig('occlusion', name, seed,
                          (f'all.occlusion.windows_s=[{occ_start}, {occ_end}]',))
    tau, spot = spot_record(rig, occ_end + 1.0)
    locked = np.all(np.isfinite(spot), axis=1)
    back = tau >= occ_end - 1e-9
    first = np.nonzero(back & locked)[0]
    # Rounded to 1 ns: the difference of two equal instants reads 0, not 1e-16.
    relock_s = round(float(tau[first[0]] - occ_end), 9) if first.size else math.nan
    inside = np.hypot(spot[:, 0], spot[:, 1]) <= LINEAR_RANGE_M
    bad = np.nonzero(back & ~inside)[0]
    linear_s = float(tau[bad[-1] + 1] - occ_end) if bad.size and bad[-1] + 1 < tau.size \
        else (0.0 if not bad.size else math.nan)
    out['occlusion'] = dict(relock_s=relock_s, within_linear_range_s=linear_s,
                            reacquisition_time_s=rig.controller.reacquisition_time_s)
    out['occlusion_trace'] = (tau, np.hypot(spot[:, 0], spot[:, 1]))
    rig = closed_loop_rig('vibration', name, seed)
    tau, spot = spot_record(rig, vib_s)
    free = open_loop_vibration_spot(rig.scenario, tau[::5], rig.params.head.receiver_gain)
    rejection = {}
    for f_hz in VIBRATION_HZ:
        closed = math.hypot(*(sine_amplitude(tau, spot[:, i], f_hz) for i in range(2)))
        opened = math.hypot(*(sine_amplitude(tau[::5], free[:, i], f_hz) for i in range(2)))
        rejection[f'{f_hz:g}_hz'] = dict(closed_loop_m=closed, open_loop_m=opened,
                                         rejection_db=20.0 * math.log10(closed / opened))
    out['vibration'] = rejection
    return out


def _figure(results: dict[str, dict[str, Any]], margins: dict[str, list[float]],
            occlusion: tuple[float, float], path: Path) -> None:
    fig = Figure(figsize=(15, 8.5))
    axes = fig.subplots(2, 3)
    colours = {'pid': 'C0', 'lqr': 'C1', 'fuzzy': 'C2'}
    for name, r in results.items():
        t, radial = r['tracking_trace']
        axes[0, 0].plot(t, radial * 1e6, colours[name], lw=0.7,
                        label=f'{name} (RMS {r["tracking"]["rms_m"] * 1e6:.1f} µm)')
        t, x = r['step_trace']
        axes[0, 1].plot(t * 1e3, x * 1e3, colours[name], label=name)
        t, radial = r['occlusion_trace']
        axes[0, 2].plot(t, radial * 1e6, colours[name], lw=0.8, label=name)
    # The errors span decades (sub-µm to tens of µm, hundreds of µm right after the relock):
    # log axes scaled to the data; the ±0.9 mm linear range is far above the tracking errors,
    # so it is stated in the title there and drawn only in the occlusion panel.
    axes[0, 0].set_yscale('log')
    axes[0, 0].set(title=f'Fig. 13: tracking, default trajectory\n(linear range '
                         f'{LINEAR_RANGE_M * 1e3:.1f} mm, off scale)',
                   xlabel='τ [s]', ylabel='|spot| [µm]')
    axes[0, 1].axhspan(-0.02 * STEP_M * 1e3, 0.02 * STEP_M * 1e3, color='0.85', label='±2 %')
    axes[0, 1].set(title='Figs. 14–16: 0.5 mm spot step', xlabel='τ [ms]', ylabel='spot x [mm]')
    axes[0, 2].axvspan(*occlusion, color='0.85', label='beam blocked')
    relocks: dict[float, list[str]] = {}
    for name, r in results.items():
        if math.isfinite(r['occlusion']['relock_s']):
            relocks.setdefault(r['occlusion']['relock_s'], []).append(name)
    for relock_s, names in relocks.items():
        axes[0, 2].axvline(occlusion[1] + relock_s, color=colours[names[0]] if len(names) == 1
                           else 'k', ls='--', lw=0.8,
                           label=f'relock +{relock_s * 1e3:.0f} ms ({", ".join(names)})')
    axes[0, 2].axhline(LINEAR_RANGE_M * 1e6, color='k', ls=':', label='linear range')
    axes[0, 2].set_yscale('log')
    axes[0, 2].set(title='occlusion and reacquisition', xlabel='τ [s]', ylabel='|spot| [µm]',
                   xlim=(occlusion[0] - 0.1, occlusion[1] + 0.3))
    axes[0, 2].set_ylim(top=LINEAR_RANGE_M * 1e6 * 30.0)   # room for the legend above the data
    x = np.arange(len(VIBRATION_HZ))
    for i, (name, r) in enumerate(results.items()):
        values = [r['vibration'][f'{f:g}_hz']['rejection_db'] for f in VIBRATION_HZ]
        axes[1, 0].bar(x + 0.25 * (i - 1), values, 0.25, color=colours[name], label=name)
    axes[1, 0].set(title='Fig. 17: base-vibration rejection', xticks=x,
                   xticklabels=[f'{f:g} Hz' for f in VIBRATION_HZ], ylabel='closed / open [dB]')
    for i, name in enumerate(CONTROLLERS):
        axes[1, 1].bar(np.arange(len(EXTRA_DELAYS)) + 0.25 * (i - 1), margins[name], 0.25,
                       color=colours[name], label=name)
    axes[1, 1].set(title='phase margin vs extra command delay',
                   xticks=range(len(EXTRA_DELAYS)),
                   xticklabels=[f'+{n} ms' for n in EXTRA_DELAYS],
                   ylabel='phase margin [deg]')
    rows = [[name, f'{r["tracking"]["rms_m"] * 1e6:.1f}', f'{r["tracking"]["max_m"] * 1e6:.1f}',
             f'{r["step"]["overshoot_percent"]:.1f}', f'{r["step"]["settling_time_s"] * 1e3:.0f}',
             f'{r["occlusion"]["relock_s"] * 1e3:.0f}'] for name, r in results.items()]
    axes[1, 2].axis('off')
    table = axes[1, 2].table(rows, colLabels=['', 'RMS µm', 'max µm', 'OS %', 'Ts ms',
                                              'relock ms'], loc='center')
    table.scale(1, 1.6)
    for ax in axes.flat[:5]:
        ax.legend(fontsize=7)
    axes[0, 2].legend(fontsize=7, loc='upper right', ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


@experiment('control', 'PID vs LQR vs fuzzy tracking control on the closed-loop rig (Figs. 13–17)')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    results = {name: run_controller(name, seed, quick) for name in CONTROLLERS}
    rig = closed_loop_rig(None, 'pid', seed)
    margins = phase_margins_deg(rig.params.control, 1.0 / rig.params.scenario.timing
                                .trigger_rate_hz)
    _, _, occ_start, occ_end, _ = TIMES[quick]
    _figure(results, margins, (occ_start, occ_end), Path(out_dir) / 'control.png')
    numbers = {name: {k: v for k, v in r.items() if not k.endswith('_trace')}
               for name, r in results.items()}
    numbers['phase_margin_deg'] = {name: dict(zip([f'+{n}_triggers' for n in EXTRA_DELAYS],
                                                  m, strict=True)) for name, m in margins.items()}
    t = {n: numbers[n]['tracking'] for n in CONTROLLERS}
    s = {n: numbers[n]['step'] for n in CONTROLLERS}
    v = {n: numbers[n]['vibration']['5_hz']['rejection_db'] for n in CONTROLLERS}
    comparisons = [
        PaperComparison('Fig. 13', 'PID vs LQR tracking (RMS spot)', 'PID tracks; LQR diverges '
                        '(−50 m)', f'PID {t["pid"]["rms_m"] * 1e3:.3f} mm, LQR '
                        f'{t["lqr"]["rms_m"] * 1e3:.3f} mm, locked '
                        f'{min(x["locked_fraction"] for x in t.values()):.3f}',
                        'differs: LQR designed on the delayed head model is stable'),
        PaperComparison('Fig. 14', 'step rise time (10–90 %)', 'fuzzy ≈ 1 s; PID stays near 0',
                        ', '.join(f'{n} {s[n]["rise_time_s"] * 1e3:.1f} ms' for n in CONTROLLERS),
                        'differs: every controller is tuned on the model'),
        PaperComparison('Fig. 15', 'step overshoot', 'PID −30 %, LQR −100 %, fuzzy 2400 %',
                        ', '.join(f'{n} {s[n]["overshoot_percent"]:.1f} %' for n in CONTROLLERS),
                        'differs: fuzzy has overshoot-suppression rules, LQR is stable'),
        PaperComparison('Fig. 16', '2 % settling time', 'all 0.01 s nominal, only PID tracks',
                        ', '.join(f'{n} {s[n]["settling_time_s"] * 1e3:.0f} ms'
                                  for n in CONTROLLERS), 'differs: all three settle'),
        PaperComparison('Fig. 17', 'rejection of the 5 Hz base vibration',
                        'PID stays near the target; LQR and fuzzy deviate',
                        ', '.join(f'{n} {v[n]:.1f} dB' for n in CONTROLLERS),
                        'differs: all three reject it'),
    ]
    return ExperimentResult(numbers, comparisons, ['control.png'])

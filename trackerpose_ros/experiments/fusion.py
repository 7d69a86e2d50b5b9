"""Experiment ``fusion``: the paper's fusion figures (§6.1) with the rig's EKF, and occlusion.

Every case runs the offline runner on ``config/rig.yaml`` (and a scenario) with the compensator
stage and ``ekf_fusion``'s front end (:mod:`trackerpose_ros.sim.fusion_stage`), parameters as
the nodes read them. A rig run is recorded once as the stream the fusion stage consumes and then
fused with several filter settings:

* Fig. 1, process noise: the IMU noise densities scaled so that Q is ×0.1, ×1 and ×10 the BMI088
  values (the paper's Q = 0.001, 0.01, 0.1: the same two decades around a middle value);
* Fig. 2, velocity: differentiated tracker points, the IMU alone (dead reckoning once the
  tracker and encoders are taken away after the settling time) and the fused velocity;
* Fig. 3, high noise: tracker and IMU noise ×10 (σ), the filter told so;
* Fig. 4, delays: scenarios ``delays`` (IMU 50, encoders 30 samples late, hardware stamps) fused
  waiting for them (``output_delay_s`` 0.15 s) and without waiting (0, lockstep's setting: a
  shorter run, every late sample replays 100 ms of history), the same stream fused in arrival
  order, and ``delays_unsynced`` (stamped at publication);
* Fig. 5, mean error against the number of samples, from the first estimate on;
* Fig. 7, each sensor alone (tracker points, nominal kinematics of the encoder angles, IMU dead
  reckoning) against the fused estimate;
* occlusion: the beam blocked 5.0–5.5 s (``occlusion.windows_s``), coasting on IMU and encoders.

Errors are against the scenario's true SMR centre at each trigger instant, over the run after a
settling time (the filter's start-up).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure

from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.compensation import CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.imu import ImuParams
from trackerpose_ros.core.robot_motion import motion_sample
from trackerpose_ros.core.tracker_head import TrackerHeadParams
from trackerpose_ros.experiments.registry import ExperimentResult, PaperComparison, experiment
from trackerpose_ros.schema import node_parameters
from trackerpose_ros.sim.fusion_stage import (
    FusionFrontEnd,
    FusionOutputParams,
    FusionStage,
    nominal_fk,
)
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, RigParams, rig_params

# Run lengths [s] (full, quick).
DURATIONS = {'run': (6.0, 1.0), 'settle': (0.5, 0.25), 'no_wait': (2.0, 0.4)}
OCCLUSION_S = ((5.0, 5.5), (0.55, 0.75))
Q_SCALES = (0.1, 1.0, 10.0)
PAPER_Q = (0.001, 0.01, 0.1)
HIGH_NOISE = 10.0
# Longer than the encoders' 30 samples × 4 ms: the waiting fusion never replays.
WAIT_S = 0.15
LOCKED_LIMIT_M = 30e-6   # issue 4 acceptance: fused RMSE in the default scenario
COAST_LIMIT_M = 1e-3     # issue 4 acceptance: max error during the occlusion
PAPER_SAMPLES = 2000     # paper Fig. 5: "stabilises ... after approximately 2000 samples"


@dataclass
class Stream:
    """A rig run as the fusion stage sees it, with the raw points and the truth."""

    params: RigParams
    config: dict
    events: list          # (topic, stamp_s, value, arrival trigger or None for points)
    points_k: np.ndarray  # trigger index of each tracker point
    points_m: np.ndarray


@dataclass
class Fused:
    k: np.ndarray               # trigger index of each estimate
    position_m: np.ndarray
    velocity_mps: np.ndarray
    sigma_m: np.ndarray         # sqrt of the position covariance's trace
    placeholder: np.ndarray     # True where the instant got a placeholder, not an estimate
    front: FusionFrontEnd
    wall_s: float
    until_k: int | None = None  # the run was cut before this trigger (shorter than the others)


class _Tape:
    """Records what the fusion stage consumes; stands in for the compensator's recording."""

    def __init__(self, recording: Recording) -> None:
        self.recording = recording
        self.events: list = []

    def add(self, name: str, stamp_s: float, value: Any) -> None:
        self.recording.add(name, stamp_s, value)
        if name == '/tracker/point':
            self.events.append((name, stamp_s, value, None))

    def on_sample(self, topic: str, stamp_s: float, value: Any, k: int) -> None:
        if topic in ('/imu/data', '/joint_states', '/tracker/status'):
            self.events.append((topic, stamp_s, value, k))


def base_config(seed: int, scenario: str | None = None, sets: tuple = ()) -> dict:
    config = load_rig_config(default_config_path())
    if scenario:
        config = apply_scenario(config, scenario)
    return apply_set(config, [f'all.seed={seed}', *sets])


def record(config: dict, duration_s: float) -> Stream:
    params = rig_params(config)
    recording = Recording()
    tape = _Tape(recording)
    compensator = EnvironmentCompensator(
        node_parameters(config, 'environment_compensator')[CompensatorParams],
        sample_rate_hz=params.scenario.timing.trigger_rate_hz)
    Rig(params, stages=[CompensatorStage(compensator, tape), tape]).run(duration_s,
                                                                        recording=recording)
    timing = params.scenario.timing
    stamps = recording.stamps('/tracker/point')
    points_k = np.round((stamps - timing.start_time_s) * timing.trigger_rate_hz).astype(int)
    return Stream(params, config, tape.events, points_k, recording.values('/tracker/point'))


def fuse(stream: Stream, ekf: EkfParams | None = None, output_delay_s: float | None = None,
         keep=lambda topic, k: True, until_k: int | None = None) -> Fused:
    """The stream through a fresh front end (parameters of ``ekf_fusion`` unless given)."""
    node = node_parameters(stream.config, 'ekf_fusion')
    output = node[FusionOutputParams] if output_delay_s is None \
        else FusionOutputParams(output_delay_s)
    scenario = stream.params.scenario
    front = FusionFrontEnd(ekf or node[EkfParams], scenario.robot, scenario.timing, output)
    recording = Recording()
    stage = FusionStage(front, recording)
    start = time.perf_counter()
    for topic, stamp_s, value, k in stream.events:
        k = stage.index_of(stamp_s) if k is None else k
        if until_k is not None and k >= until_k:
            break
        if keep(topic, k):
            stage.on_sample(topic, stamp_s, value, k)
    stage.flush()
    wall_s = time.perf_counter() - start
    estimates = recording.values('/fusion/odom')
    return Fused(np.array([stage.index_of(s) for s in recording.stamps('/fusion/odom')]),
                 np.array([e.position_m for e in estimates]),
                 np.array([e.velocity_mps for e in estimates]),
                 np.array([np.sqrt(np.trace(e.pose_covariance[:3, :3])) for e in estimates]),
                 np.array([e.placeholder for e in estimates], dtype=bool), front, wall_s,
                 until_k)


def truth(params: RigParams, n: int) -> tuple[np.ndarray, np.ndarray]:
    """True SMR position and velocity at triggers 0 … n−1."""
    scenario = params.scenario
    samples = [motion_sample(scenario.robot, scenario.trajectory,
                             k / scenario.timing.trigger_rate_hz) for k in range(n)]
    return np.array([s.p_smr_m for s in samples]), np.array([s.v_smr_mps for s in samples])


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.atleast_2d(values) ** 2, axis=1))))


class Evaluation:
    """Errors of estimates against the truth over trigger windows."""

    def __init__(self, p_true: np.ndarray, v_true: np.ndarray) -> None:
        self.p, self.v = p_true, v_true

    def error(self, fused: Fused) -> np.ndarray:
        return np.linalg.norm(fused.position_m - self.p[fused.k], axis=1)

    def summary(self, fused: Fused, lo: int, hi: int) -> dict[str, float]:
        w = (fused.k >= lo) & (fused.k < hi)
        e = fused.position_m[w] - self.p[fused.k[w]]
        ev = fused.velocity_mps[w] - self.v[fused.k[w]]
        history = fused.front.history.stats
        return {'rmse_um': rms(e) * 1e6, 'max_um': float(np.linalg.norm(e, axis=1).max()) * 1e6,
                'velocity_rmse_mmps': rms(ev) * 1e3,
                'tracker_nis_mean': history.sensors['tracker'].nis_mean,
                'rewinds': history.rewinds, 'replayed': history.replayed,
                'wall_us_per_trigger': 1e6 * fused.wall_s / max(1, len(fused.k))}


# --- the cases ------------------------------------------------------------------------------

def scaled_imu(params: EkfParams, factor: float) -> EkfParams:
    """The IMU noise densities × ``factor`` (Q × factor²)."""
    return dataclasses.replace(
        params, accel_noise_density_mps2_per_sqrt_hz=params.accel_noise_density_mps2_per_sqrt_hz
        * factor, gyro_noise_density_radps_per_sqrt_hz=params.gyro_noise_density_radps_per_sqrt_hz
        * factor)


def high_noise_sets(factor: float) -> tuple[str, ...]:
    head, imu = TrackerHeadParams(), ImuParams()
    return (f'tracker_head.head.encoder_noise_azimuth_rad='
            f'{head.encoder_noise_azimuth_rad * factor}',
            f'tracker_head.head.encoder_noise_elevation_rad='
            f'{head.encoder_noise_elevation_rad * factor}',
            f'tracker_head.head.distance_noise_m={head.distance_noise_m * factor}',
            f'imu_publisher.gyro_noise_density_radps_per_sqrthz='
            f'{imu.gyro_noise_density_radps_per_sqrthz * factor}',
            f'imu_publisher.accel_noise_density_mps2_per_sqrthz='
            f'{imu.accel_noise_density_mps2_per_sqrthz * factor}')


def high_noise_ekf(factor: float) -> EkfParams:
    p = scaled_imu(EkfParams(), factor)
    return dataclasses.replace(p, tracker_sigma_range_m=p.tracker_sigma_range_m * factor,
                               tracker_sigma_azimuth_rad=p.tracker_sigma_azimuth_rad * factor,
                               tracker_sigma_elevation_rad=p.tracker_sigma_elevation_rad * factor)


def single_sensors(stream: Stream, ev: Evaluation, settle_k: int) -> dict[str, Any]:
    """Tracker points, the encoders' nominal kinematics and IMU dead reckoning, each alone."""
    period_s = 1.0 / stream.params.scenario.timing.trigger_rate_hz
    tracker_e = np.linalg.norm(stream.points_m - ev.p[stream.points_k], axis=1)
    differentiated = np.diff(stream.points_m, axis=0) / period_s
    consecutive = np.diff(stream.points_k) == 1
    mid = 0.5 * (ev.v[stream.points_k[1:]] + ev.v[stream.points_k[:-1]])
    fk = nominal_fk(stream.params.scenario.robot)
    joints = [(round((s - stream.params.scenario.timing.start_time_s) / period_s), v)
              for topic, s, v, _ in stream.events if topic == '/joint_states']
    fk_k = np.array([k for k, _ in joints])
    fk_e = np.linalg.norm(np.array([fk(q)[0] for _, q in joints]) - ev.p[fk_k], axis=1)
    imu_only = fuse(stream, keep=lambda topic, k: topic == '/imu/data' or (
        topic == '/tracker/point' and k < settle_k))
    imu_e = ev.error(imu_only)
    # Dead reckoning only: without encoders the filter starts late, and the placeholders before
    # (the last tracker point held, zero velocity) are not the IMU's.
    after = (imu_only.k >= settle_k) & ~imu_only.placeholder
    return {'tracker_k': stream.points_k, 'tracker_e': tracker_e,
            'diff_k': stream.points_k[1:][consecutive],
            'diff_v': differentiated[consecutive], 'diff_e': np.linalg.norm(
                (differentiated - mid)[consecutive], axis=1),
            'fk_k': fk_k, 'fk_e': fk_e, 'imu_only': imu_only, 'imu_k': imu_only.k[after],
            'imu_e': imu_e[after], 'imu_v': imu_only.velocity_mps[after]}


def occlusion_study(stream: Stream, fused: Fused, ev: Evaluation, window_k: tuple[int, int],
                    settle_k: int) -> dict[str, Any]:
    error = ev.error(fused)
    rate = stream.params.scenario.timing.trigger_rate_hz
    relock = int(stream.points_k[stream.points_k >= window_k[1]].min())
    during = (fused.k >= window_k[0]) & (fused.k < relock)
    locked_before = (fused.k >= settle_k) & (fused.k < window_k[0])
    after = fused.k >= relock + round(0.1 * rate)
    above = fused.k[(fused.k >= relock) & (error > error[locked_before].max())]
    return {'window_s': [w / rate for w in window_k], 'relock_s': relock / rate,
            'max_during_um': float(error[during].max()) * 1e6,
            'max_locked_before_um': float(error[locked_before].max()) * 1e6,
            'max_from_100ms_after_relock_um': float(error[after].max()) * 1e6,
            'rmse_from_100ms_after_relock_um': rms(fused.position_m[after]
                                                   - ev.p[fused.k[after]]) * 1e6,
            'recovered_after_relock_s': float((above.max() - relock + 1) / rate)
            if len(above) else 0.0,
            'tracker_gate_rejected': fused.front.history.stats.sensors['tracker'].rejected,
            'tracker_forced': fused.front.history.stats.sensors['tracker'].forced}


def running_mean_error(fused: Fused, ev: Evaluation) -> np.ndarray:
    error = ev.error(fused)
    return np.cumsum(error) / np.arange(1, len(error) + 1)


@experiment('fusion', 'Figs. 1-5, 7: EKF fusion of tracker, IMU and encoders (Q sweep, velocity, '
            'high noise, delays with and without synchronisation, sequence length, single '
            'sensors) and occlusion coasting')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    duration = DURATIONS['run'][quick]
    default = record(base_config(seed), duration)
    rate = default.params.scenario.timing.trigger_rate_hz
    settle_k = round(DURATIONS['settle'][quick] * rate)
    end_k = round(duration * rate)
    window_k = tuple(round(w * rate) for w in OCCLUSION_S[quick])
    ev = Evaluation(*truth(default.params, end_k))
    base_ekf = node_parameters(default.config, 'ekf_fusion')[EkfParams]

    fused = {'default': fuse(default)}
    for scale in Q_SCALES:
        if scale != 1.0:
            fused[f'Q x{scale:g}'] = fuse(default, scaled_imu(base_ekf, np.sqrt(scale)))
    fused['Q x1'] = fused['default']
    noisy = record(base_config(seed, sets=high_noise_sets(HIGH_NOISE)), duration)
    fused['high noise'] = fuse(noisy, high_noise_ekf(HIGH_NOISE))
    delays = record(base_config(seed, 'delays'), duration)
    no_wait_k = round(DURATIONS['no_wait'][quick] * rate)
    fused['delays, waiting'] = fuse(delays, output_delay_s=WAIT_S)
    fused['delays, no wait'] = fuse(delays, output_delay_s=0.0, until_k=no_wait_k)
    fused['delays, arrival order'] = fuse(delays, dataclasses.replace(base_ekf,
                                                                      sync_mode='arrival'))
    unsynced = record(base_config(seed, 'delays_unsynced'), duration)
    fused['delays, unsynced'] = fuse(unsynced)
    occluded = record(base_config(seed, sets=(f'all.occlusion.windows_s='
                                              f'[{OCCLUSION_S[quick][0]}, '
                                              f'{OCCLUSION_S[quick][1]}]',)), duration)
    fused['occlusion'] = fuse(occluded)

    wait_end_k = end_k - round(WAIT_S * rate)
    summaries = {name: ev.summary(f, settle_k, end_k) for name, f in fused.items()}
    for name in ('delays, waiting', 'delays, no wait'):
        hi = wait_end_k if name == 'delays, waiting' else no_wait_k
        summaries[name] = ev.summary(fused[name], settle_k, hi)
        summaries[f'default over {name[8:]} window'] = ev.summary(fused['default'], settle_k, hi)
    summaries['occlusion'] = ev.summary(fused['occlusion'], settle_k, window_k[0])
    singles = single_sensors(default, ev, settle_k)
    occlusion = occlusion_study(occluded, fused['occlusion'], ev, window_k, settle_k)
    running = running_mean_error(fused['default'], ev)
    numbers = summarise(summaries, singles, occlusion, running, settle_k, rate)
    numbers['durations_s'] = {'run': duration, 'settle': settle_k / rate,
                              'no_wait': no_wait_k / rate}
    draw(out_dir, fused, ev, singles, occlusion, running, settle_k, window_k, rate)
    return ExperimentResult(numbers=numbers, comparisons=comparisons(numbers),
                            figures=['fusion.png'])


def _rms_of(norms: np.ndarray) -> float:
    return float(np.sqrt(np.mean(norms ** 2)))


def summarise(summaries: dict, singles: dict, occlusion: dict, running: np.ndarray,
              settle_k: int, rate: float) -> dict[str, Any]:
    default = summaries['default']
    tracker = singles['tracker_k'] >= settle_k
    diff = singles['diff_k'] >= settle_k
    fk = singles['fk_k'] >= settle_k
    diff_mmps = _rms_of(singles['diff_e'][diff]) * 1e3
    imu_k, imu_e = singles['imu_k'], singles['imu_e']
    at = min(PAPER_SAMPLES, len(running))
    ratios = {}
    for name in ('waiting', 'no wait', 'arrival order', 'unsynced'):
        reference = summaries.get(f'default over {name} window', default)
        ratios[name] = summaries[f'delays, {name}']['rmse_um'] / reference['rmse_um']
    return {
        'cases': summaries,
        'tracker_points': {'rmse_um': _rms_of(singles['tracker_e'][tracker]) * 1e6,
                           'differentiated_velocity_rmse_mmps': diff_mmps},
        'encoders_nominal_kinematics': {'rmse_um': _rms_of(singles['fk_e'][fk]) * 1e6,
                                        'max_um': float(singles['fk_e'][fk].max()) * 1e6},
        'imu_dead_reckoning': {
            'from_s': settle_k / rate,
            'error_after_0.1s_um': float(
                imu_e[np.searchsorted(imu_k, settle_k + round(0.1 * rate))]) * 1e6,
            'error_at_end_mm': float(imu_e[-1]) * 1e3,
            'duration_s': float(imu_k[-1] - settle_k) / rate},
        'velocity_improvement': diff_mmps / default['velocity_rmse_mmps'],
        'delay_ratios': ratios,
        'sequence_length': {'samples': len(running), 'at': at,
                            'mean_error_at_um': float(running[at - 1]) * 1e6,
                            'mean_error_at_end_um': float(running[-1]) * 1e6},
        'occlusion': occlusion,
        'acceptance': {
            'default_rmse_le_30um': default['rmse_um'] <= LOCKED_LIMIT_M * 1e6,
            'velocity_3x_better': diff_mmps >= 3.0 * default['velocity_rmse_mmps'],
            'delays_within_10_percent': abs(ratios['waiting'] - 1.0) <= 0.1,
            'unsynced_worse': ratios['unsynced'] > 1.1,
            'occlusion_max_le_1mm': occlusion['max_during_um'] <= COAST_LIMIT_M * 1e6,
            'occlusion_recovered_within_100ms': occlusion['recovered_after_relock_s'] <= 0.1},
    }


def _verdict(ok: bool, yes: str, no: str) -> str:
    return f'agrees: {yes}' if ok else f'differs: {no}'


def comparisons(n: dict[str, Any]) -> list[PaperComparison]:
    cases, ratios, occ = n['cases'], n['delay_ratios'], n['occlusion']
    q = [cases[f'Q x{s:g}'] for s in Q_SCALES]
    q_text = ', '.join(f'Q={pq:g}→×{s:g}: {c["rmse_um"]:.1f} µm (NIS {c["tracker_nis_mean"]:.1f})'
                       for pq, s, c in zip(PAPER_Q, Q_SCALES, q, strict=True))
    imu = n['imu_dead_reckoning']
    diff_mmps = n['tracker_points']['differentiated_velocity_rmse_mmps']
    recovered_ms = 1e3 * occ['recovered_after_relock_s']
    return [
        PaperComparison('Fig. 1', 'fused position vs process noise Q',
                        'Q=0.001 smooth, 0.1 noisier; none diverges', q_text,
                        _verdict(max(c['rmse_um'] for c in q) < 3 * q[1]['rmse_um']
                                 and 2.5 < q[1]['tracker_nis_mean'] < 3.5
                                 and q[0]['tracker_nis_mean'] > q[1]['tracker_nis_mean']
                                 > q[2]['tracker_nis_mean'],
                                 'no setting diverges; with the BMI088 densities (×1) the '
                                 'tracker innovations are consistent (NIS ≈ 3), a smaller Q '
                                 'over-trusts the IMU, a larger one follows the tracker noise',
                                 'a setting diverged or the NIS ordering is not as expected')),
        PaperComparison('Fig. 2', 'velocity before/after fusion',
                        'PSD/IMU-derived velocities fluctuate; fused smooth',
                        f'differentiated points {diff_mmps:.1f} mm/s, fused '
                        f'{cases["default"]["velocity_rmse_mmps"]:.2f} mm/s '
                        f'({n["velocity_improvement"]:.0f}× better)',
                        _verdict(n['velocity_improvement'] >= 3.0, 'fused velocity ≥ 3× better',
                                 'fused velocity not 3× better')),
        PaperComparison('Fig. 3', 'fused error at high noise',
                        'noise level 0.7: error oscillates but stays bounded',
                        f'tracker and IMU noise ×{HIGH_NOISE:g}: RMSE '
                        f'{cases["high noise"]["rmse_um"]:.0f} µm, max '
                        f'{cases["high noise"]["max_um"]:.0f} µm',
                        _verdict(cases['high noise']['max_um'] < 1000.0, 'bounded and stable',
                                 'unbounded')),
        PaperComparison('Fig. 4', 'delays PSD 0 / IMU 50 / encoder 30 samples',
                        'synchronised: delay deviations largely disappear; unsynchronised: '
                        'biased', f'RMSE / default: hardware stamps, waiting '
                        f'{ratios["waiting"]:.2f}; not waiting (lockstep) {ratios["no wait"]:.2f}'
                        f'; arrival order {ratios["arrival order"]:.2f}; unsynced stamps '
                        f'{ratios["unsynced"]:.2f}',
                        _verdict(n['acceptance']['delays_within_10_percent']
                                 and n['acceptance']['unsynced_worse'],
                                 'stamps + waiting cost nothing; without synchronisation the '
                                 'error grows', 'see ratios')),
        PaperComparison('Fig. 5', 'mean fused error vs number of samples',
                        'fluctuates early, stabilises ≈0.095 m after ≈2000 samples',
                        f'{n["sequence_length"]["mean_error_at_um"]:.1f} µm after '
                        f'{n["sequence_length"]["at"]} samples, '
                        f'{n["sequence_length"]["mean_error_at_end_um"]:.1f} µm after '
                        f'{n["sequence_length"]["samples"]}',
                        _verdict(n['sequence_length']['mean_error_at_end_um']
                                 <= 1.2 * n['sequence_length']['mean_error_at_um'],
                                 'stable, no growth with length (µm, not 0.1 m)',
                                 'the error grows with the length')),
        PaperComparison('Fig. 7', 'single sensor vs fused position error',
                        'IMU, encoder > 1 m; PSD smaller; fused within ≈0.2 m',
                        f'tracker {n["tracker_points"]["rmse_um"]:.1f} µm, encoders (nominal '
                        f'kinematics) {n["encoders_nominal_kinematics"]["rmse_um"]:.0f} µm, IMU '
                        f'alone {imu["error_at_end_mm"] / 1e3:.3g} m after '
                        f'{imu["duration_s"]:.1f} s, '
                        f'fused {cases["default"]["rmse_um"]:.1f} µm',
                        _verdict(cases['default']['rmse_um'] < n['tracker_points']['rmse_um'],
                                 'fused beats every single sensor (at µm, not m, scale)',
                                 'fused is not better than the tracker')),
        PaperComparison('not in the paper (fusion targets)', 'default: fused RMSE, velocity',
                        '≤ 30 µm, ≥ 3× better',
                        f'{cases["default"]["rmse_um"]:.1f} µm, {n["velocity_improvement"]:.0f}×',
                        _verdict(n['acceptance']['default_rmse_le_30um']
                                 and n['acceptance']['velocity_3x_better'], 'met', 'not met')),
        PaperComparison('not in the paper (fusion targets)', 'occlusion: max error, recovery',
                        '≤ 1 mm, locked accuracy ≤ 100 ms after relock',
                        f'{occ["max_during_um"]:.0f} µm during, back below the locked maximum '
                        f'({occ["max_locked_before_um"]:.0f} µm) {recovered_ms:.0f} ms after '
                        'relock',
                        _verdict(n['acceptance']['occlusion_max_le_1mm']
                                 and n['acceptance']['occlusion_recovered_within_100ms'],
                                 'met', 'not met')),
    ]


def _smooth(values: np.ndarray, n: int = 20) -> np.ndarray:
    n = max(1, min(n, len(values)))
    return np.convolve(values, np.ones(n) / n, mode='same')


def _case_label(name: str, f: Fused, rate_hz: float) -> str:
    """The case's name, with its length where its run was cut short (``no wait``)."""
    return name if f.until_k is None else f'{name} (first {f.until_k / rate_hz:g} s)'


def draw(out_dir: Path, fused: dict, ev: Evaluation, singles: dict, occlusion: dict,
         running: np.ndarray, settle_k: int, window_k: tuple[int, int], rate: float) -> None:
    fig = Figure(figsize=(15, 17))
    axes = fig.subplots(4, 2).ravel()
    show = (fused['default'].k >= settle_k) & (fused['default'].k < settle_k + round(rate))
    labels = {name: _case_label(name, f, rate) for name, f in fused.items()}

    ax = axes[0]
    for scale, colour in zip(Q_SCALES, ('tab:blue', 'tab:green', 'tab:red'), strict=True):
        f = fused[f'Q x{scale:g}']
        w = (f.k >= settle_k) & (f.k < settle_k + round(rate))
        ax.plot(f.k[w] / rate, ev.error(f)[w] * 1e6, lw=0.7, color=colour,
                label=f'Q ×{scale:g} (paper Q={PAPER_Q[Q_SCALES.index(scale)]:g})')
    ax.set(title='Fig. 1: process noise', xlabel='scenario time [s]',
           ylabel='position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[1]
    f = fused['default']
    k = f.k[show]
    ax.plot(k / rate, ev.v[k, 0] * 1e3, 'k', lw=1.2, label='truth')
    wd = (singles['diff_k'] >= k[0]) & (singles['diff_k'] <= k[-1])
    ax.plot(singles['diff_k'][wd] / rate, singles['diff_v'][wd, 0] * 1e3, lw=0.4,
            color='tab:orange', label='differentiated tracker points')
    wi = (singles['imu_k'] >= k[0]) & (singles['imu_k'] <= k[-1])
    ax.plot(singles['imu_k'][wi] / rate, singles['imu_v'][wi, 0] * 1e3, lw=0.8,
            color='tab:purple', label='IMU alone (dead reckoning)')
    ax.plot(k / rate, f.velocity_mps[show, 0] * 1e3, lw=1.0, color='tab:blue', label='fused')
    span = ev.v[k, 0] * 1e3
    ax.set_ylim(span.min() - 60.0, span.max() + 60.0)  # the IMU alone drifts out of view
    ax.set(title='Fig. 2: velocity (x)', xlabel='scenario time [s]', ylabel='v_x [mm/s]')
    ax.legend(fontsize=7)

    ax = axes[2]
    f = fused['high noise']
    w = f.k >= settle_k
    ax.plot(f.k[w] / rate, ev.error(f)[w] * 1e6, lw=0.5, color='tab:red', label='|error|')
    ax.plot(f.k[w] / rate, f.sigma_m[w] * 1e6, lw=1.0, color='k',
            label='filter σ (3-D: √trace of the position covariance)')
    ax.set(title=f'Fig. 3: tracker and IMU noise ×{HIGH_NOISE:g}', xlabel='scenario time [s]',
           ylabel='position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[3]
    for name, colour in (('default', 'k'), ('delays, waiting', 'tab:green'),
                         ('delays, no wait', 'tab:orange'), ('delays, arrival order', 'tab:red'),
                         ('delays, unsynced', 'tab:purple')):
        f = fused[name]
        w = f.k >= settle_k
        ax.plot(f.k[w] / rate, _smooth(ev.error(f)[w]) * 1e6, lw=0.8, color=colour,
                label=labels[name])
    ax.set(title='Fig. 4: delays IMU 50, encoders 30 samples (20 ms mean)',
           xlabel='scenario time [s]', ylabel='position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[4]
    ax.semilogx(np.arange(1, len(running) + 1), running * 1e6, color='tab:blue')
    ax.axvline(PAPER_SAMPLES, color='gray', ls=':', label=f'{PAPER_SAMPLES} samples (paper)')
    ax.set(title='Fig. 5: mean error vs number of samples', xlabel='samples',
           ylabel='mean position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[5]
    w = singles['tracker_k'] >= settle_k
    ax.semilogy(singles['tracker_k'][w] / rate, singles['tracker_e'][w] * 1e6, lw=0.3,
                color='tab:orange', label='tracker points')
    w = singles['fk_k'] >= settle_k
    ax.semilogy(singles['fk_k'][w] / rate, singles['fk_e'][w] * 1e6, lw=0.8,
                color='tab:brown', label='encoders (nominal kinematics)')
    ax.semilogy(singles['imu_k'] / rate, singles['imu_e'] * 1e6, lw=0.8, color='tab:purple',
                label='IMU alone')
    f = fused['default']
    w = f.k >= settle_k
    ax.semilogy(f.k[w] / rate, ev.error(f)[w] * 1e6, lw=0.3, color='tab:blue', label='fused')
    ax.set(title='Fig. 7: single sensors vs fused', xlabel='scenario time [s]',
           ylabel='position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[6]
    f = fused['occlusion']
    w = (f.k >= window_k[0] - round(0.3 * rate)) & (f.k < window_k[1] + round(0.3 * rate))
    ax.semilogy(f.k[w] / rate, ev.error(f)[w] * 1e6, lw=0.6, color='tab:blue')
    ax.axvspan(window_k[0] / rate, window_k[1] / rate, color='gray', alpha=0.3,
               label='beam blocked')
    ax.axvline(occlusion['relock_s'], color='tab:green', ls='--', label='tracker points again')
    ax.axhline(COAST_LIMIT_M * 1e6, color='tab:red', ls=':', label='1 mm')
    ax.set(title='occlusion: coasting on IMU and encoders', xlabel='scenario time [s]',
           ylabel='position error [µm]')
    ax.legend(fontsize=7)

    ax = axes[7]
    names = [n for n in fused if n != 'Q x1']  # 'occlusion' includes the coasting
    rmse = [ev.summary(fused[n], settle_k, int(fused[n].k.max()) + 1)['rmse_um'] for n in names]
    bars = ax.barh([labels[n] for n in names], rmse, color='tab:blue')
    ax.bar_label(bars, labels=[f'{v:.1f}' for v in rmse], fontsize=7, padding=2)
    ax.set_xscale('log')
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f'{v:g}'))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set(title='position RMSE by case', xlabel='RMSE [µm] (after settling)')
    fig.tight_layout()
    fig.savefig(Path(out_dir) / 'fusion.png', dpi=80)

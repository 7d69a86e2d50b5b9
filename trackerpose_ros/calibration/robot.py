"""``trackerpose calibrate robot collect | identify | validate | export``.

*collect* drives the emulated robot through a pose set and measures each pose with the
tracker's own measurement chain, offline: at a static pose the SMR is where the true kinematics
put it; the tracker head (ideal pointing, homed on the SMR), the PSD and ADC, the FPGA centroid
and the interferometer run trigger by trigger as in the rig (``core.devices``, the same blocks
and noise the nodes use), and every spherical sample goes through the environment compensator
with the environment sensors' readings (``core.compensation``, as the runner's
``CompensatorStage``: ``L = L_raw · n0 / n``, plus the corrections of its calibration file).
After ``settle_s`` the points of ``average_s`` are averaged; the point's covariance is the
tracker's (σ_range, σ_az, σ_el of ``head.*``) over the number of samples averaged. The joint
readings are the robot's encoders (quantised). Poses without lock for ``min_lock_fraction`` of
the window (occlusion) are dropped and reported. The robot jumps from pose to pose: ``move_s``
only spaces the poses in scenario time (air drift, occlusion schedule).

*identify* estimates the kinematic parameters (``core.robot_calibration``), *validate* compares
nominal and calibrated kinematics on another data set, *export* writes the calibrated
``robot.*`` parameters as a ROS params file (and as ``--set`` items), and the collected data in
the formats of robot_calibration and industrial_calibration (:func:`export_robot_calibration`,
:func:`export_industrial_calibration`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from trackerpose_ros.calibration.common import load_config
from trackerpose_ros.calibration.files import load_calibration
from trackerpose_ros.cli import bounded
from trackerpose_ros.config import apply_set, yaml_error_position
from trackerpose_ros.core.centroid import FpgaCentroid
from trackerpose_ros.core.compensation import Calibration, CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.devices import EncoderDevice, EnvironmentDevice, PsdDevice, TrackerDevice
from trackerpose_ros.core.encoder import lsb_rad
from trackerpose_ros.core.kinematics import RobotParams, flange_pose_tracker, pose_from_xyz_rpy
from trackerpose_ros.core.params import from_mapping, param, to_mapping, validate
from trackerpose_ros.core.pose_sets import PoseSetParams, pose_problems, random_pose_set, usable
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.robot_calibration import (
    INDEX,
    IdentificationParams,
    IdentificationResult,
    Observations,
    equivalent_truth,
    error_statistics,
    identify,
    nominal_vector,
    parameter_unit,
    position_errors_m,
    robot_from_vector,
    smr_points,
    true_vector,
)
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.spherical import cartesian_to_spherical, point_covariance
from trackerpose_ros.core.trajectory import TrajectoryParams
from trackerpose_ros.schema import node_parameters
from trackerpose_ros.sim.rig import CompensatorStage, Recording, RigParams, rig_params

NAME = 'robot'
HELP = ('robot kinematic calibration with the emulated tracker: collect, identify, validate, '
        'export')
JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))  # CONTRACT.md /joint_states
DATA_FORMAT = 'trackerpose_robot_calibration_data/1'
RESULT_FORMAT = 'trackerpose_robot_calibration_result/1'
_ROBOT_KEYS = ('dh_a_m', 'dh_d_m', 'dh_alpha_rad', 'dh_theta_offset_rad', 'error_a_m',
               'error_d_m', 'error_alpha_rad', 'error_theta_rad', 'base_position_m',
               'base_rpy_rad', 'flange_to_smr_m')


@dataclass(frozen=True)
class CollectionParams:
    """Timing of one static measurement."""

    # Trackers' static point measurements average for ~0.1–2 s; 0.25 s is 250 samples here.
    move_s: float = param(2.0, 'time to move to the next pose (nothing measured)', 's',
                          low=0.0, high=3600.0)
    settle_s: float = param(0.05, 'wait at the pose before averaging', 's', low=0.0, high=60.0)
    average_s: float = param(0.25, 'averaging window of the tracker readings', 's',
                             low=1e-3, high=60.0)
    min_lock_fraction: float = param(0.5, 'drop a pose locked for less of its window', '',
                                     low=0.0, high=1.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass
class CalibrationData:
    """Collected poses: joint readings, tracker points and how they were measured."""

    stamps_s: np.ndarray           # (n,) rig time at the end of each averaging window
    joint_positions_rad: np.ndarray  # (n, 6) encoder readings
    points_m: np.ndarray           # (n, 3) compensated SMR centre in tracker
    covariances_m2: np.ndarray     # (n, 3, 3)
    raw_spherical: np.ndarray      # (n, 3) mean raw distance [m] (index n0), azimuth, elevation
    air: np.ndarray                # (n, 4) mean sensor T [degC], p [Pa], RH, CO2 [umol/mol]
    refractive_index: np.ndarray   # (n,) n used for the compensation
    samples: np.ndarray            # (n,) readings averaged
    truth_points_m: np.ndarray     # (n, 3) true SMR centre: evaluation only
    nominal_refractive_index: float
    joint_noise_rad: float         # σ of a joint reading (encoder LSB / √12)
    robot: RobotParams             # the emulated robot (nominal tables + injected errors)
    dropped: list[str] = dataclasses.field(default_factory=list)

    def observations(self) -> Observations:
        return Observations(self.joint_positions_rad, self.points_m, self.covariances_m2)


def rig_config(config_path: Path | None = None, scenario: str | None = None,
               seed: int | None = None, sets: tuple[str, ...] = ()) -> dict[str, Any]:
    """The rig config: file (default ``config/rig.yaml``), scenario, seed, ``--set`` items."""
    config = load_config(argparse.Namespace(config=config_path, scenario=scenario, seed=seed))
    return apply_set(config, sets) if sets else config


def compensation_of(config: Mapping[str, Any]) -> tuple[CompensatorParams, Calibration]:
    """The ``environment_compensator`` parameters of ``config`` and its calibration file."""
    params = node_parameters(config, 'environment_compensator')[CompensatorParams]
    calibration = (load_calibration(params.calibration_file) if params.calibration_file
                   else Calibration())
    return params, calibration


def _static_scenario(rig: RigParams, q_rad: np.ndarray) -> Scenario:
    """The rig's scenario with the robot standing at ``q_rad``."""
    still = TrajectoryParams(q_center_rad=tuple(float(v) for v in q_rad),
                             q_amplitude_rad=(0.0,) * 6, ramp_s=0.0)
    return Scenario(dataclasses.replace(rig.scenario, trajectory=still))


def collect_offline(rig: RigParams, poses_rad: np.ndarray,
                    collection: CollectionParams = CollectionParams(), seed: int | None = None,
                    compensation: tuple[CompensatorParams, Calibration] = (
                        CompensatorParams(), Calibration())) -> CalibrationData:
    """Measure each pose with the emulated tracker chain (module docstring).

    ``seed`` (default: the rig's) seeds the tracker, PSD and sensor noise of this collection;
    ``compensation`` is the compensator's parameters and calibration (:func:`compensation_of`).
    """
    timing = rig.scenario.timing
    rate = timing.trigger_rate_hz
    mode = dataclasses.replace(rig.mode, pointing_mode='ideal')
    seed = timing.seed if seed is None else seed
    head_rng = block_rng(seed, 'calibration.head')
    psd_rng = block_rng(seed, 'calibration.psd')
    environment_rng = block_rng(seed, 'calibration.environment')
    compensator = EnvironmentCompensator(*compensation, rate)
    settle = round(collection.settle_s * rate)
    window = max(1, round(collection.average_s * rate))
    env_every = max(1, round(rate / rig.environment_sensors.rate_hz))
    period_s = collection.move_s + (settle + window) / rate
    rows: dict[str, list] = {k: [] for k in ('stamps', 'q', 'points', 'cov', 'raw', 'air',
                                             'index', 'samples', 'truth')}
    dropped = []
    for i, q in enumerate(np.asarray(poses_rad, dtype=float)):
        scenario = _static_scenario(rig, q)
        tracker = TrackerDevice(scenario, rig.head, mode, head_rng)
        psd = PsdDevice(scenario, rig.psd, psd_rng)
        centroid = FpgaCentroid(rig.centroid)
        environment = EnvironmentDevice(scenario, rig.environment_sensors, environment_rng)
        recording = Recording()
        stage = CompensatorStage(compensator, recording)
        tau0_s = i * period_s + collection.move_s
        raw, air = [], []
        for k in range(settle + window):
            tau_s = tau0_s + k / rate
            stamp_s = timing.start_time_s + tau_s
            if k % env_every == 0:
                reading = environment.measure(tau_s)
                stage.on_sample('/env', stamp_s, reading, k)
                if k >= settle:
                    air.append([reading.temperature_c, reading.pressure_pa,
                                reading.relative_humidity, reading.co2_ppm])
            head = tracker.trigger(tau_s, 0.0 if k == 0 else 1.0 / rate, np.zeros(2))
            block, _ = psd.block(tau_s, head.true_angles_rad)
            x_m, y_m, _ = centroid.process(block)
            measurement = tracker.measure(head, np.array([x_m, y_m]))
            if measurement is not None and not np.isnan(measurement[1]):
                stage.on_sample('/tracker/spherical', stamp_s, measurement, k)
                if k >= settle:
                    raw.append(measurement)
        if len(raw) < collection.min_lock_fraction * window:
            dropped.append(f'pose {i}: locked for {len(raw)} of {window} samples')
            continue
        point = recording.values('/tracker/point')[-len(raw):].mean(axis=0)
        distance_m, azimuth_rad, elevation_rad = cartesian_to_spherical(point)
        rows['stamps'].append(stamp_s)
        rows['q'].append(EncoderDevice(scenario, rig.encoder).measure(tau_s))
        rows['points'].append(point)
        rows['cov'].append(point_covariance(
            distance_m, azimuth_rad, elevation_rad, rig.head.distance_noise_m,
            rig.head.encoder_noise_azimuth_rad, rig.head.encoder_noise_elevation_rad)
            / len(raw))
        rows['raw'].append(np.mean(raw, axis=0))
        rows['air'].append(np.mean(air, axis=0) if air else np.full(4, np.nan))
        rows['index'].append(compensator.index)
        rows['samples'].append(len(raw))
        rows['truth'].append(scenario.smr_position(tau_s))
    if not rows['q']:
        raise ValueError('no pose could be measured: ' + '; '.join(dropped))
    return CalibrationData(
        stamps_s=np.array(rows['stamps']), joint_positions_rad=np.array(rows['q']),
        points_m=np.array(rows['points']), covariances_m2=np.array(rows['cov']),
        raw_spherical=np.array(rows['raw']), air=np.array(rows['air']),
        refractive_index=np.array(rows['index']), samples=np.array(rows['samples']),
        truth_points_m=np.array(rows['truth']),
        nominal_refractive_index=compensation[0].nominal_refractive_index,
        joint_noise_rad=lsb_rad(rig.encoder.resolution_bits) / math.sqrt(12.0),
        robot=rig.scenario.robot, dropped=dropped)


def _floats(values: Any) -> Any:
    return np.asarray(values, dtype=float).tolist()


def write_data(path: Path, data: CalibrationData) -> None:
    """Our collection file (YAML): one entry per pose, plus how it was measured."""
    samples = []
    for i in range(len(data.stamps_s)):
        samples.append({
            'stamp_s': float(data.stamps_s[i]),
            'joint_positions_rad': _floats(data.joint_positions_rad[i]),
            'point_m': _floats(data.points_m[i]),
            'covariance_m2': _floats(data.covariances_m2[i].ravel()),
            'raw_spherical': _floats(data.raw_spherical[i]),
            'air': dict(zip(('temperature_c', 'pressure_pa', 'relative_humidity', 'co2_ppm'),
                            _floats(data.air[i]), strict=True)),
            'refractive_index': float(data.refractive_index[i]),
            'samples_averaged': int(data.samples[i]),
            'truth_point_m': _floats(data.truth_points_m[i]),
        })
    document = {
        'format': DATA_FORMAT, 'frame_id': 'tracker', 'joint_names': list(JOINT_NAMES),
        'nominal_refractive_index': float(data.nominal_refractive_index),
        'joint_noise_rad': float(data.joint_noise_rad),
        'robot': to_mapping(data.robot), 'dropped': list(data.dropped), 'samples': samples,
    }
    path.write_text(yaml.safe_dump(document, sort_keys=False, default_flow_style=None,
                                   width=100))


def read_data(path: Path) -> CalibrationData:
    """Inverse of :func:`write_data`."""
    document = yaml.safe_load(Path(path).read_text())
    if not isinstance(document, dict) or document.get('format') != DATA_FORMAT:
        raise ValueError(f'{path}: not a {DATA_FORMAT} file')
    samples = document['samples']

    def column(key: str) -> np.ndarray:
        return np.array([s[key] for s in samples], dtype=float)

    return CalibrationData(
        stamps_s=column('stamp_s'), joint_positions_rad=column('joint_positions_rad'),
        points_m=column('point_m'),
        covariances_m2=column('covariance_m2').reshape(-1, 3, 3),
        raw_spherical=column('raw_spherical'),
        air=np.array([[s['air'][k] for k in ('temperature_c', 'pressure_pa',
                                             'relative_humidity', 'co2_ppm')]
                      for s in samples], dtype=float),
        refractive_index=column('refractive_index'), samples=column('samples_averaged'),
        truth_points_m=column('truth_point_m'),
        nominal_refractive_index=float(document['nominal_refractive_index']),
        joint_noise_rad=float(document['joint_noise_rad']),
        robot=from_mapping(RobotParams, document['robot'], 'robot'),
        dropped=list(document.get('dropped', [])))


def read_pose_list(path: Path) -> np.ndarray:
    """Joint angles from a robot_calibration capture-poses YAML (``joints``/``positions``)."""
    entries = yaml.safe_load(Path(path).read_text())
    poses = []
    for i, entry in enumerate(entries or []):
        by_name = dict(zip(entry.get('joints', []), entry.get('positions', []), strict=False))
        missing = [n for n in JOINT_NAMES if n not in by_name]
        if missing:
            raise ValueError(f'{path}: pose {i} lacks {", ".join(missing)}')
        poses.append([float(by_name[n]) for n in JOINT_NAMES])
    if not poses:
        raise ValueError(f'{path}: no poses')
    return np.array(poses)


def result_document(result: IdentificationResult, robot: RobotParams,
                    params: IdentificationParams, data: CalibrationData) -> dict:
    """The identification as a YAML-ready mapping (see :func:`read_result`)."""
    nominal = nominal_vector(robot)
    report = result.report
    estimated = [{'name': n, 'unit': parameter_unit(n), 'nominal': float(nominal[INDEX[n]]),
                  'value': float(result.vector[INDEX[n]]), 'offset': float(o),
                  'std': float(s)} for n, o, s in zip(result.names, result.offsets, result.std,
                                                      strict=True)]
    residual = np.linalg.norm(result.residuals_m, axis=1)
    return {
        'format': RESULT_FORMAT, 'robot': to_mapping(robot),
        'identification': to_mapping(params), 'estimated': estimated,
        'calibrated_vector': _floats(result.vector),
        'covariance': _floats(result.covariance),
        'identifiability': {
            'rank_all_parameters': report.rank_all, 'rank': report.rank,
            'condition_number': float(report.condition_number),
            'redundant': [r.describe() for r in report.redundant],
            'correlations': [[a, b, float(rho)] for a, b, rho in report.correlations]},
        'fit': {'points': len(data.stamps_s), 'sigma0': float(result.sigma0),
                'rms_residual_m': float(np.sqrt(np.mean(residual ** 2))),
                'max_residual_m': float(residual.max()), 'success': result.success,
                'evaluations': result.evaluations, 'message': result.message},
    }


def read_result(path: Path) -> dict:
    """A result file as a mapping, with ``robot`` as :class:`RobotParams`."""
    document = yaml.safe_load(Path(path).read_text())
    if not isinstance(document, dict) or document.get('format') != RESULT_FORMAT:
        raise ValueError(f'{path}: not a {RESULT_FORMAT} file')
    document['robot'] = from_mapping(RobotParams, document['robot'], 'robot')
    document['calibrated_vector'] = np.array(document['calibrated_vector'], dtype=float)
    return document


def validation_table(robot: RobotParams, calibrated: np.ndarray,
                     data: CalibrationData) -> dict[str, dict[str, float]]:
    """Mean/RMS/max position error [m] of nominal and calibrated kinematics on ``data``.

    Against the tracker points (what a user has) and the true SMR centres (emulator only).
    """
    table = {}
    for model, vector in (('nominal', nominal_vector(robot)), ('calibrated', calibrated)):
        for reference, points in (('tracker', data.points_m), ('truth', data.truth_points_m)):
            stats = error_statistics(position_errors_m(vector, data.joint_positions_rad,
                                                       points))
            table[f'{model}_vs_{reference}'] = stats._asdict()
    return table


class TruthShift(NamedTuple):
    """How far the exported file's emulated robot is from the original over the poses: the
    largest SMR and IMU-origin displacements [m] and flange rotation [rad]."""

    smr_m: float
    imu_m: float
    flange_rad: float

    def describe(self) -> str:
        return (f'SMR {self.smr_m * 1e6:.2f} um, IMU {self.imu_m * 1e6:.1f} um, flange '
                f'{self.flange_rad * 1e6:.1f} urad')


def truth_shift(before: RobotParams, after: RobotParams, q_rad: np.ndarray) -> TruthShift:
    """:class:`TruthShift` of the emulated (true) robot from ``before`` to ``after``."""
    def poses(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        flange = np.array([flange_pose_tracker(robot, q) for q in q_rad])
        imu = flange @ pose_from_xyz_rpy(robot.flange_to_imu_m, robot.flange_to_imu_rpy_rad)
        return flange, imu
    (flange0, imu0), (flange1, imu1) = poses(before), poses(after)
    turn = Rotation.from_matrix(np.swapaxes(flange0[:, :3, :3], 1, 2) @ flange1[:, :3, :3])
    smr = np.linalg.norm(smr_points(true_vector(after), q_rad)
                         - smr_points(true_vector(before), q_rad), axis=1)
    return TruthShift(float(smr.max()),
                      float(np.linalg.norm(imu1[:, :3, 3] - imu0[:, :3, 3], axis=1).max()),
                      float(turn.magnitude().max()))


def calibrated_params_document(robot: RobotParams, calibrated: np.ndarray,
                               names: tuple[str, ...], q_rad: np.ndarray
                               ) -> tuple[dict, TruthShift]:
    """The ``robot.*`` params-file section with the calibrated values, and the truth shift.

    The nominal DH table, base pose and SMR offset become the calibrated ones. In the emulator
    ``error_*`` are rewritten to (true − calibrated) in the calibrated parametrisation
    (:func:`~trackerpose_ros.core.robot_calibration.equivalent_truth`), so the true SMR stays
    where it was but for the base pose and SMR offset, which serve belief and truth alike in
    ``RobotParams`` (their estimation error moves it). What the SMR points cannot identify is
    folded into other parameters (link 6 into the SMR offset, …): the true flange and IMU then
    move. All three are returned, over ``q_rad``.
    """
    truth = equivalent_truth(robot, names, q_rad)
    exported = robot_from_vector(robot, calibrated, truth)
    section = {k: v for k, v in to_mapping(exported).items() if k in _ROBOT_KEYS}
    return {'/**': {'ros__parameters': {'robot': section}}}, truth_shift(robot, exported, q_rad)


def _stamp(stamp_s: float) -> dict[str, int]:
    ns = round(stamp_s * 1e9)
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def export_robot_calibration(data: CalibrationData) -> tuple[list, list]:
    """``(calibration_data, capture_poses)`` in robot_calibration's formats.

    ``calibration_data``: one ``robot_calibration_msgs/CalibrationData`` per pose, as the YAML
    of its fields (``joint_states`` a ``sensor_msgs/JointState``; ``observations``: sensor
    ``tracker`` with the measured point in frame ``tracker``, as a 3-D camera would report it,
    and sensor ``arm`` with the nominal SMR offset in ``tool0``, as ``LedFinder`` reports the
    feature on the chain; unset fields keep their defaults). ``capture_poses``: the
    ``joints``/``positions``/``features`` list ``calibrate`` loads (``poses_from_yaml.cpp``).
    """
    smr = _floats(data.robot.flange_to_smr_m)
    messages, poses = [], []
    for i in range(len(data.stamps_s)):
        stamp = _stamp(float(data.stamps_s[i]))
        position = _floats(data.joint_positions_rad[i])
        x, y, z = _floats(data.points_m[i])
        messages.append({
            'joint_states': {'header': {'stamp': dict(stamp), 'frame_id': ''},
                             'name': list(JOINT_NAMES), 'position': position,
                             'velocity': [], 'effort': []},
            'observations': [
                {'sensor_name': 'tracker', 'features': [
                    {'header': {'stamp': dict(stamp), 'frame_id': 'tracker'},
                     'point': {'x': x, 'y': y, 'z': z}}]},
                {'sensor_name': 'arm', 'features': [
                    {'header': {'stamp': dict(stamp), 'frame_id': 'tool0'},
                     'point': {'x': smr[0], 'y': smr[1], 'z': smr[2]}}]},
            ]})
        poses.append({'joints': list(JOINT_NAMES), 'positions': position,
                      'features': ['tracker']})
    return messages, poses


def export_industrial_calibration(data: CalibrationData) -> tuple[dict, dict]:
    """``(measurements, pose_initial_guesses)`` in industrial_calibration's formats.

    As ``examples/data/kinematic_calibration/`` of ros-industrial/industrial_calibration
    (loaded by ``examples/kinematic_calibration.cpp``): per observation ``camera_joints`` (the
    tracker has none), ``target_joints`` and the camera-to-target ``pose``. The tracker
    measures a point, not a frame: the orientation is the identity and the orientation
    residual must get zero weight (``optimize(problem, orientation_weight=0.0)``).
    """
    measurements = {}
    for i in range(len(data.stamps_s)):
        x, y, z = _floats(data.points_m[i])
        key = str(round(float(data.stamps_s[i]) * 1e9))
        measurements[key] = {
            'camera_joints': [], 'target_joints': _floats(data.joint_positions_rad[i]),
            'pose': {'qw': 1.0, 'qx': 0.0, 'qy': 0.0, 'qz': 0.0, 'x': x, 'y': y, 'z': z}}
    smr = _floats(data.robot.flange_to_smr_m)
    base = data.robot
    quaternion = _quaternion_wxyz(base.base_rpy_rad)
    guesses = {
        'camera_mount_to_camera_guess': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'qw': 1.0, 'qx': 0.0,
                                         'qy': 0.0, 'qz': 0.0},
        'target_mount_to_target_guess': {'x': smr[0], 'y': smr[1], 'z': smr[2], 'qw': 1.0,
                                         'qx': 0.0, 'qy': 0.0, 'qz': 0.0},
        'camera_base_to_target_base_guess': dict(zip(
            ('x', 'y', 'z', 'qw', 'qx', 'qy', 'qz'),
            _floats(base.base_position_m) + quaternion, strict=True)),
    }
    return measurements, guesses


def _quaternion_wxyz(rpy_rad: tuple[float, ...]) -> list[float]:
    x, y, z, w = Rotation.from_euler('xyz', rpy_rad).as_quat()
    return [float(w), float(x), float(y), float(z)]


def _dump(path: Path, document: Any, header: str = '') -> None:
    text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=100)
    path.write_text(header + text)


def _names(text: str | None) -> tuple[str, ...]:
    return tuple(n.strip() for n in (text or '').split(',') if n.strip())


def _field_type(cls: type, name: str) -> Callable[[str], int | float]:
    """The argparse type of an option setting field ``name`` of ``cls``: its type and range."""
    field = next(f for f in dataclasses.fields(cls) if f.name == name)
    return bounded(type(field.default), field.metadata['low'], field.metadata['high'])


def _read(reader: Callable[[Path], Any], path: Path) -> Any:
    """``reader(path)``, with invalid YAML a ``ValueError`` naming the file and the position."""
    try:
        return reader(path)
    except yaml.YAMLError as exc:
        where = yaml_error_position(exc)
        raise ValueError(f'{path}: invalid YAML at {where}' if where
                         else f'{path}: invalid YAML: {exc}') from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``collect``, ``identify``, ``validate`` and ``export`` sub-commands."""
    sub = parser.add_subparsers(dest='robot_action', required=True)
    collect = sub.add_parser('collect', help='measure a pose set with the emulated tracker')
    collect.add_argument('--poses', type=_field_type(PoseSetParams, 'count'), default=50,
                         help='random poses (default %(default)s)')
    collect.add_argument('--pose-list', type=Path,
                         help='robot_calibration capture-poses YAML instead of random poses '
                         '(poses the tracker cannot measure are skipped)')
    collect.add_argument('--out', type=Path, required=True, help='collection file to write')
    collect.add_argument('--config', type=Path, help='rig params file (default config/rig.yaml)')
    collect.add_argument('--scenario', help='scenario merged over the config (e.g. errors)')
    collect.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                         help='override a parameter, as trackerpose rig --set (repeatable)')
    collect.add_argument('--seed', type=bounded(int, 0),
                         help='seed of the rig, the pose set and the noise, >= 0 (default: the '
                              'config)')
    timing = {'move_s': 'time to move to each pose, nothing measured (the robot jumps: this '
                        'only spaces the poses in scenario time, for air drift and occlusion)',
              'settle_s': 'wait at each pose before averaging',
              'average_s': 'averaging window of the tracker readings at each pose'}
    for name, text in timing.items():
        collect.add_argument(f'--{name.replace("_", "-")}', dest=name, metavar='S',
                             type=_field_type(CollectionParams, name),
                             default=getattr(CollectionParams(), name),
                             help=f'{text}, in seconds (default %(default)s)')
    identify_p = sub.add_parser('identify', help='estimate the kinematic parameters')
    identify_p.add_argument('--data', type=Path, required=True, help='collection file')
    identify_p.add_argument('--out', type=Path, required=True, help='result file to write')
    identify_p.add_argument('--estimate', help='comma-separated parameters (default: automatic)')
    identify_p.add_argument('--fix', help='comma-separated parameters to hold at nominal')
    identify_p.add_argument('--prior-length-m', type=float, default=0.0, metavar='M',
                            help='prior σ of every length offset from nominal [m] (default 0: '
                                 'no prior)')
    identify_p.add_argument('--prior-angle-rad', type=float, default=0.0, metavar='RAD',
                            help='prior σ of every angle offset from nominal [rad] (default 0: '
                                 'no prior)')
    check = sub.add_parser('validate', help='nominal vs calibrated on another data set')
    check.add_argument('--result', type=Path, required=True, help="identify's result file")
    check.add_argument('--data', type=Path, required=True, help='validation collection file')
    check.add_argument('--json', type=Path, help='also write the statistics here')
    export = sub.add_parser('export', help='params file + robot_calibration and '
                            'industrial_calibration data')
    export.add_argument('--result', type=Path, required=True, help="identify's result file")
    export.add_argument('--data', type=Path, required=True, help='collection file')
    export.add_argument('--out-dir', type=Path, required=True, metavar='DIR',
                        help='folder for the params file and the data files (created)')


def _collect(args: argparse.Namespace) -> int:
    config = rig_config(args.config, args.scenario, args.seed, tuple(args.set))
    rig = rig_params(config)
    robot = rig.scenario.robot
    seed = rig.scenario.timing.seed
    if args.pose_list is not None:
        poses = _read(read_pose_list, args.pose_list)
        for line in pose_problems(PoseSetParams(), robot, poses):
            print(f'skipped {line}', file=sys.stderr)
        poses = poses[usable(PoseSetParams(), robot, poses)]
        if not len(poses):
            raise ValueError(f'{args.pose_list}: no pose the tracker can measure')
    else:
        poses = random_pose_set(PoseSetParams(count=args.poses), robot,
                                block_rng(seed, 'calibration.poses'))
    collection = CollectionParams(move_s=args.move_s, settle_s=args.settle_s,
                                  average_s=args.average_s)
    data = collect_offline(rig, poses, collection, seed, compensation_of(config))
    for line in data.dropped:
        print(f'dropped {line}', file=sys.stderr)
    write_data(args.out, data)
    print(f'wrote {len(data.stamps_s)} poses to {args.out}')
    return 0


def _identify(args: argparse.Namespace) -> int:
    data = _read(read_data, args.data)
    params = IdentificationParams(estimate=_names(args.estimate), fix=_names(args.fix),
                                  prior_sigma_length_m=args.prior_length_m,
                                  prior_sigma_angle_rad=args.prior_angle_rad,
                                  joint_noise_rad=data.joint_noise_rad)
    result = identify(data.robot, data.observations(), params)
    document = result_document(result, data.robot, params, data)
    _dump(args.out, document)
    report = document['identifiability']
    print(f'estimated {len(result.names)} parameters from {len(data.stamps_s)} points: '
          f'rank {report["rank"]} (all 33: {report["rank_all_parameters"]}), condition '
          f'number {report["condition_number"]:.3g}, sigma0 {result.sigma0:.3g}, RMS residual '
          f'{document["fit"]["rms_residual_m"] * 1e6:.2f} um')
    for line in report['redundant']:
        print(f'  not estimated: {line}')
    for a, b, rho in report['correlations']:
        print(f'  correlation {a}–{b}: {rho:+.2f}')
    for row in document['estimated']:
        scale, unit = (1e6, 'urad') if row['unit'] == 'rad' else (1e6, 'um')
        print(f'  {row["name"]:10s} {row["offset"] * scale:+10.2f} ± {row["std"] * scale:.2f} '
              f'{unit}')
    print(f'wrote {args.out}')
    return 0


def _validate(args: argparse.Namespace) -> int:
    result = _read(read_result, args.result)
    data = _read(read_data, args.data)
    table = validation_table(result['robot'], result['calibrated_vector'], data)
    print(f'{len(data.stamps_s)} validation poses, position error [um]: mean / RMS / max')
    for key, stats in table.items():
        print(f'  {key:24s} {stats["mean_m"] * 1e6:8.1f} {stats["rms_m"] * 1e6:8.1f} '
              f'{stats["max_m"] * 1e6:8.1f}')
    if args.json is not None:
        args.json.write_text(json.dumps(table, indent=2) + '\n')
    return 0


def _export(args: argparse.Namespace) -> int:
    result = _read(read_result, args.result)
    data = _read(read_data, args.data)
    names = tuple(row['name'] for row in result['estimated'])
    out = args.out_dir
    out.mkdir(parents=True, exist_ok=True)
    params, shift = calibrated_params_document(result['robot'], result['calibrated_vector'],
                                               names, data.joint_positions_rad)
    _dump(out / 'calibrated_robot.params.yaml', params, header=(
        '# Calibrated robot kinematics (trackerpose calibrate robot export): a ROS 2 params\n'
        '# file for --params-file, or `trackerpose rig --scenario THIS_FILE`. dh_*, base_*,\n'
        '# flange_to_smr_m are the identified values; error_* keep the emulated SMR (moved\n'
        '# by the base/SMR estimation error); what the SMR cannot identify is folded into\n'
        f'# other parameters, which moves the true flange and IMU. At most: {shift.describe()}.\n'))
    section = params['/**']['ros__parameters']['robot']
    (out / 'calibrated_robot.set').write_text(''.join(
        f'all.robot.{key}=[{",".join(repr(v) for v in values)}]\n'
        for key, values in section.items()))
    calibration_data, capture_poses = export_robot_calibration(data)
    _dump(out / 'calibration_data.yaml', calibration_data)
    _dump(out / 'capture_poses.yaml', capture_poses)
    measurements, guesses = export_industrial_calibration(data)
    _dump(out / 'measurements.yaml', measurements)
    _dump(out / 'pose_initial_guesses.yaml', guesses)
    print(f'wrote {out}/calibrated_robot.params.yaml (its emulated robot moved by at most '
          f'{shift.describe()}: parameters the SMR points cannot identify are folded into '
          'others), calibrated_robot.set (trackerpose rig --set $(cat FILE)), '
          'calibration_data.yaml, capture_poses.yaml, measurements.yaml, '
          'pose_initial_guesses.yaml')
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the sub-command chosen by :func:`add_arguments`; 2 on bad input."""
    action = {'collect': _collect, 'identify': _identify, 'validate': _validate,
              'export': _export}[args.robot_action]
    try:
        return action(args)
    except (OSError, ValueError, KeyError) as exc:
        print(f'trackerpose calibrate robot {args.robot_action}: {exc}', file=sys.stderr)
        return 2

"""Which parameter dataclasses each node reads, and under which prefix.

One table serves three users: the offline runner (build the same block parameters from the same
YAML as the nodes), the config checker (every key of ``config/rig.yaml`` and of a scenario must be
known) and ``trackerpose config defaults`` (render every parameter with its unit and description).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from typing import Any

import yaml

from trackerpose_ros.config import ParameterError
from trackerpose_ros.core.centroid import CentroidParams
from trackerpose_ros.core.clock import RigTiming, TriggerClockParams
from trackerpose_ros.core.compensation import CompensatorParams
from trackerpose_ros.core.distance_modes import DistanceModeParams
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.encoder import EncoderParams
from trackerpose_ros.core.environment import EnvironmentParams, EnvironmentSensorParams
from trackerpose_ros.core.error_models import ErrorParams
from trackerpose_ros.core.fuzzy import FuzzyParams
from trackerpose_ros.core.imu import ImuParams
from trackerpose_ros.core.kinematics import RobotParams
from trackerpose_ros.core.lqr import LqrParams
from trackerpose_ros.core.mirror_control import MirrorControlParams
from trackerpose_ros.core.obstacles import ObstacleParams
from trackerpose_ros.core.occlusion import OcclusionParams
from trackerpose_ros.core.params import closest_names, from_mapping
from trackerpose_ros.core.pid import PidParams
from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams
from trackerpose_ros.core.psd import PsdParams
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.tracker_status import TrackerStatusParams
from trackerpose_ros.core.trajectory import TrajectoryParams
from trackerpose_ros.core.transport import LinkParams
from trackerpose_ros.core.visibility import VisibilityParams
from trackerpose_ros.core.warmup import WarmupParams
from trackerpose_ros.sim.fusion_stage import FusionCalibrationParams, FusionOutputParams

SHARED = '/**'
COMPENSATOR = 'environment_compensator'
FUSION = 'ekf_fusion'
Group = tuple[str, type]

# The /** section: read by every node that evaluates the scenario model.
SHARED_GROUPS: tuple[Group, ...] = (
    ('', RigTiming), ('robot.', RobotParams), ('trajectory.', TrajectoryParams),
    ('environment.', EnvironmentParams), ('occlusion.', OcclusionParams),
    ('errors.', ErrorParams), ('obstacles.', ObstacleParams))

NODE_GROUPS: dict[str, tuple[Group, ...]] = {
    'trigger_clock': (('', TriggerClockParams),),
    'robot_motion': (),
    'tracker_head': (('', TrackerModeParams), ('head.', TrackerHeadParams), ('', LinkParams),
                     ('distance.', DistanceModeParams), ('visibility.', VisibilityParams),
                     ('status.', TrackerStatusParams), ('warmup.', WarmupParams)),
    'psd_adc_emulator': (('psd.', PsdParams),),
    'fpga_centroid': (('', CentroidParams),),
    'imu_publisher': (('', ImuParams), ('', LinkParams)),
    'encoder_publisher': (('', EncoderParams), ('', LinkParams)),
    'environment_sensors': (('', EnvironmentSensorParams), ('', LinkParams)),
    'environment_compensator': (('', CompensatorParams),
                                ('uncertainty.', PointUncertaintyParams)),
    'ekf_fusion': (('', EkfParams), ('', FusionOutputParams), ('', FusionCalibrationParams)),
    'mirror_controller': (('', MirrorControlParams), ('pid.', PidParams), ('lqr.', LqrParams),
                          ('fuzzy.', FuzzyParams), ('model.', TrackerHeadParams)),
}

# ROS parameters every node has that no block owns.
ROS_PARAMETERS = frozenset({'use_sim_time'})


def flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML mappings → dotted parameter names, as rcl reads a params file."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _split(values: Mapping[str, Any], groups: tuple[Group, ...],
           context: str) -> tuple[dict[Group, dict[str, Any]], set[str]]:
    """Assign dotted names to groups (longest prefix first); return what no group claims."""
    assigned: dict[Group, dict[str, Any]] = {g: {} for g in groups}
    unclaimed = set()
    ordered = sorted(groups, key=lambda g: -len(g[0]))
    for name, value in values.items():
        for group in ordered:
            prefix, cls = group
            field = name[len(prefix):]
            if name.startswith(prefix) and field in {f.name for f in dataclasses.fields(cls)}:
                assigned[group][field] = value
                break
        else:
            unclaimed.add(name)
    return assigned, unclaimed


def _build(cls: type, prefix: str, values: Mapping[str, Any], node: str,
           own: Collection[str]) -> Any:
    """``cls`` from ``values`` (by field name); a bad value raises :class:`ParameterError`
    naming the section it comes from: ``node`` for the ``own`` fields, ``/**`` for the others."""
    try:
        return from_mapping(cls, values)
    except ValueError as exc:
        combined = exc
    for field, value in values.items():
        try:
            from_mapping(cls, {field: value})
        except ValueError as exc:
            section = node if field in own else SHARED
            raise ParameterError(f'{section}.{prefix}{exc}', section, [prefix + field]) from None
    # No value is bad alone but their combination is: the node's, if it set any of them.
    section, fields = (node, own) if own else (SHARED, values)
    raise ParameterError(f'{section}.{prefix}{combined}', section, [prefix + f for f in fields])


def _with_suggestions(unknown: set[str], groups: tuple) -> str:
    """The ``unknown`` names, each with the closest declared ones of ``groups``."""
    declared = sorted({prefix + f.name for prefix, cls in groups for f in dataclasses.fields(cls)})
    named = []
    for name in sorted(unknown):
        close = closest_names(name, declared)
        named.append(f'{name} (did you mean {" or ".join(close)}?)' if close else name)
    return ', '.join(named)


def node_parameters(config: Mapping[str, Any], node: str) -> dict[type, Any]:
    """The validated parameter objects of ``node`` from a rig config (shared + own section).

    Node values override shared ones, as rcl does with a ``/**`` section. Unknown keys in the
    node's own section and bad values raise :class:`~trackerpose_ros.config.ParameterError`
    naming them and the section they are in (the node's, or ``/**`` for a shared value).
    """
    shared = flatten(config.get(SHARED, {}).get('ros__parameters', {}))
    own = flatten(config.get(node, {}).get('ros__parameters', {}))
    groups = SHARED_GROUPS + NODE_GROUPS[node]
    assigned, _ = _split({**shared, **own}, groups, node)
    own_assigned, unknown_own = _split(own, groups, node)
    unknown_own -= ROS_PARAMETERS
    if unknown_own:
        raise ParameterError(f'unknown parameter(s) of {node}: '
                             f'{_with_suggestions(unknown_own, groups)}', node, unknown_own)
    return {cls: _build(cls, prefix, values, node, own_assigned[prefix, cls])
            for (prefix, cls), values in assigned.items()}


def check_config(config: Mapping[str, Any]) -> None:
    """Raise :class:`~trackerpose_ros.config.ParameterError` for an unknown key or invalid value
    anywhere in ``config`` (the shared section also on its own, as in a scenario)."""
    shared = flatten(config.get(SHARED, {}).get('ros__parameters', {}))
    all_groups = SHARED_GROUPS + tuple(g for gs in NODE_GROUPS.values() for g in gs)
    assigned, unknown = _split(shared, all_groups, SHARED)
    unknown -= ROS_PARAMETERS
    if unknown:
        raise ParameterError(f'unknown shared parameter(s): '
                             f'{_with_suggestions(unknown, all_groups)}', SHARED, unknown)
    for (prefix, cls), values in assigned.items():
        _build(cls, prefix, values, SHARED, ())
    motions: set[tuple[TrajectoryParams, RobotParams]] = set()  # each checked once
    for node in config:
        if node == SHARED:
            continue
        if node not in NODE_GROUPS:
            continue  # nodes without block parameters (user nodes, recorder) are checked by ROS
        groups = node_parameters(config, node)
        sensor = SENSOR_RATES.get(node)
        if sensor is not None:
            _check_sensor_rate(node, groups[sensor].rate_hz, groups[RigTiming])
        motion = (groups.get(TrajectoryParams), groups.get(RobotParams))
        if None not in motion and motion not in motions:
            motions.add(motion)
            _check_joint_limits(config, node, *motion)


# Sensor nodes and the parameter group of their rate, which must divide the trigger rate.
SENSOR_RATES: dict[str, type] = {'imu_publisher': ImuParams, 'encoder_publisher': EncoderParams,
                                 'environment_sensors': EnvironmentSensorParams}


def _check_joint_limits(config: Mapping[str, Any], node: str, trajectory: TrajectoryParams,
                        robot: RobotParams) -> None:
    """:class:`ParameterError` if the trajectory takes a joint beyond the robot's limits (the
    robot would run past them silently)."""
    from trackerpose_ros.core.trajectory import joint_range_rad

    low, high = joint_range_rad(trajectory)
    for i, (q_low, q_high, limit_low, limit_high) in enumerate(zip(
            low.tolist(), high.tolist(), robot.joint_lower_rad, robot.joint_upper_rad,
            strict=True)):
        if q_low < limit_low or q_high > limit_high:
            section = node if {'trajectory', 'robot'} & set(
                config.get(node, {}).get('ros__parameters', {})) else SHARED
            raise ParameterError(
                f'trajectory: joint {i + 1} swings over [{q_low:.4g}, {q_high:.4g}] rad '
                f'(q_center_rad ± q_amplitude_rad), beyond robot.joint_lower_rad / '
                f'joint_upper_rad [{limit_low:.4g}, {limit_high:.4g}]', section,
                ['trajectory.q_center_rad', 'trajectory.q_amplitude_rad',
                 'robot.joint_lower_rad', 'robot.joint_upper_rad'])


def _check_sensor_rate(node: str, rate_hz: float, timing: RigTiming) -> None:
    """:class:`ParameterError` naming ``NODE.rate_hz`` unless the sensor samples on every n-th
    trigger (what the node would refuse at start-up)."""
    from trackerpose_ros.core.clock import TriggerClock

    try:
        TriggerClock(timing).decimation(rate_hz)
    except ValueError as exc:
        raise ParameterError(f'{node}.rate_hz: {exc}', node, ['rate_hz']) from None


def check_sections(config: Mapping[str, Any]) -> None:
    """:class:`~trackerpose_ros.config.ParameterError` for a section the rig could not start:
    neither ``/**``, a rig node (``graph.NODE_NAMES``) nor a node with its own ``command``."""
    from trackerpose_ros.graph import NODE_NAMES

    for name, section in config.items():
        if name == SHARED or name in NODE_NAMES or 'command' in (section or {}):
            continue
        close = closest_names(name, NODE_NAMES, n=1)
        hint = f'; did you mean {close[0]}?' if close else ''
        raise ParameterError(f'section {name!r} is not a rig node and has no command{hint} (a '
                             'node of your own needs "command:", or --remote if it runs '
                             'elsewhere)', name, ())


def check_calibration_file(config: Mapping[str, Any]) -> None:
    """What ``environment_compensator`` and ``ekf_fusion`` would only find at start-up: their
    ``calibration_file`` must load, and hold every section the compensator's parameters need
    (``ValueError`` naming the parameter; a relative path is taken from the current directory,
    as the nodes do)."""
    from trackerpose_ros.calibration.files import load_calibration
    from trackerpose_ros.core.compensation import Calibration, check_calibration

    if COMPENSATOR in config:
        params = node_parameters(config, COMPENSATOR)[CompensatorParams]
        calibration = Calibration()
        if params.calibration_file:
            try:
                calibration = load_calibration(params.calibration_file)
            except ValueError as exc:
                raise ValueError(f'parameter {COMPENSATOR}.calibration_file: {exc}') from None
        try:
            check_calibration(params, calibration)
        except ValueError as exc:
            raise ValueError(f'parameter {COMPENSATOR}.{exc}') from None
    if FUSION in config:
        path = node_parameters(config, FUSION)[FusionCalibrationParams].calibration_file
        try:
            if path:
                load_calibration(path)
        except ValueError as exc:
            raise ValueError(f'parameter {FUSION}.calibration_file: {exc} (the rig gives '
                             f"{FUSION} the compensator's file unless the config sets one; "
                             f"--set {FUSION}.calibration_file='' runs it without)") from None


def config_problems(config: Mapping[str, Any]) -> list[ValueError]:
    """Every problem :func:`check_sections`, :func:`check_config` and
    :func:`check_calibration_file` find in ``config``, where they stop at the first: each
    section is checked on its own (with the shared one), so one bad node does not hide another.
    A problem of the shared section is listed once; the nodes are then checked without it (it
    would hide their own problems)."""
    problems: list[ValueError] = []

    def collect(check: Any, part: Mapping[str, Any]) -> bool:
        try:
            check(part)
        except ValueError as exc:
            if str(exc) not in map(str, problems):
                problems.append(exc)
            return False
        return True

    shared = {SHARED: config[SHARED]} if SHARED in config else {}
    if not collect(check_config, shared):
        shared = {}
    for name, section in config.items():
        if name == SHARED:
            continue
        collect(check_sections, {name: section})
        collect(check_config, {**shared, name: section})
    collect(check_calibration_file, config)
    return problems


def _render_group(prefix: str, cls: type, indent: str) -> list[str]:
    lines = []
    if prefix:
        lines.append(f'{indent}{prefix.rstrip(".")}:')
        indent += '  '
    for f in dataclasses.fields(cls):
        meta = f.metadata
        unit = f' [{meta["unit"]}]' if meta.get('unit') else ''
        value = list(f.default) if isinstance(f.default, tuple) else f.default
        text = yaml.safe_dump({f.name: value}, default_flow_style=True, width=1000).strip()[1:-1]
        lines.append(f'{indent}{text}  # {meta["description"]}{unit}')
    return lines


def render_node(node: str) -> str:
    """The parameters of ``node`` with their defaults, units and descriptions (params-file
    lines)."""
    lines = []
    for prefix, cls in NODE_GROUPS.get(node, ()):
        lines += _render_group(prefix, cls, '  ')
    return '\n'.join(lines or ['  (none in the rig schema: see its README section)']) + '\n'


def render_defaults() -> str:
    """Every parameter of the rig with its default, unit and description, as a params file."""
    lines = [f'{SHARED}:', '  ros__parameters:', '    use_sim_time: true']
    for prefix, cls in SHARED_GROUPS:
        lines += _render_group(prefix, cls, '    ')
    for node, groups in NODE_GROUPS.items():
        lines += [f'{node}:', '  ros__parameters:']
        if node == 'trigger_clock':
            lines.append('    use_sim_time: false')
        for prefix, cls in groups:
            lines += _render_group(prefix, cls, '    ')
        if not groups:
            lines.append('    use_sim_time: true')
    return '\n'.join(lines) + '\n'

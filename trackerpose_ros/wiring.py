"""What the orchestrator sets on the nodes for a clock mode, from the config and the nodes that
take part (wherever they run).

Lockstep (:func:`wire_trigger_clock`): the trigger clock's lockstep topics, pipelining and
subscriber count, and on the nodes the waits and input lags that make a run independent of
arrival order (the head waits for its command, the controller for its encoders, the
compensator's air readings and the controller's distance and fused pose lag behind, ekf_fusion
holds its first estimates; with delayed sensors the fused pose may lag by their delay).
Realtime: one command latency for the head and the controller. Values the config sets are kept.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from trackerpose_ros import config as cfg
from trackerpose_ros.core.clock import RigTiming, TriggerClock, TriggerClockParams
from trackerpose_ros.core.ekf import SENSOR_FIELDS, EkfParams, sensor_rate_hz, sensor_timeout_s
from trackerpose_ros.core.encoder import EncoderParams
from trackerpose_ros.core.environment import EnvironmentSensorParams
from trackerpose_ros.core.imu import ImuParams
from trackerpose_ros.core.transport import LinkParams
from trackerpose_ros.graph import NODE_NAMES, TRIGGER_CLOCK, node_spec
from trackerpose_ros.schema import COMPENSATOR, FUSION, node_parameters
from trackerpose_ros.sim.fusion_stage import FusionOutputParams

COMMAND_LATENCY = 'command_latency_triggers'
PIPELINED_OUTPUT = '/fusion/odom'
# Wall time a command may take from trigger to head in a realtime graph: the trigger → command
# p99 measured on the 2-core machine is 5–30 ms under load (README, Performance).
REALTIME_COMMAND_BUDGET_S = 0.02


def set_param(config: dict[str, Any], node: str, name: str, value: Any) -> dict[str, Any]:
    """``config`` with parameter ``name`` (possibly dotted) of ``node`` set to ``value``, nested
    as the config's own sections are."""
    for part in reversed(name.split('.')):
        value = {part: value}
    return cfg.deep_merge(config, {node: {cfg.PARAMS: value}})


def has_param(config: Mapping[str, Any], node: str, name: str) -> bool:
    try:
        cfg.get_param(config, node, name)
    except KeyError:
        return False
    return True


def node_role(config: Mapping[str, Any], name: str) -> tuple[bool, str | None]:
    """Whether node ``name`` samples ``/rig/trigger``, and the topic closing its lockstep loop.

    From ``graph.NODE_SPECS``, overridden by the section's ``samples_trigger`` and
    ``lockstep_output`` keys (``''``: none); nodes outside ``NODE_SPECS`` default to neither.
    """
    spec = node_spec(name) if name in NODE_NAMES else None
    section = config.get(name, {})
    samples = section.get('samples_trigger', spec is not None and spec.samples_trigger)
    output = section.get('lockstep_output', spec.lockstep_output if spec else None) or None
    if not isinstance(samples, bool):
        raise ValueError(f'section {name}: samples_trigger must be true or false, got {samples!r}')
    if output is not None and not (isinstance(output, str) and output.startswith('/')):
        raise ValueError(f'section {name}: lockstep_output must be an absolute topic name or '
                         f'empty, got {output!r}')
    return samples, output


def wire_trigger_clock(config: Mapping[str, Any], participants: Iterable[str],
                       extra_trigger_subscribers: int = 0) -> dict[str, Any]:
    """Set the trigger clock's lockstep topics and subscriber count from the participants.

    ``participants`` are the rig's nodes wherever they run (:func:`node_role` says what each
    contributes). Values the config sets explicitly are kept.
    """
    out = cfg.deep_merge({}, config)
    if TRIGGER_CLOCK not in out:
        return out
    participants = list(participants)
    roles = [node_role(out, n) for n in participants]
    if not has_param(out, TRIGGER_CLOCK, 'lockstep_wait_topics'):
        topics = [output for _, output in roles if output]
        out = set_param(out, TRIGGER_CLOCK, 'lockstep_wait_topics', topics)
    if not has_param(out, TRIGGER_CLOCK, 'wait_for_subscribers'):
        count = sum(samples for samples, _ in roles) + extra_trigger_subscribers
        out = set_param(out, TRIGGER_CLOCK, 'wait_for_subscribers', count)
    lockstep = out[TRIGGER_CLOCK].get(cfg.PARAMS, {}).get('mode') == 'lockstep'
    waits = cfg.get_param(out, TRIGGER_CLOCK, 'lockstep_wait_topics')
    if lockstep and PIPELINED_OUTPUT in waits and not has_param(out, TRIGGER_CLOCK,
                                                                  'lockstep_pipelined_topics'):
        # mirror_controller reads /fusion/odom two triggers old (core.mirror_control), so the
        # fusion of t_k may overlap trigger k+1: +30-50 % lockstep triggers per second.
        out = set_param(out, TRIGGER_CLOCK, 'lockstep_pipelined_topics', [PIPELINED_OUTPUT])
    if lockstep and PIPELINED_OUTPUT in waits:
        out = _pipeline_delayed_fusion(out)
        # Both sensors deliver in lockstep (their first samples at trigger 0 or after their link
        # delay, inside the pipeline lag): the first estimates need no placeholders, so they do
        # not depend on which sample came first. The host with the trigger clock knows every
        # participant; another host (trackerpose rig --nodes …) goes by the config's sections.
        sensors = ('imu_publisher', 'encoder_publisher')
        known = set(participants) if TRIGGER_CLOCK in participants else set(out)
        if 'ekf_fusion' in out and all(n in known for n in sensors) \
                and not has_param(out, 'ekf_fusion', 'await_first_samples'):
            out = set_param(out, 'ekf_fusion', 'await_first_samples', True)
    if lockstep and 'tracker_head' in out and not has_param(out, 'tracker_head',
                                                               'wait_for_command'):
        # The command stamped t_k must drive the motors over [t_k, t_k+1] whatever the arrival
        # order: the head waits for it (only in closed_loop pointing; ideal mode ignores it).
        # Not when no mirror_controller takes part (--exclude it and run yours outside the
        # rig): the head would wait command_timeout_s at every trigger, 1 trigger/s.
        out = set_param(out, 'tracker_head', 'wait_for_command',
                        'mirror_controller' in participants)
    head_delay = _stamp_lag_triggers(out, 'tracker_head')
    if lockstep and head_delay and 'mirror_controller' in out \
            and not has_param(out, 'mirror_controller', 'distance_lag_triggers'):
        # The head's readings of t_k go out D triggers later: the distance a command uses must
        # be older than that (the default lag of 2 plus D).
        out = set_param(out, 'mirror_controller', 'distance_lag_triggers', head_delay + 2)
    if lockstep and 'mirror_controller' in out and not has_param(out, 'mirror_controller',
                                                                    'wait_for_encoders'):
        out = set_param(out, 'mirror_controller', 'wait_for_encoders', True)
    if lockstep and 'environment_compensator' in out and not has_param(
            out, 'environment_compensator', 'reading_lag_s'):
        # A point must not get an air reading or the one before depending on which arrived
        # first: it uses the readings stamped a sensor period (and the link delay) before it.
        out = set_param(out, 'environment_compensator', 'reading_lag_s',
                         environment_reading_lag_s(out))
    if not lockstep:
        out = _set_command_latency(out)
    return out


def _emulated(config: Mapping[str, Any], name: str) -> bool:
    """Node ``name`` is in the config and runs our executable (a node with a command of its
    own emulates nothing of ours)."""
    return name in config and config[name].get('command') is None


def _stamp_lag_triggers(config: Mapping[str, Any], name: str,
                        rate_group: type | None = None) -> int:
    """Triggers by which node ``name``'s samples arrive after their stamp (its ``LinkParams``;
    ``rate_group`` holds its sampling rate, none: every trigger); 0 for a node not ours."""
    if not _emulated(config, name):
        return 0
    groups = node_parameters(config, name)
    decimation = 1 if rate_group is None else TriggerClock(groups[RigTiming]).decimation(
        groups[rate_group].rate_hz)
    return groups[LinkParams].stamp_lag_triggers(decimation)


def fusion_input_delay_triggers(config: Mapping[str, Any]) -> int:
    """The largest stamp lag of ekf_fusion's sensors (head, IMU, encoders), in trigger periods."""
    return max(_stamp_lag_triggers(config, 'tracker_head'),
               _stamp_lag_triggers(config, 'imu_publisher', ImuParams),
               _stamp_lag_triggers(config, 'encoder_publisher', EncoderParams))


def _periods(duration_s: float, rate_hz: float) -> int:
    """Whole trigger periods covering ``duration_s`` (a duration that is a whole number of
    periods up to rounding counts as that number)."""
    return math.ceil(duration_s * rate_hz - 1e-9)


def _pipeline_delayed_fusion(config: dict[str, Any]) -> dict[str, Any]:
    """Lockstep with delayed fusion inputs: ekf_fusion waits for them (its estimate of t_k
    needs the samples of t_k, which go out D triggers later) and for its ``output_delay_s``
    (set to D + 1 periods unless given), so /fusion/odom may lag by the longer of the two plus
    one trigger (``lockstep_pipeline_triggers``), and mirror_controller uses estimates older
    than that lag. Without a delay nothing changes (lag 1, no output delay). Values the config
    sets are kept; the controller follows the trigger clock's lag either way."""
    delay = fusion_input_delay_triggers(config)
    waits = 0
    if _emulated(config, 'ekf_fusion'):
        rate_hz = node_parameters(config, 'ekf_fusion')[RigTiming].trigger_rate_hz
        if delay and not has_param(config, 'ekf_fusion', 'output_delay_s'):
            config = set_param(config, 'ekf_fusion', 'output_delay_s', (delay + 1) / rate_hz)
        output = node_parameters(config, 'ekf_fusion')[FusionOutputParams]
        waits = _periods(output.output_delay_s, rate_hz)
    name = 'lockstep_pipeline_triggers'
    if has_param(config, TRIGGER_CLOCK, name):
        lag = cfg.get_param(config, TRIGGER_CLOCK, name)
    else:
        lag = max(delay, waits) + 1
        if lag > 1:
            config = set_param(config, TRIGGER_CLOCK, name, lag)
    if lag > 1 and 'mirror_controller' in config \
            and not has_param(config, 'mirror_controller', 'odometry_lag_triggers'):
        config = set_param(config, 'mirror_controller', 'odometry_lag_triggers', lag + 1)
    return _outlast_the_pipeline(config, lag)


def _outlast_the_pipeline(config: dict[str, Any], lag: int) -> dict[str, Any]:
    """Lockstep: no sensor of ekf_fusion may time out while the trigger clock runs ahead.

    The fused pose of t_e waits for each sensor's next sample (the history's horizon), and the
    clock may issue triggers up to t_e + L periods meanwhile; the last sample delivered was
    stamped no earlier than t_e minus one period of the sensor, minus one trigger period, and
    arrived no earlier than its stamp. So a sensor held back by a busy node looks silent for up
    to its period plus L + 1 trigger periods: a timeout shorter than that lets the history fuse
    without it, and the estimates then depend on how late its node was scheduled. Each
    timeout the config does not set becomes at least that plus one trigger period (the default
    rig, L = 1, keeps its defaults)."""
    if not _emulated(config, 'ekf_fusion'):
        return config
    groups = node_parameters(config, 'ekf_fusion')
    period_s = 1.0 / groups[RigTiming].trigger_rate_hz
    ekf = groups[EkfParams]
    for sensor, (timeout, _) in SENSOR_FIELDS.items():
        needed_s = 1.0 / sensor_rate_hz(ekf, sensor) + (lag + 2) * period_s
        if not has_param(config, 'ekf_fusion', timeout) \
                and sensor_timeout_s(ekf, sensor) < needed_s:
            config = set_param(config, 'ekf_fusion', timeout, needed_s)
    return config


def _set_command_latency(config: dict[str, Any]) -> dict[str, Any]:
    """Realtime: the head and the controller agree on a command latency (one set in the config
    is copied to the other; neither: :func:`realtime_command_latency_triggers`)."""
    nodes = ('tracker_head', 'mirror_controller')
    if not all(n in config for n in nodes):
        return config
    given = [cfg.get_param(config, n, COMMAND_LATENCY) for n in nodes
             if has_param(config, n, COMMAND_LATENCY)]
    if len(given) == 2:
        return config
    value = given[0] if given else realtime_command_latency_triggers(config)
    for node in nodes:
        config = set_param(config, node, COMMAND_LATENCY, value)
    return config


def realtime_command_latency_triggers(config: Mapping[str, Any]) -> int:
    """The trigger periods spanning :data:`REALTIME_COMMAND_BUDGET_S` of wall time (at least
    one)."""
    clock = node_parameters(config, TRIGGER_CLOCK)
    rig_rate_hz = clock[RigTiming].trigger_rate_hz * clock[TriggerClockParams].real_time_factor
    return max(1, _periods(REALTIME_COMMAND_BUDGET_S, rig_rate_hz))


def environment_reading_lag_s(config: Mapping[str, Any]) -> float:
    """One period of ``environment_sensors`` plus its emulated link delay [s]."""
    groups = node_parameters(config, 'environment_sensors')
    return ((1 + groups[LinkParams].transport_delay_samples)
            / groups[EnvironmentSensorParams].rate_hz)


# What the compensator and the fusion filter assume about the tracker's distance meter, and the
# tracker_head parameter each one mirrors (core.point_uncertainty.DistanceZero).
TRACKER_MODEL = (
    (COMPENSATOR, 'uncertainty.distance_mode', 'distance.mode'),
    (COMPENSATOR, 'uncertainty.adm_accuracy_constant_m', 'distance.adm_accuracy_constant_m'),
    (COMPENSATOR, 'uncertainty.adm_accuracy_per_m', 'distance.adm_accuracy_per_m'),
    (FUSION, 'tracker_distance_mode', 'distance.mode'),
    (FUSION, 'tracker_adm_accuracy_constant_m', 'distance.adm_accuracy_constant_m'),
    (FUSION, 'tracker_adm_accuracy_per_m', 'distance.adm_accuracy_per_m'),
)


def _follow(config: dict[str, Any], node: str, name: str, source: str,
            source_name: str) -> dict[str, Any]:
    """``config`` with ``node.name`` set to ``source.source_name`` where the config sets the
    latter and not the former (the node is in the config)."""
    if node in config and has_param(config, source, source_name) \
            and not has_param(config, node, name):
        return set_param(config, node, name, cfg.get_param(config, source, source_name))
    return config


def wire_tracker_model(config: Mapping[str, Any]) -> dict[str, Any]:
    """The compensator's and the fusion filter's model of the distance meter from the emulated
    ``tracker_head``'s (its mode and ADM accuracy), where the config does not set them: with
    ``--set tracker_head.distance.mode=adm`` alone, both would have modelled the default
    ``ifm_set_by_adm`` tracker. Values the config sets are kept."""
    out = cfg.deep_merge({}, config)
    if not _emulated(out, 'tracker_head'):
        return out
    for node, name, head_name in TRACKER_MODEL:
        out = _follow(out, node, name, 'tracker_head', head_name)
    return out


def wire_calibration(config: Mapping[str, Any]) -> dict[str, Any]:
    """The fusion filter's ``calibration_file`` from the compensator's, where the config does
    not set it: the filter considers the calibration's own uncertainty in its published
    covariance (``sim.fusion_stage``), and the file it must consider is the one the points it
    fuses were compensated with. A value the config sets is kept (also ``''``)."""
    out = cfg.deep_merge({}, config)
    if not _emulated(out, COMPENSATOR):
        return out
    return _follow(out, FUSION, 'calibration_file', COMPENSATOR, 'calibration_file')

"""The offline runner: the rig's blocks wired in-process, in trigger order, without DDS.

The runner builds exactly the devices the nodes build (same parameter groups from the same YAML,
same seeded generators by block name) and calls them in the order a lockstep graph runs them:

    trigger k → tracker_head (head moves with the command of k−1, or of k−1−D with a command
    latency of D periods) → psd_adc_emulator
    → fpga_centroid → mirror_controller (command applied from k+1) → tracker_head spherical
    → measurement stages (compensation, fusion); sensors sample on their decimated triggers.

Stages that later issues add (controller, compensator, fusion) plug in through small protocols.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.centroid import CentroidParams, FpgaCentroid
from trackerpose_ros.core.clock import RigTiming, TriggerClock
from trackerpose_ros.core.command_latency import CommandPipeline
from trackerpose_ros.core.compensation import EnvironmentCompensator
from trackerpose_ros.core.devices import (
    EncoderDevice,
    EnvironmentDevice,
    HeadSample,
    ImuDevice,
    PsdDevice,
    TrackerDevice,
)
from trackerpose_ros.core.distance_modes import DistanceModeParams
from trackerpose_ros.core.encoder import EncoderParams
from trackerpose_ros.core.environment import EnvironmentParams, EnvironmentSensorParams
from trackerpose_ros.core.error_models import ErrorParams
from trackerpose_ros.core.imu import ImuParams
from trackerpose_ros.core.kinematics import RobotParams
from trackerpose_ros.core.mirror_control import ControllerParams, MirrorControl, controller_params
from trackerpose_ros.core.obstacles import ObstacleParams
from trackerpose_ros.core.occlusion import OcclusionParams
from trackerpose_ros.core.psd import PsdParams
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.scenario import Scenario, ScenarioParams
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.tracker_status import TrackerStatusParams
from trackerpose_ros.core.trajectory import TrajectoryParams
from trackerpose_ros.core.transport import LinkParams, SensorSchedule
from trackerpose_ros.core.visibility import VisibilityParams
from trackerpose_ros.core.warmup import WarmupParams
from trackerpose_ros.schema import node_parameters


class HeadController(Protocol):
    """What ``mirror_controller`` does per centroid: spot → motor voltages."""

    def command(self, stamp_s: float, spot_xy_m: np.ndarray, head: HeadSample) -> np.ndarray:
        """Voltages [V] (2,) for azimuth and elevation, applied from the next trigger."""


class Recorder(Protocol):
    """Where a run's signals go: a :class:`Recording`, or a tap of one's own around it."""

    def add(self, name: str, stamp_s: float, value: Any) -> None:
        """Record ``value`` of signal ``name`` stamped ``stamp_s``."""


class Sensors(Protocol):
    """Where the rig takes its sensor samples from: a :class:`SensorSide`, or the
    :class:`~trackerpose_ros.sim.scenario_feed.ScenarioFeed` running one in a worker."""

    def arrivals(self, k: int) -> list[tuple[str, int, Any]]:
        """``(topic, stamp_index, value)`` of every sample arriving at trigger ``k``."""

    def close(self) -> None:
        """Release what the sensors hold."""


class MeasurementStage(Protocol):
    """A stage fed by the rig's measurements (compensator, fusion)."""

    def on_sample(self, topic: str, stamp_s: float, value: Any, k: int) -> None:
        """Receive one arrived sample of ``topic``, stamped ``stamp_s``, at trigger ``k``."""


@dataclass
class Recording:
    """Signals of a run by name: ``stamps_s`` and ``values`` arrays per signal."""

    signals: dict[str, tuple[list[float], list[Any]]] = field(default_factory=dict)

    def add(self, name: str, stamp_s: float, value: Any) -> None:
        signal = self.signals.get(name)
        if signal is None:  # (not setdefault: it would build the empty pair at every call)
            signal = self.signals[name] = ([], [])
        signal[0].append(stamp_s)
        signal[1].append(value)

    def stamps(self, name: str) -> np.ndarray:
        return np.asarray(self.signals[name][0])

    def values(self, name: str) -> np.ndarray:
        return np.asarray(self.signals[name][1])

    def names(self) -> list[str]:
        return sorted(self.signals)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class RigParams:
    """Every block parameter of the rig, grouped as the nodes read them."""

    scenario: ScenarioParams
    head: TrackerHeadParams
    mode: TrackerModeParams
    psd: PsdParams
    centroid: CentroidParams
    imu: ImuParams
    imu_link: LinkParams
    encoder: EncoderParams
    encoder_link: LinkParams
    environment_sensors: EnvironmentSensorParams
    environment_link: LinkParams
    distance: DistanceModeParams = DistanceModeParams()
    visibility: VisibilityParams = VisibilityParams()
    status: TrackerStatusParams = TrackerStatusParams()
    warmup: WarmupParams = WarmupParams()
    # mirror_controller's groups when the config has its section (the closed-loop controller).
    control: ControllerParams | None = None


def rig_params(config: Mapping[str, Any]) -> RigParams:
    """The block parameters of every node of a rig config (ROS params-file mapping)."""
    head = node_parameters(config, 'tracker_head')
    imu = node_parameters(config, 'imu_publisher')
    encoder = node_parameters(config, 'encoder_publisher')
    environment = node_parameters(config, 'environment_sensors')
    return RigParams(
        scenario=ScenarioParams(timing=head[RigTiming], robot=head[RobotParams],
                                trajectory=head[TrajectoryParams],
                                environment=head[EnvironmentParams],
                                occlusion=head[OcclusionParams], errors=head[ErrorParams],
                                obstacles=head[ObstacleParams]),
        head=head[TrackerHeadParams], mode=head[TrackerModeParams],
        psd=node_parameters(config, 'psd_adc_emulator')[PsdParams],
        centroid=node_parameters(config, 'fpga_centroid')[CentroidParams],
        imu=imu[ImuParams], imu_link=imu[LinkParams],
        encoder=encoder[EncoderParams], encoder_link=encoder[LinkParams],
        environment_sensors=environment[EnvironmentSensorParams],
        environment_link=environment[LinkParams], distance=head[DistanceModeParams],
        visibility=head[VisibilityParams], status=head[TrackerStatusParams],
        warmup=head[WarmupParams],
        control=(controller_params(node_parameters(config, 'mirror_controller'))
                 if 'mirror_controller' in config else None))


class SensorSide:
    """The rig's sensors with their transport: ``/imu/data``, ``/joint_states``, ``/env`` (the
    blocks of ``imu_publisher``, ``encoder_publisher`` and ``environment_sensors``).

    They depend on scenario time alone, never on the closed loop, so they can run ahead of it
    (:class:`~trackerpose_ros.sim.scenario_feed.ScenarioFeed`).
    """

    def __init__(self, params: RigParams, scenario: Scenario, clock: TriggerClock) -> None:
        seed = params.scenario.timing.seed
        self.clock = clock
        self.imu = ImuDevice(scenario, params.imu, block_rng(seed, 'imu'))
        self.encoders = EncoderDevice(scenario, params.encoder)
        self.environment = EnvironmentDevice(scenario, params.environment_sensors,
                                             block_rng(seed, 'environment'))
        self.schedules: list[tuple[str, SensorSchedule, Callable[[int], Any]]] = [
            ('/imu/data', SensorSchedule(params.imu_link, clock.decimation(params.imu.rate_hz)),
             self._at_trigger(self.imu.measure)),
            ('/joint_states', SensorSchedule(params.encoder_link, clock.decimation(
                params.encoder.rate_hz)), self._at_trigger(self.encoders.measure)),
            ('/env', SensorSchedule(params.environment_link, clock.decimation(
                params.environment_sensors.rate_hz)), self._at_trigger(self.environment.measure)),
        ]

    def _at_trigger(self, measure: Callable[[float], Any]) -> Callable[[int], Any]:
        """``measure(τ)`` as a function of the trigger index."""
        return lambda k: measure(self.clock.scenario_time_s(k))

    def arrivals(self, k: int) -> list[tuple[str, int, Any]]:
        """``(topic, stamp_index, value)`` of every sample arriving at trigger ``k``, in the
        order the rig delivers them; call once per trigger, in order."""
        out = []
        for topic, schedule, take in self.schedules:
            for stamp_index, value in schedule.on_trigger(k, take):
                out.append((topic, stamp_index, value))
        return out

    def close(self) -> None:
        """Nothing to release (in-process)."""


class Rig:
    """The rig's devices in trigger order.

    Parameters
    ----------
    params : RigParams
        Block parameters (see :func:`rig_params`).
    controller : HeadController, optional
        The closed-loop controller; by default, in ``closed_loop`` pointing mode, the
        ``mirror_controller`` of the config (``params.control``), which is then required.
    stages : list of MeasurementStage
        Consumers of the measurements (``/tracker/status``, ``/tracker/spherical``,
        ``/imu/data``, ``/joint_states``, ``/env``), called as the graph would deliver them.
    scenario : Scenario, optional
        The scenario model to sample (default: ``Scenario(params.scenario)``); calibration
        procedures pass one with the SMR held in a fixed nest.
    parallel : bool
        Evaluate the scenario's trigger blocks and the sensors in a worker process one block
        ahead (:class:`~trackerpose_ros.sim.scenario_feed.ScenarioFeed`; the same values, on the
        second core); not with a ``scenario`` of one's own. :meth:`close` (or ``with``) ends it.
    """

    def __init__(self, params: RigParams, controller: HeadController | None = None,
                 stages: list[MeasurementStage] | None = None,
                 scenario: Scenario | None = None, parallel: bool = False) -> None:
        if params.mode.pointing_mode == 'closed_loop' and controller is None \
                and params.control is not None:
            # The config's mirror_controller; it also reads /tracker/spherical (its distance).
            controller = MirrorControl(params.control, 1.0 / params.scenario.timing.trigger_rate_hz)
            stages = [controller, *(stages or [])]
        if params.mode.pointing_mode == 'closed_loop' and controller is None:
            raise ValueError('closed_loop pointing needs a controller')
        self.params = params
        timing = params.scenario.timing
        seed = timing.seed
        self.clock = TriggerClock(timing)
        self.scenario = scenario if scenario is not None else Scenario(params.scenario)
        # Generators named as the nodes name theirs, so a run equals a lockstep graph run.
        self.tracker = TrackerDevice(self.scenario, params.head, params.mode,
                                     block_rng(seed, 'head'), params.distance,
                                     params.visibility, params.status,
                                     block_rng(seed, 'distance'), params.warmup)
        self.psd = PsdDevice(self.scenario, params.psd, block_rng(seed, 'psd'))
        self.centroid = FpgaCentroid(params.centroid)
        self.sensors: Sensors
        if parallel:
            if scenario is not None:
                raise ValueError('parallel evaluates the config scenario only, not one of '
                                 'your own')
            from trackerpose_ros.sim.scenario_feed import ScenarioFeed
            self.sensors = feed = ScenarioFeed(params)
            self.scenario.table.source = feed.trigger_block
        else:
            self.sensors = SensorSide(params, self.scenario, self.clock)
        self.controller = controller
        self.stages = list(stages or [])
        self.voltages_v = np.zeros(2)
        latency = params.mode.command_latency_triggers
        self.pipeline = CommandPipeline(latency) if latency else None
        self.k = 0

    def close(self) -> None:
        """End the worker process of a ``parallel`` rig (nothing otherwise)."""
        self.sensors.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _deliver(self, topic: str, stamp_index: int, value: Any, recording: Recorder) -> None:
        stamp_s = self.clock.stamp_ns(stamp_index) * 1e-9
        recording.add(topic, stamp_s, value)
        for stage in self.stages:
            stage.on_sample(topic, stamp_s, value, self.k)

    def step(self, recording: Recorder) -> None:
        """Run trigger ``self.k`` through every block."""
        k = self.k
        tau_s = self.clock.scenario_time_s(k)
        stamp_s = self.clock.stamp_ns(k) * 1e-9
        # As tracker_head computes it from the stamps (the same float, so the same motor step).
        dt_s = 0.0 if k == 0 else (self.clock.stamp_ns(k) - self.clock.stamp_ns(k - 1)) * 1e-9
        recording.add('/rig/truth/odom', stamp_s, self.scenario.smr_position(tau_s))
        voltages_v = self.voltages_v
        if self.pipeline is not None:
            voltages_v, _ = self.pipeline.voltages_for(k)
        head = self.tracker.trigger(tau_s, dt_s, voltages_v)
        recording.add('/rig/truth/head', stamp_s, head.true_angles_rad)
        recording.add('/tracker/head/joint_states', stamp_s, head.encoder_angles_rad)
        rows, _ = self.psd.block_rows(tau_s, head.true_angles_rad)
        x_m, y_m, signal = self.centroid.process_rows(rows)
        spot = np.array([x_m, y_m])
        recording.add('/psd/centroid', stamp_s, (x_m, y_m, signal))
        if self.controller is not None:
            self.voltages_v = np.asarray(self.controller.command(stamp_s, spot, head), float)
            recording.add('/tracker/head/command', stamp_s, self.voltages_v)
            if self.pipeline is not None:
                self.pipeline.add(k, self.voltages_v)
        reading = self.tracker.read(head, spot)
        self._deliver('/tracker/status', k, (reading.status, reading.state, reading.phase),
                      recording)
        if reading.ok:
            self._deliver('/tracker/spherical', k, reading.spherical, recording)
        for topic, stamp_index, value in self.sensors.arrivals(k):
            self._deliver(topic, stamp_index, value, recording)
        self.k += 1

    def run(self, duration_s: float, progress: Callable[[float], None] | None = None,
            recording: Recorder | None = None) -> Any:
        """Run ``duration_s`` of rig time into ``recording`` (default: a new :class:`Recording`),
        which is returned; ``progress(fraction)`` is called about every 5 %."""
        recording = recording if recording is not None else Recording()
        n = round(duration_s * self.params.scenario.timing.trigger_rate_hz)
        every = max(1, n // 20)
        for i in range(n):
            self.step(recording)
            if progress is not None and (i + 1) % every == 0:
                progress((i + 1) / n)
        return recording


class CompensatorStage:
    """``environment_compensator`` in the runner: ``/env``, ``/tracker/status`` (its distance
    phase) and ``/tracker/spherical`` in, ``/tracker/point`` recorded into ``recording`` (the
    node's block, called the same way), and with ``covariance`` its position covariance (3, 3)
    as ``/tracker/point_cov``."""

    def __init__(self, compensator: EnvironmentCompensator, recording: Recorder,
                 covariance: bool = False) -> None:
        self.compensator = compensator
        self.recording = recording
        self.covariance = covariance

    def on_sample(self, topic: str, stamp_s: float, value: Any, k: int) -> None:
        if topic == '/env':
            for quantity, reading in (('temperature', value.temperature_c),
                                      ('pressure', value.pressure_pa),
                                      ('humidity', value.relative_humidity),
                                      ('illuminance', value.illuminance_lx)):
                self.compensator.set_reading(quantity, stamp_s, reading)
        elif topic == '/tracker/status':
            self.compensator.zero.observe(value[2])
        elif topic == '/tracker/spherical':
            self.recording.add('/tracker/point', stamp_s,
                               self.compensator.compensate(stamp_s, *value))
            if self.covariance:
                self.recording.add('/tracker/point_cov', stamp_s,
                                   self.compensator.covariance(*value))


def print_progress(label: str) -> Callable[[float], None]:
    """A progress callback printing ``label: NN % (x real time)`` on stderr."""
    start = time.perf_counter()

    def report(fraction: float) -> None:
        elapsed = time.perf_counter() - start
        sys.stderr.write(f'\r{label}: {100 * fraction:5.1f} % ({elapsed:.1f} s)')
        if fraction >= 1.0:
            sys.stderr.write('\n')
        sys.stderr.flush()
    return report

"""``tracker_head``: gimbal motors, angle encoders and distance meter of the laser tracker.

Per trigger k: the head moves over the last period (``closed_loop``: the motors integrate the
voltages last commanded on ``/tracker/head/command``; ``ideal``: the head follows the SMR with a
lag), then publishes its encoder angles on ``/tracker/head/joint_states`` and its true pointing on
``/rig/truth/head`` (read by ``psd_adc_emulator`` to place the spot). When the centroid of trigger
k arrives, the sample's status (``core.tracker_status``) goes out on ``/tracker/status`` and, for
an ``ALL_OK`` sample only, the raw measurement — encoder angles corrected by the PSD offset,
distance of the configured distance mode computed with the nominal index — on
``/tracker/spherical``; both stamped ``t_k`` (same stamp, same transport delay).

``/tracker/status`` (``diagnostic_msgs/DiagnosticArray``, one per sample): ``header.stamp`` is
the sample's stamp; one status, ``name`` ``tracker_head: sample``, ``hardware_id``
``laser_tracker``, ``message`` the sample status (``ALL_OK``, ``SPEED_WARNING``,
``SPEED_EXCEEDED``, ``NO_TARGET``, ``NO_DISTANCE``, ``TRIGGER_TIME_VIOLATION``), ``level`` OK for
``ALL_OK``, WARN for ``SPEED_WARNING``, ERROR otherwise, and the values ``status_code``,
``tracker_state`` (``WARMING_UP``, ``READY``, ``BUSY``, ``NOT_READY``), ``distance_mode`` and
``distance_phase`` (``VALID``, ``LOST``, ``ACQUIRING``, ``HOMING``).

``/tracker/home`` (``std_srvs/Trigger``) starts the homing procedure of the distance meter.

With ``wait_for_command`` (closed_loop, lockstep), trigger k+1 is processed only once the command
stamped t_k has arrived, or after ``command_timeout_s`` of wall time with the latest command
(counted as ``late_commands``).

With ``command_latency_triggers`` D > 0 (closed_loop; the orchestrator sets it in realtime) the
command stamped t_j drives the motors over [t_j+D, t_j+D+1] (``core.command_latency``): commands
must carry their centroid's stamp; one not in by its period is counted as ``late_commands`` and
the head holds the voltages it has. With ``wait_for_command`` as well, trigger k waits for the
command of trigger k−1−D. When more than half of the commands of the last 1000 triggers were
late (the graph does not keep up with the trigger rate on this machine), the head warns, with
what to do, in its log and as an alarm on ``/diagnostics``.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from trackerpose_ros.core.command_latency import CommandPipeline, LateShare
from trackerpose_ros.core.devices import HeadSample, TrackerDevice, TrackerReading
from trackerpose_ros.core.distance_modes import DistanceModeParams, DistancePhase
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.tracker_status import SampleStatus, TrackerState, TrackerStatusParams
from trackerpose_ros.core.transport import DelayLine, LinkParams
from trackerpose_ros.core.visibility import VisibilityParams
from trackerpose_ros.core.warmup import WarmupParams
from trackerpose_ros.nodes.convert import joint_state, joint_values, stamp_ns, time_msg
from trackerpose_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics
from trackerpose_ros.nodes.params import declare_dataclass
from trackerpose_ros.nodes.qos import COMMAND_QOS, STREAM_QOS
from trackerpose_ros.nodes.runner import main_for
from trackerpose_ros.nodes.sampling import TriggerInput
from trackerpose_ros.nodes.scenario import declare_scenario

AXES = ('azimuth', 'elevation')
SPHERICAL = ('distance', 'azimuth', 'elevation')
# Head samples kept while waiting for their centroid (1 s at 1 kHz): a PSD chain that stopped
# must not grow memory.
MAX_PENDING = 1000
LEVELS = {SampleStatus.ALL_OK: OK, SampleStatus.SPEED_WARNING: WARN}
STATUS_KEYS = {s: f'samples_{s.name.lower()}' for s in SampleStatus}
BROKEN = (SampleStatus.NO_TARGET, SampleStatus.SPEED_EXCEEDED)
# A realtime graph that cannot keep up says so this often (wall time), not once per trigger.
LATE_WARNING_PERIOD_S = 10.0


class StatusMessage:
    """The one ``/tracker/status`` message, refilled for every sample (no per-sample objects)."""

    def __init__(self, distance_mode: str) -> None:
        self.values = [KeyValue(key=k) for k in ('status_code', 'tracker_state',
                                                  'distance_mode', 'distance_phase')]
        self.values[2].value = distance_mode
        self.status = DiagnosticStatus(name='tracker_head: sample', hardware_id='laser_tracker',
                                       values=self.values)
        self.msg = DiagnosticArray(status=[self.status])

    def fill(self, reading: TrackerReading, stamp_ns_: int) -> DiagnosticArray:
        self.msg.header.stamp = time_msg(stamp_ns_)
        self.status.level = LEVELS.get(reading.status, ERROR)
        self.status.message = reading.status.name
        self.values[0].value = str(int(reading.status))
        self.values[1].value = reading.state.name
        self.values[3].value = reading.phase.name
        return self.msg


class TrackerHeadNode(Node):
    def __init__(self) -> None:
        super().__init__('tracker_head')
        self.scenario = declare_scenario(self)
        self.mode = declare_dataclass(self, TrackerModeParams)
        self.link = declare_dataclass(self, LinkParams)
        head = declare_dataclass(self, TrackerHeadParams, 'head.')
        distance = declare_dataclass(self, DistanceModeParams, 'distance.')
        visibility = declare_dataclass(self, VisibilityParams, 'visibility.')
        status = declare_dataclass(self, TrackerStatusParams, 'status.')
        warmup = declare_dataclass(self, WarmupParams, 'warmup.')
        seed = self.scenario.params.timing.seed
        self.device = TrackerDevice(self.scenario, head, self.mode, block_rng(seed, 'head'),
                                    distance=distance, visibility=visibility, status=status,
                                    distance_rng=block_rng(seed, 'distance'), warmup=warmup)
        self.voltages_v = np.zeros(2)
        self.command_stamp_ns = -1
        closed_loop = self.mode.pointing_mode == 'closed_loop'
        self.waits = self.mode.wait_for_command and closed_loop
        latency = self.mode.command_latency_triggers if closed_loop else 0
        self.pipeline = CommandPipeline(latency) if latency else None
        self.late_share = LateShare()
        self.warned_late_s: float | None = None
        # Stamps of the last D+1 triggers processed: the newest gives dt, the oldest one's
        # command drives the next trigger (lockstep with wait_for_command).
        self.processed_ns: deque[int] = deque(maxlen=latency + 1)
        self.queue: deque[tuple[int, int]] = deque()
        self.waiting = False
        self.pending: dict[int, tuple[int, HeadSample]] = {}
        self.delay = DelayLine(self.link.transport_delay_samples)
        self.last_tau_s = 0.0
        self.state: tuple[TrackerState, DistancePhase] | None = None
        self.broken = False
        self.diagnostics = Diagnostics(self, 'tracker_head')
        self.diagnostics.set('pointing_mode', self.mode.pointing_mode)
        self.diagnostics.set('distance_mode', distance.mode)
        self.diagnostics.set('wait_for_command', self.waits)
        self.diagnostics.set('command_latency_triggers', latency)
        self.status_msg = StatusMessage(distance.mode)
        self.joint_pub = self.create_publisher(JointState, '/tracker/head/joint_states',
                                               STREAM_QOS)
        self.truth_pub = self.create_publisher(JointState, '/rig/truth/head', STREAM_QOS)
        self.spherical_pub = self.create_publisher(JointState, '/tracker/spherical', STREAM_QOS)
        # One message per topic, refilled per sample (convert: no per-sample message objects).
        self.msgs = {name: JointState() for name in ('truth', 'joints', 'spherical')}
        self.status_pub = self.create_publisher(DiagnosticArray, '/tracker/status', STREAM_QOS)
        self.create_subscription(JointState, '/tracker/head/command', self._on_command,
                                 COMMAND_QOS)
        self.create_subscription(PointStamped, '/psd/centroid', self._on_centroid, STREAM_QOS)
        self.create_service(Trigger, '/tracker/home', self._on_home)
        self.command_timer = self.create_timer(self.mode.command_timeout_s, self._on_late,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.command_timer.cancel()
        self.trigger = TriggerInput(self, self.scenario.params.timing, self.diagnostics,
                                    self._on_trigger)
        az0, el0 = self.device.head.true_angles_rad
        self.get_logger().info(f'{self.mode.pointing_mode} pointing from az {az0:.4f} rad, '
                               f'el {el0:.4f} rad; distance mode {distance.mode}; n0 = '
                               f'{self.mode.nominal_refractive_index:.9f}; wait for command: '
                               f'{self.waits}; command latency {latency} triggers')

    def _on_command(self, msg: JointState) -> None:
        try:
            voltages_v = joint_values(msg, AXES, 'effort')
        except ValueError as exc:
            self.diagnostics.reject('command', str(exc))
            return
        t_ns = stamp_ns(msg.header.stamp)
        if self.pipeline is not None:
            k = self.trigger.clock.index_of(t_ns)
            if k is None:
                self.diagnostics.reject('command', f'stamp {t_ns} ns is not a trigger instant')
                return
            self.pipeline.add(k, voltages_v)
        self.voltages_v = voltages_v
        self.command_stamp_ns = max(self.command_stamp_ns, t_ns)
        if self.queue:
            self._drain()

    def _on_trigger(self, k: int, t_ns: int) -> None:
        self.queue.append((k, t_ns))
        self._drain()

    def _on_late(self) -> None:
        self.command_timer.cancel()
        self.diagnostics.count('late_commands')
        self._drain(late=True)

    def _drain(self, late: bool = False) -> None:
        """Process queued triggers whose command is in (or, ``late``, the first regardless)."""
        while self.queue:
            if self.waits and not late and len(self.processed_ns) == self.processed_ns.maxlen \
                    and self.command_stamp_ns < self.processed_ns[0]:
                if not self.waiting:
                    self.waiting = True
                    self.command_timer.reset()
                return
            late = False
            if self.waiting:
                self.waiting = False
                self.command_timer.cancel()
            self._step(*self.queue.popleft())

    def _step(self, k: int, t_ns: int) -> None:
        dt_s = (t_ns - self.processed_ns[-1]) * 1e-9 if self.processed_ns else 0.0
        self.processed_ns.append(t_ns)
        self.last_tau_s = self.trigger.clock.scenario_time_s(k)
        voltages_v = self.voltages_v
        if self.pipeline is not None:
            voltages_v, on_time = self.pipeline.voltages_for(k)
            if not on_time and not self.waits:   # waiting counts it on the timeout
                self.diagnostics.count('late_commands')
            self._watch_lateness(on_time)
        sample = self.device.trigger(self.last_tau_s, dt_s, voltages_v)
        self.pending[t_ns] = (k, sample)
        if len(self.pending) > MAX_PENDING:
            self.diagnostics.count('centroids_missing')
            del self.pending[min(self.pending)]
        self.truth_pub.publish(joint_state(AXES, t_ns, position=sample.true_angles_rad,
                                           velocity=sample.speeds_radps,
                                           out=self.msgs['truth']))
        self.joint_pub.publish(joint_state(AXES, t_ns, position=sample.encoder_angles_rad,
                                           velocity=sample.speeds_radps,
                                           effort=sample.currents_a, out=self.msgs['joints']))
        for taken_at, reading in self.delay.release(k):
            self._publish(reading, taken_at, t_ns)

    def _watch_lateness(self, on_time: bool) -> None:
        """Say so (at most every LATE_WARNING_PERIOD_S) when the commands keep missing the
        pipeline: the graph is not keeping up with the trigger rate on this machine."""
        share = self.late_share
        share.add(on_time)
        if share.failing:
            now_s = time.monotonic()
            if self.warned_late_s is None or now_s - self.warned_late_s >= LATE_WARNING_PERIOD_S:
                self.warned_late_s = now_s
                text = (f'{100 * share.share:.0f} % of the commands of the last second came '
                        f'after their {self.pipeline.latency_triggers} trigger periods: the '
                        'graph is not keeping up with this trigger rate here and the loop is '
                        'likely to lose the spot; use --clock lockstep --pace 1 (lossless, '
                        'never ahead of the wall clock) or a lower '
                        'trigger_clock.real_time_factor (README: Performance)')
                self.get_logger().warning(text)
                self.diagnostics.alarm('late_commands', text)
        elif self.warned_late_s is not None and share.share < share.threshold / 2:
            self.warned_late_s = None
            self.diagnostics.clear('late_commands')
            self.get_logger().info('commands in time again')

    def _on_centroid(self, msg: PointStamped) -> None:
        t_ns = stamp_ns(msg.header.stamp)
        spot = np.array([msg.point.x, msg.point.y])
        if np.isinf(spot).any():
            # Checked first: a malformed centroid must not use up its sample's slot.
            self.diagnostics.reject('centroid', 'infinite spot position')
            return
        entry = self.pending.pop(t_ns, None)
        if entry is None:
            self.diagnostics.reject('centroid', f'no head sample for stamp {t_ns} ns')
            return
        k, sample = entry
        reading = self.device.read(sample, spot)
        self._report(reading)
        if self.link.transport_delay_samples == 0:
            self._publish(reading, k, t_ns)
        else:
            self.delay.push(k, reading)

    def _report(self, reading: TrackerReading) -> None:
        """Count the sample's status and beam breaks; put state changes on ``/diagnostics``."""
        self.diagnostics.count(STATUS_KEYS[reading.status])
        broken = reading.status in BROKEN
        if broken and not self.broken:
            self.diagnostics.count('beam_breaks')
        self.broken = broken
        state = (reading.state, reading.phase)
        if state == self.state:
            return
        self.state = state
        self.diagnostics.set('tracker_state', reading.state.name)
        self.diagnostics.set('distance_phase', reading.phase.name)
        ready = reading.state == TrackerState.READY
        self.diagnostics.status(OK if ready else WARN, reading.state.name.lower())

    def _publish(self, reading: TrackerReading, taken_at: int, now_ns: int) -> None:
        stamp = self.trigger.clock.stamp_ns(taken_at) if self.link.hardware_sync else now_ns
        self.status_pub.publish(self.status_msg.fill(reading, stamp))
        if reading.ok:
            self.spherical_pub.publish(joint_state(SPHERICAL, stamp, position=reading.spherical,
                                                   out=self.msgs['spherical']))
            self.diagnostics.count('spherical_samples')

    def _on_home(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self.device.request_homing(self.last_tau_s)
        if response.success:
            done_s = self.last_tau_s + self.device.meter.params.homing_time_s
            response.message = f'homing until scenario time {done_s:.3f} s'
            self.diagnostics.count('homing_requests')
        else:
            response.message = 'the ADM needs no homing'
        return response


main = main_for(TrackerHeadNode, 'tracker_head')

if __name__ == '__main__':
    main()

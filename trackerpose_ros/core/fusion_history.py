"""Stamp-ordered fusion with a bounded rewind/replay history (issue 4, part 2).

Time model
----------
Every measurement carries the trigger instant it was sampled at (integer ns) and the instant it
arrived. In ``sync_mode='stamp'`` measurements are fused strictly in stamp order (ties: IMU,
then encoders, then tracker):

* *Waiting, not guessing.* A measurement is fused once every live sensor has delivered up to
  its stamp: the *horizon* is the smallest ``latest stamp + nominal period − 1 ns`` over the
  sensors heard from within their timeout (by arrival time), and at least
  ``newest stamp − history_s`` (nobody is waited for longer than the history). So a sensor with
  a constant transport delay costs latency, not accuracy, and triggers no replay.
* *Rewind and replay.* A measurement whose stamp the filter has already passed (a sensor that
  timed out and came back, a sample overtaken by later ones) rewinds the filter to the
  snapshot taken after the last measurement before it, fuses it, and replays what followed,
  bit for bit the same operations as fusing in order. Older than the history → dropped and
  counted (``too_late``).
* Gate: after ``gate_recovery_count`` consecutive rejections of one sensor its next
  measurement is fused ungated (counted as ``forced``): a run of rejections means the filter
  drifted (a long occlusion), and gating it out forever would lose the sensor.
* Duplicates (same sensor, same stamp) are dropped and counted; stamps older than the
  sensor's newest are counted as ``out_of_order`` and fused in order.

``sync_mode='arrival'`` replaces every stamp by its arrival time and fuses immediately in
arrival order: unsynchronised fusion (the paper's Fig. 4 case).

Input hold: an IMU sample is the process input from the midpoint between it and the previous
sample (or from the filter's time, if later) until the next sample: on the rig's grid (IMU
500 Hz, tracker 1 kHz) this is the trapezoidal rule, second-order accurate, and causal.

Output: the filter stops at every instant of the output grid ``origin + k / output_rate_hz``
(the tracker's trigger instants) and, once all measurements up to that instant are fused,
emits an :class:`~trackerpose_ros.core.ekf.SmrEstimate` stamped with it — also while the
tracker is occluded, so ``/fusion/odom`` keeps the tracker rate. Each instant is emitted once;
a later rewind does not re-emit it.

Initialisation: at the first valid tracker point that has an IMU and an encoder sample at or
before its stamp (or, failing that, once tracker points have come for ``history_s``): position
and its covariance from the point; attitude from the rotation returned by ``fk`` for the latest
encoder sample, if ``fk`` returns one, else ``EkfParams.initial_attitude_xyzw``; the IMU input
from the latest IMU sample. Measurements before it only set these (tracker points before it are
counted as ``empty``); those arriving later with older stamps are too late. Until the tracker
(a point or an empty sample), the IMU and the encoders have each delivered once, nothing is
fused (the horizon stays ``history_s`` behind the newest stamp), so which point starts the
filter, and with which IMU input, does not depend on the arrival order of the first samples (a
live graph and its replay start on the same point; an IMU sample heard before the tracker's
first would otherwise be applied before a point stamped earlier than it).
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from trackerpose_ros.core.ekf import (
    ErrorStateEkf,
    SmrEstimate,
    all_finite,
    sensor_rate_hz,
    sensor_timeout_s,
)
from trackerpose_ros.core.params import check_shape
from trackerpose_ros.core.quaternion import quat_from_matrix

NS_PER_S = 1_000_000_000
# Sensor names; their order is the fusion order of equal stamps (input before updates).
SENSORS = ('imu', 'encoders', 'tracker')
_RANK = {name: i for i, name in enumerate(SENSORS)}


@dataclass
class SensorStats:
    """Counters of one sensor, for ``/diagnostics``."""

    received: int = 0        # every call, whatever became of it
    fused: int = 0           # applied (IMU: as input; encoders, tracker: passed the gate)
    rejected: int = 0        # failed the chi-square gate
    forced: int = 0          # fused ungated after gate_recovery_count rejections
    empty: int = 0           # no data (NaN point: beam not locked; tracker before the start)
    duplicates: int = 0      # same stamp again: dropped
    out_of_order: int = 0    # stamp older than the sensor's newest (still fused in order)
    too_late: int = 0        # older than the history: dropped
    latency_sum_s: float = 0.0   # Σ (arrival − stamp)
    latency_max_s: float = 0.0
    nis_sum: float = 0.0     # Σ NIS over gated updates
    nis_count: int = 0

    @property
    def latency_mean_s(self) -> float:
        """Mean arrival − stamp [s]."""
        return self.latency_sum_s / self.received if self.received else math.nan

    @property
    def nis_mean(self) -> float:
        """Mean normalised innovation squared of the gated updates (≈ dim if consistent)."""
        return self.nis_sum / self.nis_count if self.nis_count else math.nan


@dataclass
class FusionStats:
    """Counters of the fusion history: per sensor, rewinds, replayed measurements, outputs."""

    sensors: dict[str, SensorStats] = field(
        default_factory=lambda: {name: SensorStats() for name in SENSORS})
    rewinds: int = 0
    replayed: int = 0
    outputs: int = 0


class _Snapshot(NamedTuple):
    x: np.ndarray
    P: np.ndarray
    t_ns: int
    imu: tuple[int, np.ndarray] | None
    streaks: tuple[int, int]


class _Event:
    __slots__ = ('key', 'sensor', 'stamp_ns', 'data', 'after', 'counted')

    def __init__(self, key: tuple[int, int, int], sensor: str, data: np.ndarray) -> None:
        self.key = key
        self.sensor = sensor
        self.stamp_ns = key[0]
        self.data = data
        self.after: _Snapshot | None = None
        self.counted = False

    def __lt__(self, other: _Event) -> bool:
        return self.key < other.key


class FusionHistory:
    """Feeds an :class:`ErrorStateEkf` in stamp order and emits estimates on the output grid.

    Parameters
    ----------
    ekf : ErrorStateEkf
        The filter; its ``params`` (:class:`EkfParams`) set the history, mode, rates, timeouts.
    origin_ns : int
        An instant of the output grid [ns] (the rig's trigger 0, ``t0``).
    """

    def __init__(self, ekf: ErrorStateEkf, origin_ns: int = 0) -> None:
        params = ekf.params
        period = NS_PER_S / params.output_rate_hz
        if period != round(period):
            raise ValueError(f'output_rate_hz = {params.output_rate_hz:g} Hz must give an '
                             f'integer period in ns')
        self.ekf = ekf
        self.params = params
        self.stats = FusionStats()
        self._origin_ns = int(origin_ns)
        self._grid_ns = round(period)
        self._arrival_mode = params.sync_mode == 'arrival'
        self._history_ns = round(params.history_s * NS_PER_S)
        self._period_ns = {name: round(NS_PER_S / sensor_rate_hz(params, name))
                           for name in SENSORS}
        self._timeout_ns = {name: round(sensor_timeout_s(params, name) * NS_PER_S)
                            for name in SENSORS}
        self._latest_stamp: dict[str, int | None] = dict.fromkeys(SENSORS)
        self._latest_arrival: dict[str, int | None] = dict.fromkeys(SENSORS)
        self._seen: dict[str, set[int]] = {name: set() for name in SENSORS}
        self._seen_order: dict[str, deque[int]] = {name: deque() for name in SENSORS}
        self._pending: list[_Event] = []
        self._applied: list[_Event] = []
        self._base: _Snapshot | None = None
        self._base_key: tuple[int, int, int] | None = None
        self._t_ns: int | None = None
        self._imu: tuple[int, np.ndarray] | None = None
        self._fk_rotation: np.ndarray | None = None
        self._streaks = {'encoders': 0, 'tracker': 0}
        self._encoders_seen = False
        self._first_point_ns: int | None = None
        self._now_ns: int | None = None
        self._newest_ns: int | None = None
        self._emitted_ns = 0
        self._seq = 0
        self._out: list[SmrEstimate] = []

    # -- inputs -----------------------------------------------------------------------------
    def add_tracker(self, stamp_ns: int, point_m: np.ndarray | None,
                    arrival_ns: int) -> list[SmrEstimate]:
        """A tracker point (SMR centre, ``tracker`` frame) sampled at ``stamp_ns``.

        ``None`` or NaN (beam not locked) only tells that the tracker is alive.
        Returns the estimates that became final, in stamp order.
        """
        point = None if point_m is None else check_shape('point_m', point_m, (3,))
        return self._add('tracker', stamp_ns, point, arrival_ns)

    def add_imu(self, stamp_ns: int, specific_force_mps2: np.ndarray,
                angular_rate_radps: np.ndarray, arrival_ns: int) -> list[SmrEstimate]:
        """An IMU sample (``imu_link``): specific force [m/s²] and angular rate [rad/s]."""
        u = np.concatenate((check_shape('specific_force_mps2', specific_force_mps2, (3,)),
                            check_shape('angular_rate_radps', angular_rate_radps, (3,))))
        return self._add('imu', stamp_ns, u, arrival_ns)

    def add_encoders(self, stamp_ns: int, joint_angles_rad: np.ndarray,
                     arrival_ns: int) -> list[SmrEstimate]:
        """Joint angles [rad] of the robot, in the order the forward kinematics expects."""
        return self._add('encoders', stamp_ns, check_shape('joint_angles_rad',
                                                           joint_angles_rad, (-1,)), arrival_ns)

    def poll(self, now_ns: int) -> list[SmrEstimate]:
        """Let time pass without a measurement: sensor timeouts expire (in ``arrival`` mode
        the grid also advances to ``now_ns``, predicted); returns the estimates."""
        self._now_ns = int(now_ns) if self._now_ns is None else max(self._now_ns, int(now_ns))
        return self._process()

    # -- state for diagnostics ---------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self._t_ns is not None

    @property
    def awaiting_first_samples(self) -> bool:
        """Not started, and a sensor not heard yet (every sample is being held; the tracker
        counts as heard with its first sample, point or not)."""
        return self._t_ns is None and any(self._latest_stamp[name] is None for name in SENSORS)

    @property
    def time_ns(self) -> int | None:
        """Instant the filter state refers to [ns]."""
        return self._t_ns

    def horizon_ns(self) -> int | None:
        """Instant up to which every measurement that will be fused has arrived (``None``:
        nothing heard yet)."""
        return None if self._now_ns is None else self._horizon()

    def silent_s(self, sensor: str) -> float:
        """Time since ``sensor`` last delivered, by arrival [s] (``inf`` if never)."""
        arrival = self._latest_arrival[sensor]
        if arrival is None:
            return math.inf
        return (self._now_ns - arrival) / NS_PER_S

    # -- machinery --------------------------------------------------------------------------
    def _add(self, sensor: str, stamp_ns: int, data: np.ndarray | None,
             arrival_ns: int) -> list[SmrEstimate]:
        stamp, arrival = int(stamp_ns), int(arrival_ns)
        stats = self.stats.sensors[sensor]
        stats.received += 1
        latency_s = (arrival - stamp) / NS_PER_S
        stats.latency_sum_s += latency_s
        stats.latency_max_s = max(stats.latency_max_s, latency_s)
        if self._arrival_mode:
            stamp = arrival
        self._now_ns = arrival if self._now_ns is None else max(self._now_ns, arrival)
        self._latest_arrival[sensor] = arrival
        if not self._arrival_mode and stamp in self._seen[sensor]:
            stats.duplicates += 1
            return self._process()
        latest = self._latest_stamp[sensor]
        if latest is not None and stamp < latest:
            stats.out_of_order += 1
        self._latest_stamp[sensor] = stamp if latest is None else max(latest, stamp)
        self._newest_ns = stamp if self._newest_ns is None else max(self._newest_ns, stamp)
        if not self._arrival_mode:
            self._seen[sensor].add(stamp)
            self._seen_order[sensor].append(stamp)
            if self._t_ns is None:
                # Not started (a beam blocked for minutes): only the history is remembered.
                self._forget_seen(self._newest_ns - self._history_ns)
        if not all_finite(data):
            stats.empty += 1
            return self._process()
        self._seq += 1
        event = _Event((stamp, _RANK[sensor], self._seq), sensor, data)
        if self._t_ns is not None and stamp <= self._t_ns:
            self._rewind(event)
        else:
            heapq.heappush(self._pending, event)
        return self._process()

    def _horizon(self) -> int:
        """Latest instant up to which every measurement that will ever be fused has arrived."""
        if self._arrival_mode:
            return self._now_ns - 1  # more may still arrive at the same instant
        bound = None
        for name in SENSORS:
            arrival = self._latest_arrival[name]
            if arrival is None or self._now_ns - arrival > self._timeout_ns[name] \
                    or self._latest_stamp[name] is None:
                continue
            limit = self._latest_stamp[name] + self._period_ns[name] - 1
            bound = limit if bound is None else min(bound, limit)
        if self._newest_ns is None:
            return bound if bound is not None else self._now_ns
        floor = self._newest_ns - self._history_ns
        if self.awaiting_first_samples:
            # Not started and a sensor never heard: hold everything (up to the history), so
            # the point that starts the filter does not depend on which sample arrived first.
            return floor
        if bound is None:
            bound = self._newest_ns
        return max(bound, floor)

    def _process(self) -> list[SmrEstimate]:
        horizon = self._horizon()
        while self._pending and self._pending[0].stamp_ns <= horizon:
            self._apply(heapq.heappop(self._pending))
        if self._t_ns is not None:
            self._advance(horizon, inclusive=True)
        out, self._out = self._out, []
        return out

    def _rewind(self, event: _Event) -> None:
        if self._base_key is None or event.key < self._base_key:
            self.stats.sensors[event.sensor].too_late += 1
            return
        i = bisect.bisect_right(self._applied, event.key, key=lambda e: e.key)
        snapshot = self._applied[i - 1].after if i > 0 else self._base
        tail = self._applied[i:]
        del self._applied[i:]
        self.ekf.set_state(snapshot.x, snapshot.P)
        self._t_ns, self._imu = snapshot.t_ns, snapshot.imu
        self._streaks['encoders'], self._streaks['tracker'] = snapshot.streaks
        self.stats.rewinds += 1
        self.stats.replayed += len(tail)
        for e in [event, *tail]:
            self._apply(e)

    def _apply(self, event: _Event) -> None:
        if self._t_ns is None:
            self._apply_before_start(event)
            return
        stamp = event.stamp_ns
        self._advance(stamp, inclusive=False)
        stats = self.stats.sensors[event.sensor]
        if event.sensor == 'imu':
            if self._imu is not None:
                self._predict_to((self._imu[0] + stamp) // 2)
            self._imu = (stamp, event.data)
            self._predict_to(stamp)
            accepted = True
        else:
            self._predict_to(stamp)
            streak = self._streaks[event.sensor]
            gated = streak < self.params.gate_recovery_count
            if event.sensor == 'tracker':
                accepted = self.ekf.update_tracker(event.data, gated=gated)
            else:
                accepted = self.ekf.update_encoders(event.data, gated=gated)
            self._streaks[event.sensor] = 0 if accepted else streak + 1
            if not event.counted:
                stats.nis_sum += self.ekf.nis
                stats.nis_count += 1
                stats.forced += not gated
        if not event.counted:
            event.counted = True
            if accepted:
                stats.fused += 1
            else:
                stats.rejected += 1
        event.after = self._snapshot()
        self._applied.append(event)
        self._prune()

    def _apply_before_start(self, event: _Event) -> None:
        """Before the first tracker point: hold the IMU input and the FK attitude; start."""
        stats = self.stats.sensors[event.sensor]
        event.counted = True
        if event.sensor == 'imu':
            stats.fused += 1
            self._imu = (event.stamp_ns, event.data)
            return
        if event.sensor == 'encoders':
            stats.fused += 1
            self._encoders_seen = True
            result = self.ekf.fk(event.data)
            if len(result) > 2:
                self._fk_rotation = np.asarray(result[2], dtype=float)
            return
        if self._first_point_ns is None:
            self._first_point_ns = event.stamp_ns
        waited_ns = event.stamp_ns - self._first_point_ns
        if (self._imu is None or not self._encoders_seen) and waited_ns < self._history_ns:
            stats.empty += 1
            return
        stats.fused += 1
        if self._fk_rotation is not None:
            q_smr = quat_from_matrix(self._fk_rotation)
        else:
            q_smr = np.asarray(self.params.initial_attitude_xyzw, dtype=float)
        self.ekf.initialize(event.data, q_smr, self.ekf.tracker_covariance(event.data))
        self._t_ns = event.stamp_ns
        self._emitted_ns = event.stamp_ns - 1
        event.after = self._base = self._snapshot()
        self._base_key = event.key

    def _snapshot(self) -> _Snapshot:
        x, P = self.ekf.get_state()
        return _Snapshot(x, P, self._t_ns, self._imu,
                         (self._streaks['encoders'], self._streaks['tracker']))

    def _prune(self) -> None:
        """Forget events older than the history (the last one becomes the base)."""
        limit = self._t_ns - self._history_ns
        if not self._applied or self._applied[0].stamp_ns >= limit:
            return
        while self._applied and self._applied[0].stamp_ns < limit:
            event = self._applied.pop(0)
            self._base, self._base_key = event.after, event.key
        self._forget_seen(limit)

    def _forget_seen(self, limit_ns: int) -> None:
        """Forget the stamps (duplicate detection) older than ``limit_ns``."""
        for name in SENSORS:
            order, seen = self._seen_order[name], self._seen[name]
            while order and order[0] < limit_ns:
                seen.discard(order.popleft())

    def _held_input(self, t_ns: int) -> np.ndarray | None:
        if self._imu is None or t_ns - self._imu[0] > self._timeout_ns['imu']:
            return None
        return self._imu[1]

    def _predict_to(self, t_ns: int) -> None:
        if t_ns <= self._t_ns:
            return
        self.ekf.predict((t_ns - self._t_ns) / NS_PER_S, self._held_input(t_ns))
        self._t_ns = t_ns

    def _advance(self, t_ns: int, inclusive: bool) -> None:
        """Stop at every grid instant in ``[t, t_ns)`` (``]`` if inclusive); emit new ones."""
        grid = self._grid_ns
        g = self._origin_ns - (self._origin_ns - self._t_ns) // grid * grid
        while g < t_ns or (inclusive and g == t_ns):
            self._predict_to(g)
            if g > self._emitted_ns:
                held = self._held_input(g)
                self._out.append(self.ekf.smr_estimate(g, None if held is None else held[3:]))
                self._emitted_ns = g
                self.stats.outputs += 1
            g += grid

"""Messages ↔ numpy values, as pure functions (the only place that knows message layouts).

Readers validate what they parse and raise ``ValueError`` with the reason, so a node can count,
report and skip a malformed message instead of crashing or passing NaN on.

Writers take an optional ``out`` message to fill instead of building a new one: a node publishing
at 1 kHz keeps one message per topic (building an ``Odometry`` costs ~100 µs in rclpy, filling
one ~5 µs; ``publish`` serialises at once, so the message can be refilled right after). Arrays go
in as ``array.array('d')`` / ``float64`` arrays, which the generated setters take without
checking element by element.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image, Imu, JointState

from trackerpose_ros.core.clock import NS_PER_S
from trackerpose_ros.core.distance_modes import DistancePhase
from trackerpose_ros.graph import SMR_FRAME, TRACKER_FRAME

ADC_CHANNELS = 4
ADC_ENCODING = '16UC1'


def time_msg(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` of an integer-nanosecond instant."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def set_stamp(stamp: Time, stamp_ns_: int) -> None:
    """Write an integer-nanosecond instant into an existing ``builtin_interfaces/Time``."""
    stamp.sec, stamp.nanosec = divmod(int(stamp_ns_), NS_PER_S)


def doubles(values: Sequence[float]) -> array:
    """``values`` as ``array('d')``, the type of a ``float64[]`` message field."""
    return array('d', np.asarray(values, dtype=float).tobytes())


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def finite(values: Sequence[float], what: str) -> np.ndarray:
    """``values`` as a float array, or ``ValueError`` if any is NaN or infinite."""
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} contains NaN or Inf')
    return arr


def adc_image(block: np.ndarray, stamp_ns_: int, frame_id: str = 'psd',
              out: Image | None = None) -> Image:
    """One ADC block (uint16, shape (4, n): X1, X2, Y1, Y2) as a little-endian 16UC1 image."""
    codes = np.ascontiguousarray(block, dtype='<u2')
    msg = Image() if out is None else out
    msg.height, msg.width, msg.step = codes.shape[0], codes.shape[1], 2 * codes.shape[1]
    msg.encoding, msg.is_bigendian = ADC_ENCODING, 0
    set_stamp(msg.header.stamp, stamp_ns_)
    msg.header.frame_id = frame_id
    msg.data = codes.tobytes()
    return msg


def adc_block(msg: Image) -> np.ndarray:
    """The ADC block of a ``/psd/adc`` image, validated (encoding, shape, endianness, size)."""
    if msg.encoding != ADC_ENCODING:
        raise ValueError(f'encoding {msg.encoding!r}, expected {ADC_ENCODING}')
    if msg.height != ADC_CHANNELS or msg.width < 1:
        raise ValueError(f'shape {msg.height}x{msg.width}, expected {ADC_CHANNELS} rows')
    if msg.step != 2 * msg.width or len(msg.data) != msg.step * msg.height:
        raise ValueError(f'step {msg.step} / {len(msg.data)} bytes do not match width {msg.width}')
    dtype = '>u2' if msg.is_bigendian else '<u2'
    return np.frombuffer(bytes(msg.data), dtype=dtype).reshape(msg.height, msg.width)


def point_stamped(point_m: Sequence[float], stamp_ns_: int, frame_id: str,
                  out: PointStamped | None = None) -> PointStamped:
    msg = PointStamped() if out is None else out
    set_stamp(msg.header.stamp, stamp_ns_)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point_m)
    return msg


def joint_state(names: Sequence[str], stamp_ns_: int, position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = (),
                frame_id: str = '', out: JointState | None = None) -> JointState:
    msg = JointState() if out is None else out
    if out is None or list(msg.name) != list(names):
        msg.name = list(names)
    msg.position, msg.velocity, msg.effort = doubles(position), doubles(velocity), doubles(effort)
    set_stamp(msg.header.stamp, stamp_ns_)
    msg.header.frame_id = frame_id
    return msg


def joint_values(msg: JointState, names: Sequence[str], field: str = 'position') -> np.ndarray:
    """Values of ``field`` for ``names`` (read by name, any order), validated and finite."""
    values = getattr(msg, field)
    if len(values) != len(msg.name):
        raise ValueError(f'{len(msg.name)} names but {len(values)} {field} values')
    index = {n: i for i, n in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ValueError(f'missing joint(s) {", ".join(missing)}')
    return finite([values[index[n]] for n in names], f'{field} of {", ".join(names)}')


def imu_msg(stamp_ns_: int, accel_mps2: Sequence[float], gyro_radps: Sequence[float],
            accel_cov: np.ndarray, gyro_cov: np.ndarray, frame_id: str = 'imu_link',
            out: Imu | None = None) -> Imu:
    """REP-145 IMU message without orientation (``orientation_covariance[0] = -1``)."""
    msg = Imu() if out is None else out
    set_stamp(msg.header.stamp, stamp_ns_)
    msg.header.frame_id = frame_id
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
        float(v) for v in accel_mps2)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
        float(v) for v in gyro_radps)
    msg.linear_acceleration_covariance = np.ravel(accel_cov).astype(float)
    msg.angular_velocity_covariance = np.ravel(gyro_cov).astype(float)
    msg.orientation_covariance[0] = -1.0
    return msg


def imu_values(msg: Imu) -> tuple[np.ndarray, np.ndarray]:
    """``(specific_force_mps2, angular_rate_radps)`` of an IMU message, finite."""
    a, w = msg.linear_acceleration, msg.angular_velocity
    return (finite([a.x, a.y, a.z], 'linear_acceleration'),
            finite([w.x, w.y, w.z], 'angular_velocity'))


def odometry(stamp_ns_: int, position_m: Sequence[float], quaternion_xyzw: Sequence[float],
             linear_velocity_mps: Sequence[float], angular_velocity_radps: Sequence[float],
             pose_cov: np.ndarray | None = None, twist_cov: np.ndarray | None = None,
             frame_id: str = TRACKER_FRAME, child_frame_id: str = SMR_FRAME,
             out: Odometry | None = None) -> Odometry:
    """``nav_msgs/Odometry``; covariances are 6×6 (x, y, z, rot x, rot y, rot z)."""
    msg = Odometry() if out is None else out
    set_stamp(msg.header.stamp, stamp_ns_)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position_m)
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = (float(v) for v in quaternion_xyzw)
    twist = msg.twist.twist
    twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in linear_velocity_mps)
    twist.angular.x, twist.angular.y, twist.angular.z = (float(v) for v in angular_velocity_radps)
    if pose_cov is not None:
        msg.pose.covariance = np.ravel(pose_cov).astype(float)
    if twist_cov is not None:
        msg.twist.covariance = np.ravel(twist_cov).astype(float)
    return msg


def odometry_position(msg: Odometry) -> np.ndarray:
    p = msg.pose.pose.position
    return np.array([p.x, p.y, p.z])


def is_nan_point(msg: PointStamped) -> bool:
    return math.isnan(msg.point.x) or math.isnan(msg.point.y)


def tracker_status_value(msg: DiagnosticArray, key: str) -> str | None:
    """The value ``key`` of a ``/tracker/status`` message (``None``: it has none)."""
    for status in msg.status:
        for value in status.values:
            if value.key == key:
                return value.value
    return None


def sample_status_code(msg: DiagnosticArray) -> int:
    """``status_code`` of a ``/tracker/status`` message (``core.tracker_status.SampleStatus``)."""
    code = tracker_status_value(msg, 'status_code')
    if code is None:
        raise ValueError('no status_code in the tracker status')
    try:
        return int(code)
    except ValueError:
        raise ValueError(f'status_code {code!r} is not an integer') from None


def distance_phase(msg: DiagnosticArray) -> DistancePhase | None:
    """``distance_phase`` of a ``/tracker/status`` message (``core.distance_modes``; ``None``:
    it has none, e.g. a tracker of your own that does not say)."""
    name = tracker_status_value(msg, 'distance_phase')
    if name is None:
        return None
    try:
        return DistancePhase[name]
    except KeyError:
        raise ValueError(f'distance_phase {name!r} is not one of '
                         f'{", ".join(p.name for p in DistancePhase)}') from None

"""The rig's node graph: which executables exist and how the orchestrator wires lockstep.

``lockstep_output`` is a topic a node publishes exactly once per trigger (also without lock) and
that closes its part of the loop; in lockstep mode the trigger clock issues trigger k+1 only after
each running node's ``lockstep_output`` for trigger k has arrived (CONTRACT.md, "Time"). Outputs
that exist only with lock (``/tracker/spherical``, ``/tracker/point``) cannot close a trigger; their
content depends only on stamped inputs, so their arrival order does not change a run.
``samples_trigger`` marks nodes that subscribe to ``/rig/trigger``; the trigger clock waits for
that many subscribers before its first trigger, so no node misses the start.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NodeSpec:
    name: str
    samples_trigger: bool
    lockstep_output: str | None
    summary: str


NODE_SPECS: tuple[NodeSpec, ...] = (
    NodeSpec('trigger_clock', False, None, 'hardware trigger and rig clock'),
    NodeSpec('robot_motion', True, None, 'ground-truth SMR pose of the moving robot'),
    NodeSpec('tracker_head', True, None,
             'gimbal motors, angle encoders, interferometer; spherical measurement'),
    NodeSpec('psd_adc_emulator', False, None, 'PSD optics, analog front end and 12-bit ADC'),
    NodeSpec('fpga_centroid', False, '/psd/centroid', 'FPGA spot centroid from the ADC block'),
    NodeSpec('imu_publisher', True, None, 'flange IMU (specific force, angular rate)'),
    NodeSpec('encoder_publisher', True, None, 'robot joint encoders'),
    NodeSpec('environment_sensors', True, None, 'air temperature, pressure, humidity, light'),
    NodeSpec('environment_compensator', False, None,
             'refractive-index and calibrated corrections -> tracker point'),
    NodeSpec('mirror_controller', False, '/tracker/head/command',
             'tracking controller: PSD centroid -> motor voltages'),
    NodeSpec('ekf_fusion', True, '/fusion/odom', 'EKF: tracker point + IMU + joint encoders'),
    NodeSpec('bag_recorder', False, None, 'rosbag2 recorder'),
    NodeSpec('bag_player', False, None, 'rosbag2 player'),
)

NODE_NAMES = tuple(spec.name for spec in NODE_SPECS)

# Every topic of the rig and its type (CONTRACT.md and the README's contract extensions), so a
# listener can subscribe before the publishers exist.
TOPIC_TYPES: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/rig/trigger': 'sensor_msgs/msg/TimeReference',
    '/rig/truth/odom': 'nav_msgs/msg/Odometry',
    '/rig/truth/head': 'sensor_msgs/msg/JointState',
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/psd/adc': 'sensor_msgs/msg/Image',
    '/psd/centroid': 'geometry_msgs/msg/PointStamped',
    '/tracker/head/command': 'sensor_msgs/msg/JointState',
    '/tracker/head/joint_states': 'sensor_msgs/msg/JointState',
    '/tracker/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/tracker/spherical': 'sensor_msgs/msg/JointState',
    '/tracker/point': 'geometry_msgs/msg/PointStamped',
    '/tracker/point_cov': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/env/temperature': 'sensor_msgs/msg/Temperature',
    '/env/pressure': 'sensor_msgs/msg/FluidPressure',
    '/env/humidity': 'sensor_msgs/msg/RelativeHumidity',
    '/env/illuminance': 'sensor_msgs/msg/Illuminance',
    '/fusion/odom': 'nav_msgs/msg/Odometry',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
TRIGGER_CLOCK = 'trigger_clock'
# Frames of CONTRACT.md: the tracker's measurement frame, the SMR (child of the odometries).
TRACKER_FRAME = 'tracker'
SMR_FRAME = 'smr'


def node_spec(name: str) -> NodeSpec:
    """The spec of an executable, or ``KeyError`` naming the known ones."""
    for spec in NODE_SPECS:
        if spec.name == name:
            return spec
    raise KeyError(f'unknown node {name!r}; known: {", ".join(NODE_NAMES)}')

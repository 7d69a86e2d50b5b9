"""``encoder_publisher``: the robot's joint encoders on ``/joint_states`` (250 Hz default).

``position``: the quantised joint angles [rad]; ``velocity``: the controller's differenced rate
[rad/s] (``core.joint_rate``: the backward difference of the last two readings, empty on the
first reading and after a gap).
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from trackerpose_ros.core.devices import EncoderDevice
from trackerpose_ros.core.encoder import EncoderParams
from trackerpose_ros.core.joint_rate import DifferencedJointRate
from trackerpose_ros.nodes.convert import joint_state
from trackerpose_ros.nodes.diagnostics import Diagnostics
from trackerpose_ros.nodes.params import declare_dataclass
from trackerpose_ros.nodes.qos import STREAM_QOS
from trackerpose_ros.nodes.runner import main_for
from trackerpose_ros.nodes.sampling import SensorLink
from trackerpose_ros.nodes.scenario import declare_scenario

JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))


class EncoderPublisherNode(Node):
    def __init__(self) -> None:
        super().__init__('encoder_publisher')
        self.scenario = declare_scenario(self)
        self.params = declare_dataclass(self, EncoderParams)
        self.device = EncoderDevice(self.scenario, self.params)
        self.rate = DifferencedJointRate(1.0 / self.params.rate_hz)
        self.diagnostics = Diagnostics(self, 'joint_encoders')
        self.publisher = self.create_publisher(JointState, '/joint_states', STREAM_QOS)
        self.msg = JointState()  # refilled per sample
        self.link = SensorLink(self, self.scenario.params.timing, self.params.rate_hz,
                               self.diagnostics, self._take, self._deliver)
        self.get_logger().info(f'{len(JOINT_NAMES)} joints at {self.params.rate_hz:g} Hz, '
                               f'{self.params.resolution_bits}-bit encoders')

    def _take(self, k: int, tau_s: float):
        q_rad = self.device.measure(tau_s)
        rate = self.rate.update(tau_s, q_rad)
        return q_rad, () if rate is None else rate

    def _deliver(self, reading, stamp_ns: int) -> None:
        q_rad, rate_radps = reading
        self.publisher.publish(joint_state(JOINT_NAMES, stamp_ns, position=q_rad,
                                           velocity=rate_radps, out=self.msg))


main = main_for(EncoderPublisherNode, 'encoder_publisher')

if __name__ == '__main__':
    main()

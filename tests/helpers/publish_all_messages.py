"""
Publish one filled message of every msbs_interfaces type, repeatedly, until interrupted.

Run as a separate process by tests/test_interfaces_roundtrip.py.
"""

import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from message_fill import fill  # noqa: E402
import msbs_interfaces.msg as msgs  # noqa: E402
from msbs_ros_common.environment import apply_ros_defaults  # noqa: E402

TYPES = ['Measurement', 'VoltageCommand', 'PlantTruth', 'ControllerStatus']


def main():
    apply_ros_defaults()
    rclpy.init()
    node = rclpy.create_node('roundtrip_publisher')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(getattr(msgs, t), f'roundtrip/{t}', qos) for t in TYPES}
    messages = {t: fill(getattr(msgs, t)()) for t in TYPES}

    def tick():
        for t in TYPES:
            pubs[t].publish(messages[t])

    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

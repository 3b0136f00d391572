"""
QoS profiles of the msbs graph topics (docs/architecture.md).

Publishers are reliable and keep the last ``PUBLISHER_DEPTH`` messages for late-joining readers
(transient local): the recorder, matching the publishers of a node restarted at a segment
boundary a moment late, or falling behind under load, still gets every message. The loop's own
subscriptions are reliable and volatile (they must not act on history) with ``LOOP_DEPTH``.
"""

from msbs_ros_common.environment import LOOP_DEPTH, PUBLISHER_DEPTH
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LOOP_QOS', 'PUBLISHER_QOS', 'RECORDER_QOS']

PUBLISHER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST, depth=PUBLISHER_DEPTH,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=LOOP_DEPTH, durability=DurabilityPolicy.VOLATILE)
RECORDER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, depth=PUBLISHER_DEPTH,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)

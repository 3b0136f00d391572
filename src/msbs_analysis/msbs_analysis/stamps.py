"""
Recorded stamps (``builtin_interfaces/Time`` fields) in seconds.

The conversion is the graph's own (:func:`msbs_ros_common.stamps.time_to_seconds`, no rclpy
import), so an analysed time equals, to the bit, the time a node computed from the same stamp.
"""

from msbs_ros_common.stamps import time_to_seconds as time_seconds

__all__ = ['stamp_seconds', 'time_seconds']


def stamp_seconds(stamp) -> float:
    """Return a deserialised Time (anything with ``sec`` and ``nanosec``) in seconds [s]."""
    return time_seconds(stamp.sec, stamp.nanosec)

"""
Recorded stamps (``builtin_interfaces/Time`` fields) in seconds: the bag side's one conversion.

msbs_analysis reads bags without ROS (rosbags, numpy), so it cannot import the graph's
conversion (``msbs_ros_common.stamps``, a package of the ROS shell); this module is its
counterpart with the same expression, ``sec + nanosec * 1e-9``, so an analysed time equals, to
the bit, the time a node computed from the same stamp.
"""

__all__ = ['stamp_seconds', 'time_seconds']


def time_seconds(sec, nanosec):
    """Return ``sec + nanosec * 1e-9`` [s]; scalars or numpy arrays of the two fields."""
    return sec + nanosec * 1e-9


def stamp_seconds(stamp) -> float:
    """Return a deserialised Time (anything with ``sec`` and ``nanosec``) in seconds [s]."""
    return time_seconds(stamp.sec, stamp.nanosec)

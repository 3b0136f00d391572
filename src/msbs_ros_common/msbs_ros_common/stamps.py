"""
``builtin_interfaces/Time`` <-> integer nanoseconds and seconds: the graph's one conversion.

Simulated time is exact in integer nanoseconds (step k at ``k * period_ns``); seconds are
``sec + nanosec * 1e-9`` in float64 (the same expression everywhere, so the float values of a
run do not depend on which node converted them). A stamp is anything with ``sec`` and
``nanosec`` (a message's ``builtin_interfaces/Time``, rosgraph ``Clock.clock``). The bag side
(``msbs_analysis``, no ROS dependency) has the same definition in ``msbs_analysis.stamps``.
No rclpy import.
"""

__all__ = ['NS_PER_S', 'ns_from_seconds', 'stamp_from_ns', 'stamp_from_seconds', 'stamp_to_ns',
           'stamp_to_seconds', 'time_to_ns', 'time_to_seconds']

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000


def time_to_ns(sec: int, nanosec: int) -> int:
    """Return the fields of a Time (e.g. decoded from CDR bytes) as integer nanoseconds."""
    return sec * NS_PER_S + nanosec


def time_to_seconds(sec: int, nanosec: int) -> float:
    """Return the fields of a Time as seconds, ``sec + nanosec * 1e-9`` [s]."""
    return sec + nanosec * 1e-9


def ns_from_seconds(seconds: float) -> int:
    """Return ``seconds`` rounded to integer nanoseconds, 0 if negative (a Time is not)."""
    return max(0, int(round(seconds * 1e9)))


def stamp_to_ns(stamp) -> int:
    """Return a stamp as integer nanoseconds."""
    return time_to_ns(stamp.sec, stamp.nanosec)


def stamp_to_seconds(stamp) -> float:
    """Return a stamp in seconds, ``sec + nanosec * 1e-9`` [s]."""
    return time_to_seconds(stamp.sec, stamp.nanosec)


def stamp_from_ns(ns: int, stamp=None):
    """
    Set ``stamp`` (default: a new ``builtin_interfaces/Time``) to ``ns`` nanoseconds.

    Parameters
    ----------
    ns : int
        Time [ns], >= 0.
    stamp : object, optional
        Object with ``sec`` and ``nanosec`` to fill in.

    Returns
    -------
    object
        ``stamp``.

    """
    if stamp is None:
        from builtin_interfaces.msg import Time
        stamp = Time()
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)
    return stamp


def stamp_from_seconds(seconds: float, stamp=None):
    """Set ``stamp`` to ``seconds`` rounded to the nanosecond, 0 if negative (a Time is not)."""
    return stamp_from_ns(ns_from_seconds(seconds), stamp)

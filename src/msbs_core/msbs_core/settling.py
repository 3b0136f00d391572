"""
Settling time: the one definition every figure of the project uses (docs/analysis.md).

The settling time of an error signal e(t) into a band of half-width b is the time, counted from
``start``, of the first sample after which every sample satisfies ``|e| <= b``: 0 if every
sample is inside, ``inf`` if the last sample is outside (not settled). A ``hold`` asks for
more: the signal must have been inside for at least that long at the end of the record, else
it has not settled either. This is the "enter and stay" settling time of python-control's
``step_info`` measured on samples (the sample after the last one outside, not an interpolated
crossing), with the band given in the signal's unit; a relative band (2 % of the change) is
``b = 0.02 * |final - initial|`` with ``e = y - final``.
"""

import math

import numpy as np

__all__ = ['settling_time']


def settling_time(t, error, band: float, *, start: float = None, hold: float = 0.0) -> float:
    """
    Return the time after ``start`` from which ``|error| <= band`` holds to the end.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, increasing [s].
    error : array_like, shape (n,)
        Deviation from the target [unit].
    band : float
        Half-width of the band [unit], >= 0.
    start : float, optional
        Time origin of the result [s] (default: ``t[0]``).
    hold : float
        Shortest time inside the band at the end of the record [s], >= 0.

    Returns
    -------
    float
        ``t[k] - start`` for the first sample k after which every sample is inside the band
        (``t[0] - start`` if all are); ``inf`` if the last sample is outside or the last
        sample outside lies within ``hold`` of the end [s].

    Raises
    ------
    ValueError
        ``t`` and ``error`` are not 1-D of equal, non-zero length.

    """
    t = np.asarray(t, dtype=float)
    error = np.asarray(error, dtype=float)
    if t.ndim != 1 or t.shape != error.shape or t.size == 0:
        raise ValueError(f't and error must be 1-D of equal non-zero length, got {t.shape}, '
                         f'{error.shape}')
    origin = float(t[0]) if start is None else float(start)
    outside = np.flatnonzero(~(np.abs(error) <= band))
    if outside.size == 0:
        return float(t[0]) - origin
    last = outside[-1]
    if last == t.size - 1 or t[last] >= t[-1] - hold:
        return math.inf
    return float(t[last + 1]) - origin

"""
Time-domain metrics of one signal over one strategy segment (definitions: docs/analysis.md).

All functions take the segment's sample times ``t`` [s] and values ``y`` [unit]; the segment
starts at ``t[0]``. The steady-state ("tail") window is the last
``max(TAIL_MIN_DURATION, TAIL_FRACTION * T)`` seconds of the segment (the whole segment if it
is shorter), T = t[-1] - t[0].

"""

import math
from typing import NamedTuple

from msbs_core.settling import settling_time
import numpy as np

__all__ = [
    'BAND_FRACTION',
    'MetricError',
    'StepMetrics',
    'TAIL_FRACTION',
    'TAIL_MIN_DURATION',
    'half_peak_to_peak',
    'peak_value',
    'rms',
    'step_metrics',
    'sustain_ratio',
    'tail_mask',
    'window_mask',
]

#: Fraction of the segment duration in the steady-state window [-].
TAIL_FRACTION = 0.1
#: Shortest steady-state window [s].
TAIL_MIN_DURATION = 0.5
#: Half-width of the settling band as a fraction of |final - initial| [-].
BAND_FRACTION = 0.02


class MetricError(ValueError):
    """Raised for empty, mismatched or non-finite input."""


class StepMetrics(NamedTuple):
    """
    Step-response metrics of one signal over one segment.

    Attributes
    ----------
    initial : float
        y at the first sample of the segment [unit].
    final : float
        Mean of y over the tail window [unit].
    steady_state_error : float
        final - reference [unit] (signed: measured minus reference, as the controller's
        errors).
    peak : float
        The sample farthest from the initial value (largest excursion) [unit].
    overshoot : float
        Largest excursion beyond the final value in the direction of travel, in % of
        |final - initial|; 0 if y never passes the final value, NaN if final == initial [%].
    settling_time : float
        Time from the segment start until y last enters the 2 % band and stays [s]; NaN if the
        band is empty or y leaves the band inside the tail window (not settled).
    rms_error : float
        sqrt(mean((y - reference)^2)) over the segment [unit].

    """

    initial: float
    final: float
    steady_state_error: float
    peak: float
    overshoot: float
    settling_time: float
    rms_error: float


def _check(t, y):
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape:
        raise MetricError(f't and y must be 1-D of equal length, got {t.shape}, {y.shape}')
    if t.size == 0:
        raise MetricError('empty segment')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise MetricError('t and y must be finite')
    return t, y


def window_mask(t, duration: float):
    """Return the boolean mask of the samples in the last ``duration`` seconds of ``t``."""
    t = np.asarray(t, dtype=float)
    return t >= t[-1] - duration


def tail_mask(t):
    """Return the mask of the steady-state window (see the module docstring)."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    return window_mask(t, max(TAIL_MIN_DURATION, TAIL_FRACTION * span))


def rms(y) -> float:
    """Return the root mean square of ``y``."""
    y = np.asarray(y, dtype=float)
    return float(np.sqrt(np.mean(y ** 2)))


def peak_value(y, initial: float) -> float:
    """Return the sample of ``y`` farthest from ``initial`` (the largest excursion)."""
    y = np.asarray(y, dtype=float)
    return float(y[np.argmax(np.abs(y - initial))])


def step_metrics(t, y, *, reference: float = 0.0, min_change: float = 0.0) -> StepMetrics:
    """
    Return the :class:`StepMetrics` of ``y(t)`` over one segment.

    Parameters
    ----------
    t, y : array_like, shape (n,)
        Segment samples [s], [unit].
    reference : float
        Setpoint [unit].
    min_change : float
        A segment whose |final - initial| is not above this is no step: overshoot and
        settling time are NaN [unit].

    Returns
    -------
    StepMetrics

    """
    t, y = _check(t, y)
    initial = float(y[0])
    tail = tail_mask(t)
    final = float(np.mean(y[tail]))
    peak = peak_value(y, initial)
    change = final - initial
    is_step = abs(change) > min_change
    if not is_step or change == 0.0:
        overshoot = float('nan')
    else:
        beyond = np.max((y - final) * np.sign(change))
        overshoot = max(0.0, float(beyond) / abs(change) * 100.0)
    settling = float('nan')
    band = BAND_FRACTION * abs(change)
    if is_step and band > 0.0:
        # msbs_core.settling: the project's one definition; inf (not settled) is NaN here
        settling = settling_time(t, y - final, band, hold=float(t[-1] - t[tail][0]))
        settling = settling if math.isfinite(settling) else float('nan')
    return StepMetrics(
        initial=initial, final=final, steady_state_error=final - reference, peak=peak,
        overshoot=overshoot, settling_time=settling, rms_error=rms(y - reference))


def half_peak_to_peak(t, y, duration: float = 1.0) -> float:
    """Return (max - min) / 2 of y over the last ``duration`` seconds [unit]."""
    t, y = _check(t, y)
    tail = y[window_mask(t, duration)]
    return 0.5 * float(np.max(tail) - np.min(tail))


def sustain_ratio(t, y, duration: float = 1.0) -> float:
    """
    Return RMS(last window) / RMS(window before) of the linearly detrended signal.

    Each window is ``duration`` seconds; the ratio is about 1 for a sustained oscillation and
    below 1 for a decaying one. NaN if the segment is shorter than two windows or the earlier
    window is constant.

    """
    t, y = _check(t, y)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if t[-1] - t[0] + dt < 2.0 * duration * (1 - 1e-9):
        return float('nan')
    last = t > t[-1] - duration
    before = (t > t[-1] - 2.0 * duration) & ~last

    def detrended_rms(mask):
        tt, yy = t[mask], y[mask]
        return rms(yy - np.polyval(np.polyfit(tt - tt[0], yy, 1), tt - tt[0]))

    earlier = detrended_rms(before)
    if earlier == 0.0:
        return float('nan')
    return detrended_rms(last) / earlier

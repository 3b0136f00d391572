"""
Amplitude spectra, dominant vibration and front/rear phase of uniformly sampled signals.

Definitions (docs/analysis.md): the signal is linearly detrended, multiplied by a symmetric
Hann window and zero-padded to ``PAD_FACTOR`` times the next power of two; the amplitude
spectrum is ``2 |X(f)| / sum(w)``, which reads the amplitude of a sinusoid directly (the padding
keeps the scalloping loss of an off-bin tone below 1 %).

The spectra are scipy.signal's single-segment estimates: :func:`scipy.signal.periodogram`
(``scaling='spectrum'``, one-sided power ``2 |X|^2 / sum(w)^2``) for the amplitude and
:func:`scipy.signal.csd` for the front/rear cross spectrum, with ``detrend='linear'`` and
``get_window('hann', n, fftbins=False)``.

"""

from typing import NamedTuple

import numpy as np
import scipy.signal

__all__ = [
    'PAD_FACTOR',
    'Spectrum',
    'SpectrumError',
    'Vibration',
    'amplitude_spectrum',
    'antiphase_index',
    'dominant_vibration',
    'phase_difference',
    'uniform_samples',
]

#: Zero-padding factor of the FFT length over the next power of two of the sample count.
PAD_FACTOR = 8


class SpectrumError(ValueError):
    """Raised for too few samples, non-finite data or non-increasing times."""


class Spectrum(NamedTuple):
    """
    One-sided amplitude spectrum.

    Attributes
    ----------
    frequency : numpy.ndarray, shape (m,)
        Frequencies [Hz].
    amplitude : numpy.ndarray, shape (m,)
        Amplitude of a sinusoid at that frequency [signal unit] (at 0 Hz and at the Nyquist
        frequency: the level of a constant / of an alternating sequence).
    duration : float
        Length of the analysed window [s].

    """

    frequency: np.ndarray
    amplitude: np.ndarray
    duration: float


class Vibration(NamedTuple):
    """
    Dominant vibration of a signal.

    Attributes
    ----------
    frequency : float
        Frequency of the spectral peak [Hz]; 0.0 when ``vibrating`` is False.
    amplitude : float
        Amplitude of the spectral peak [signal unit] (reported even below the threshold).
    vibrating : bool
        The peak amplitude is at or above the threshold.

    """

    frequency: float
    amplitude: float
    vibrating: bool


def uniform_samples(t, y):
    """
    Return ``(dt, y)`` on a uniform grid (linear interpolation if the times are not uniform).

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing sample times [s].
    y : array_like, shape (n,)
        Samples.

    Returns
    -------
    dt : float
        Sample period [s] (median of the differences).
    y : numpy.ndarray, shape (n,)
        Samples at ``t[0] + k dt``.

    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape:
        raise SpectrumError(f't and y must be 1-D of equal length, got {t.shape}, {y.shape}')
    if t.size < 8:
        raise SpectrumError(f'at least 8 samples are needed, got {t.size}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise SpectrumError('t and y must be finite')
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise SpectrumError('t must be strictly increasing')
    dt = float(np.median(steps))
    if np.max(np.abs(steps - dt)) <= 1e-6 * dt:
        return dt, y
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    return dt, np.interp(grid, t, y)


def amplitude_spectrum(t, y) -> Spectrum:
    """
    Return the Hann-windowed, amplitude-corrected spectrum of ``y(t)``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], strictly increasing (resampled if not uniform).
    y : array_like, shape (n,)
        Samples [unit].

    Returns
    -------
    Spectrum

    """
    dt, y = uniform_samples(t, y)
    f, power = scipy.signal.periodogram(y, fs=1.0 / dt, **_welch_options(y.size))
    amplitude = np.sqrt(power)
    amplitude[1:-1] *= np.sqrt(2.0)        # one-sided power: 2 |X|^2 / sum(w)^2 inside
    return Spectrum(f, amplitude, y.size * dt)


def _welch_options(n: int) -> dict:
    """Return the window, FFT length, detrending and scaling of a single-segment estimate."""
    return dict(window=scipy.signal.get_window('hann', n, fftbins=False),
                nfft=PAD_FACTOR * (1 << int(np.ceil(np.log2(n)))), detrend='linear',
                scaling='spectrum')


def _peak_index(spectrum: Spectrum, f_min: float) -> int:
    mask = spectrum.frequency >= f_min
    if not np.any(mask):
        raise SpectrumError(f'no frequency above f_min = {f_min} Hz')
    candidates = np.flatnonzero(mask)
    return int(candidates[np.argmax(spectrum.amplitude[candidates])])


def dominant_vibration(t, y, *, threshold: float, f_min: float = None) -> Vibration:
    """
    Return the dominant vibration of ``y(t)``: frequency and amplitude of the spectral peak.

    Parameters
    ----------
    t, y : array_like, shape (n,)
        Samples (see :func:`amplitude_spectrum`).
    threshold : float
        Amplitude below which the signal counts as not vibrating [unit of y].
    f_min : float, optional
        Lowest frequency considered [Hz]; default 2 / duration (excludes the DC leakage).

    Returns
    -------
    Vibration

    """
    spectrum = amplitude_spectrum(t, y)
    if f_min is None:
        f_min = 2.0 / spectrum.duration
    i = _peak_index(spectrum, f_min)
    amplitude = float(spectrum.amplitude[i])
    vibrating = amplitude >= threshold
    return Vibration(float(spectrum.frequency[i]) if vibrating else 0.0, amplitude, vibrating)


def phase_difference(t, y_front, y_rear, *, f_min: float = None) -> tuple:
    """
    Return the front/rear phase difference at the peak of the summed amplitude spectra.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s].
    y_front, y_rear : array_like, shape (n,)
        Front and rear signals [same unit].
    f_min : float, optional
        Lowest frequency considered [Hz]; default 2 / duration.

    Returns
    -------
    frequency : float
        Frequency of the common peak [Hz].
    phase_deg : float
        ``|angle(X_f conj(X_r))|`` at that frequency, in [0, 180] degrees
        (180 = anti-phase, 0 = in phase).

    """
    front = amplitude_spectrum(t, y_front)
    rear = amplitude_spectrum(t, y_rear)
    if f_min is None:
        f_min = 2.0 / front.duration
    summed = Spectrum(front.frequency, front.amplitude + rear.amplitude, front.duration)
    i = _peak_index(summed, f_min)
    dt, front_samples = uniform_samples(t, y_front)
    _, rear_samples = uniform_samples(t, y_rear)
    # csd returns conj(X_f) X_r: its angle is minus the phase of the front against the rear
    _, cross = scipy.signal.csd(front_samples, rear_samples, fs=1.0 / dt,
                                nperseg=front_samples.size,
                                **_welch_options(front_samples.size))
    return float(front.frequency[i]), float(abs(np.degrees(np.angle(cross[i]))))


def antiphase_index(y_front, y_rear) -> float:
    """
    Return the share of the deviation energy in the anti-phase (pitch) component.

    With deviations d = y - mean(y), the index is
    ``sum(((d_f - d_r)/2)^2) / (sum(d_f^2 + d_r^2) / 2)``: 1 for equal-amplitude anti-phase
    motion, 0 for equal in-phase motion, 0.5 for uncorrelated motion of equal energy.

    Parameters
    ----------
    y_front, y_rear : array_like, shape (n,)
        Front and rear signals [same unit].

    Returns
    -------
    float
        Index in [0, 1]; NaN when both signals are constant.

    """
    d_f = np.asarray(y_front, dtype=float)
    d_r = np.asarray(y_rear, dtype=float)
    if d_f.shape != d_r.shape or d_f.ndim != 1:
        raise SpectrumError('y_front and y_rear must be 1-D of equal length')
    d_f = d_f - d_f.mean()
    d_r = d_r - d_r.mean()
    total = 0.5 * float(np.sum(d_f ** 2 + d_r ** 2))
    if total == 0.0:
        return float('nan')
    return float(np.sum((0.5 * (d_f - d_r)) ** 2) / total)

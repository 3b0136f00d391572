"""
Balance function of the MSBS: aerodynamic lift and pitching moment from currents and positions.

Rigid-body equations of the plant (Eq. 5 with exact kinematics of Eq. 13, docs/plant.md)
solved for the aerodynamic loads:

    F_L = m z_o'' + m g - F_f - F_b
    M   = J theta'' - (F_f - F_b) (L/2) cos(theta)

with z_o = (z_e1 + z_e5)/2, sin(theta) = (z_e1 - z_e5)/L (Eq. 13) from the measured end
positions and F_f, F_b from the force law (Eq. 6/9/10) at the measured currents and positions.
with z_o'', theta'' central second differences. The loads are quasi-static: the raw F_L and M
of every sample pass through one zero-phase low-pass (:func:`load_filter`, a scipy.signal
Butterworth run forward and backward, ``sosfiltfilt``), chosen from the signal: below the
dominant oscillation of the measured end motion, with a notch at that oscillation
(docs/analysis.md), so that a limit cycle of the suspension does not leak into the loads.
Filtering the sum rather than each term keeps the inertial and the magnetic terms of an
oscillation cancelling up to the ends of the record.
Contact forces of the mechanical stops are not modelled: samples with an end on a stop are
not a valid balance reading.

"""

import math
from typing import Callable, NamedTuple, Optional, Tuple

from msbs_core.sensor_params import CHANNELS
import numpy as np
from scipy import signal

__all__ = [
    'BalanceError',
    'DEFAULT_CUTOFF',
    'EDGE_PERIODS',
    'LoadEstimate',
    'LoadErrors',
    'LoadFilter',
    'core_force_function',
    'estimate_loads',
    'load_errors',
    'load_filter',
    'run_loads',
]

#: Highest low-pass cutoff of the load filter [Hz]: the balance follows loads varying within
#: about 0.1 s, and the sensor noise (5 um effective) differentiated twice grows with f_c^2.5:
#: 0.02 N of lift noise at 25 Hz, 0.08 N at 40 Hz (docs/analysis.md).
DEFAULT_CUTOFF = 25.0
#: Cutoff below a measured oscillation f_osc: f_c = min(DEFAULT_CUTOFF, CUTOFF_RATIO f_osc).
CUTOFF_RATIO = 1.0 / math.sqrt(2.0)
#: Order of the Butterworth low-pass (doubled in magnitude by the forward-backward pass).
FILTER_ORDER = 4
#: Quality factor of the notch at the measured oscillation (scipy.signal.iirnotch).
NOTCH_Q = 2.0
#: Oscillations below this frequency are loads, not a suspension oscillation [Hz].
OSCILLATION_MIN_FREQUENCY = 5.0
#: Spectral amplitude of the end motion from which an oscillation counts [m] (one effective
#: CCD pixel is 14 um; the analysis' vibration threshold is 10 um).
OSCILLATION_THRESHOLD = 1.0e-5
#: Samples at either end of a valid stretch left NaN: the filter's transient [1/f_c].
EDGE_PERIODS = 2.0

ForceFunction = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                         Tuple[np.ndarray, np.ndarray]]


class BalanceError(ValueError):
    """Raised for inconsistent input to the balance estimator."""


class LoadEstimate(NamedTuple):
    """
    Estimated aerodynamic loads.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times [s].
    lift : numpy.ndarray, shape (n,)
        F_L [N], up positive; NaN where the filter window does not fit (first/last half
        window) or an input is invalid.
    pitching_moment : numpy.ndarray, shape (n,)
        M [N m], nose up positive; NaN as lift.

    """

    t: np.ndarray
    lift: np.ndarray
    pitching_moment: np.ndarray
    #: The filter used (:func:`load_filter`).
    filter: Optional['LoadFilter'] = None


class LoadFilter(NamedTuple):
    """
    Zero-phase filter of the balance estimate.

    Attributes
    ----------
    cutoff : float
        Low-pass cutoff [Hz].
    notch : float
        Centre of the notch [Hz]; NaN for none.
    oscillation : float
        Dominant oscillation of the end motion [Hz]; NaN when none reached the threshold.
    sos : numpy.ndarray, shape (k, 6)
        Second-order sections of the low-pass and the notch.

    """

    cutoff: float
    notch: float
    oscillation: float
    sos: np.ndarray


def _dominant_oscillation(dt: float, *signals) -> Tuple[float, float]:
    """Return (frequency [Hz], amplitude) of the largest spectral peak above the floor."""
    from .spectrum import amplitude_spectrum
    best = (math.nan, 0.0)
    for y in signals:
        y = np.asarray(y, dtype=float)
        good = np.isfinite(y)
        if np.count_nonzero(good) < 16:
            continue
        k = np.arange(y.size)
        y = np.interp(k, k[good], y[good])
        spec = amplitude_spectrum(k * dt, y)
        band = spec.frequency >= OSCILLATION_MIN_FREQUENCY
        if not band.any():
            continue
        i = int(np.argmax(np.where(band, spec.amplitude, -1.0)))
        if spec.amplitude[i] > best[1]:
            best = (float(spec.frequency[i]), float(spec.amplitude[i]))
    return best


def load_filter(dt: float, z_front, z_rear, *, cutoff: Optional[float] = None) -> LoadFilter:
    """
    Choose the zero-phase filter of the balance estimate from the measured end motion.

    The dominant oscillation f_osc of the end heights (largest amplitude-spectrum peak at or
    above :data:`OSCILLATION_MIN_FREQUENCY`, counted when its amplitude reaches
    :data:`OSCILLATION_THRESHOLD`) sets a Butterworth low-pass (order :data:`FILTER_ORDER`) at
    f_c = min(:data:`DEFAULT_CUTOFF`, :data:`CUTOFF_RATIO` f_osc) and a notch
    (:data:`NOTCH_Q`) at f_osc; without an oscillation the low-pass alone at DEFAULT_CUTOFF.

    Parameters
    ----------
    dt : float
        Sample period [s].
    z_front, z_rear : array_like, shape (n,)
        Measured end heights [m] (NaN = invalid).
    cutoff : float, optional
        Low-pass cutoff [Hz]: given, no oscillation is looked for (no notch).

    Returns
    -------
    LoadFilter

    """
    nyquist = 0.5 / dt
    oscillation = math.nan
    if cutoff is None:
        freq, amplitude = _dominant_oscillation(dt, z_front, z_rear)
        if amplitude >= OSCILLATION_THRESHOLD:
            oscillation = freq
        cutoff = DEFAULT_CUTOFF
        if math.isfinite(oscillation):
            cutoff = min(cutoff, CUTOFF_RATIO * oscillation)
    cutoff = float(cutoff)
    if not 0.0 < cutoff < nyquist:
        raise BalanceError(f'cutoff must lie in (0, {nyquist}) Hz, got {cutoff}')
    sos = signal.butter(FILTER_ORDER, cutoff, btype='lowpass', output='sos', fs=1.0 / dt)
    notch = math.nan
    if math.isfinite(oscillation) and oscillation < nyquist:
        notch = oscillation
        b, a = signal.iirnotch(notch, NOTCH_Q, fs=1.0 / dt)
        sos = np.vstack([sos, signal.tf2sos(b, a)])
    return LoadFilter(cutoff, notch, oscillation, sos)


def _filtered(y, filt: LoadFilter, edge: int) -> np.ndarray:
    """
    Return ``y`` filtered zero-phase per finite stretch; NaN ``edge`` samples at its ends.

    The least-squares cubic of each stretch is taken out before filtering and added back (the
    low-pass passes it unchanged in the interior, and the padding at the ends then only sees
    the remainder).
    """
    y = np.asarray(y, dtype=float)
    out = np.full(y.shape, np.nan)
    good = np.isfinite(y)
    if not good.any():
        return out
    change = np.flatnonzero(np.diff(good.astype(np.int8))) + 1
    bounds = np.concatenate([[0], change, [y.size]])
    for a, b in zip(bounds[:-1], bounds[1:]):
        if not good[a] or b - a <= 2 * edge + 3 * (2 * filt.sos.shape[0] + 1):
            continue
        x = np.linspace(-1.0, 1.0, b - a)
        trend = np.polynomial.polynomial.polyval(
            x, np.polynomial.polynomial.polyfit(x, y[a:b], 3))
        part = signal.sosfiltfilt(filt.sos, y[a:b] - trend) + trend
        out[a + edge:b - edge] = part[edge:b - a - edge]
    return out


class LoadErrors(NamedTuple):
    """
    Estimate minus truth over the valid samples.

    Attributes
    ----------
    lift_mean, lift_rms, lift_max_abs : float
        Mean, RMS and largest absolute lift error [N].
    moment_mean, moment_rms, moment_max_abs : float
        Same for the pitching moment [N m].
    samples : int
        Number of samples compared [-].

    """

    lift_mean: float
    lift_rms: float
    lift_max_abs: float
    moment_mean: float
    moment_rms: float
    moment_max_abs: float
    samples: int


def estimate_loads(t, z_front, z_rear, i_front, i_rear, *, mass: float, inertia: float,
                   magnet_length: float, force_fn: ForceFunction, gravity: float = 9.80665,
                   cutoff: Optional[float] = None) -> LoadEstimate:
    """
    Estimate the aerodynamic lift and pitching moment from measured positions and currents.

    Parameters
    ----------
    t : array_like, shape (n,)
        Uniform sample times [s].
    z_front, z_rear : array_like, shape (n,)
        Measured end heights z_e1, z_e5 [m] (NaN = invalid sample).
    i_front, i_rear : array_like, shape (n,)
        Measured coil-pair currents I_vf, I_vb [A].
    mass : float
        m [kg].
    inertia : float
        J_y [kg m^2].
    magnet_length : float
        L_per [m], distance of the sensed end points.
    force_fn : callable
        ``force_fn(z_front, z_rear, i_front, i_rear) -> (F_f, F_b)`` [N], the force law.
    gravity : float
        g [m/s^2].
    cutoff : float, optional
        Low-pass cutoff [Hz]; default chosen from the end motion (:func:`load_filter`).

    Returns
    -------
    LoadEstimate
        NaN for ``EDGE_PERIODS / f_c`` at either end of every stretch of valid samples.

    """
    t = np.asarray(t, dtype=float)
    arrays = [np.asarray(a, dtype=float) for a in (z_front, z_rear, i_front, i_rear)]
    if t.ndim != 1 or any(a.shape != t.shape for a in arrays):
        raise BalanceError('t, positions and currents must be 1-D of equal length')
    if min(mass, inertia, magnet_length) <= 0:
        raise BalanceError('mass, inertia and magnet_length must be positive')
    if t.size < 2:
        raise BalanceError('at least two samples are needed')
    dt = float(np.median(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise BalanceError('the balance estimate needs uniformly sampled data')
    z_f, z_r, i_f, i_r = arrays
    filt = load_filter(dt, z_f, z_r, cutoff=cutoff)
    edge = int(math.ceil(EDGE_PERIODS / (filt.cutoff * dt)))
    z_o = 0.5 * (z_f + z_r)
    from msbs_core.physics import pitch_from_ends_array  # ROS-free; imported lazily
    theta = pitch_from_ends_array(z_f, z_r, magnet_length)              # inverse of Eq. 13
    f_f, f_b = (np.asarray(f, dtype=float) for f in force_fn(z_f, z_r, i_f, i_r))
    z_acc = _second_difference(z_o, dt)
    theta_acc = _second_difference(theta, dt)
    f_moment = (f_f - f_b) * 0.5 * magnet_length * np.cos(theta)
    lift = mass * z_acc + mass * gravity - (f_f + f_b)    # Eq. 5, z row, solved for F_L
    moment = inertia * theta_acc - f_moment                # Eq. 5, theta row, solved for M
    return LoadEstimate(t, _filtered(lift, filt, edge), _filtered(moment, filt, edge), filt)


def _second_difference(y, dt: float) -> np.ndarray:
    """Return the central second difference of ``y`` [unit/s^2] (exact for cubics)."""
    out = np.full(y.shape, np.nan)
    out[1:-1] = (y[2:] - 2.0 * y[1:-1] + y[:-2]) / (dt * dt)
    return out


def load_errors(estimate: LoadEstimate, true_lift, true_moment, *, mask=None) -> LoadErrors:
    """
    Compare an estimate with the plant's true loads.

    Parameters
    ----------
    estimate : LoadEstimate
        From :func:`estimate_loads`.
    true_lift, true_moment : array_like, shape (n,)
        PlantTruth aero_lift [N] and aero_pitching_moment [N m] at the same times.
    mask : array_like of bool, optional
        Samples to compare (e.g. no contact, one segment); NaN estimates are always skipped.

    Returns
    -------
    LoadErrors

    """
    true_lift = np.asarray(true_lift, dtype=float)
    true_moment = np.asarray(true_moment, dtype=float)
    if true_lift.shape != estimate.lift.shape or true_moment.shape != estimate.lift.shape:
        raise BalanceError('true loads must match the estimate in shape')
    valid = np.isfinite(estimate.lift) & np.isfinite(estimate.pitching_moment)
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    e_l = estimate.lift[valid] - true_lift[valid]
    e_m = estimate.pitching_moment[valid] - true_moment[valid]
    if e_l.size == 0:
        nan = float('nan')
        return LoadErrors(nan, nan, nan, nan, nan, nan, 0)
    return LoadErrors(float(e_l.mean()), float(np.sqrt(np.mean(e_l ** 2))),
                      float(np.max(np.abs(e_l))), float(e_m.mean()),
                      float(np.sqrt(np.mean(e_m ** 2))), float(np.max(np.abs(e_m))),
                      int(e_l.size))


def _pair_g_array(fm, pair: str, z_end: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """
    Return G of a coil pair (``msbs_core.physics.pair_g``, Eq. 6/9/10) on arrays of poses.

    The same sum as the kernel ``pair_field``, in numpy on whole arrays: the dipole field of
    Eq. 6 is the kernel ``dipole_field`` itself (its interpreted source, elementwise on
    arrays), the gaps floored at ``MIN_DISTANCE`` as there. Samples with a non-finite height
    or pitch (invalid sensor readings) give NaN without evaluating the field.

    Parameters
    ----------
    fm : msbs_core.physics.FastModel
        The parameter set as floats.
    pair : {'front', 'rear'}
        Coil pair.
    z_end, theta : numpy.ndarray, shape (n,)
        Height of the pair's end [m] and pitch [rad].

    Returns
    -------
    numpy.ndarray, shape (n,)
        G [1/m^3], oriented so that positive pair current lifts.

    """
    from msbs_core.jit import python_source
    from msbs_core.physics import MIN_DISTANCE, dipole_field

    field = python_source(dipole_field)
    x_coil, sign = (fm.config.x_front, 1.0) if pair == 'front' else (fm.config.x_rear, -1.0)
    out = np.full(np.shape(z_end), np.nan)
    ok = np.isfinite(z_end) & np.isfinite(theta)
    z, hc = z_end[ok], fm.config.half_length * np.cos(theta[ok])
    dxa = hc - x_coil
    dxb = -hc - x_coil
    d_u = np.maximum(fm.config.gap_upper - z, MIN_DISTANCE)
    d_l = np.maximum(fm.config.gap_lower + z, MIN_DISTANCE)
    out[ok] = sign * ((field(dxa, d_u) - field(dxb, d_u)) + (field(dxa, d_l) - field(dxb, d_l)))
    return out


def core_force_function(params) -> ForceFunction:
    """
    Return the force law of ``msbs_core.physics`` (Eq. 6/9/10) as a vectorised force function.

    Evaluated in numpy on whole arrays (no Python loop over the samples); equal to the scalar
    ``msbs_core.physics.pair_g`` at every pose.

    Parameters
    ----------
    params : msbs_core.params.MsbsParams
        Parameter set the run was simulated with.

    Returns
    -------
    callable
        ``(z_front, z_rear, i_front, i_rear) -> (F_f, F_b)`` [N]; pitch from Eq. 13. NaN where
        a position is NaN.

    """
    from msbs_core.physics import fast_model, pitch_from_ends_array  # ROS-free; imported lazily

    fm = fast_model(params)
    length = params.model.magnet_length

    def force(z_front, z_rear, i_front, i_rear):
        z_front = np.asarray(z_front, dtype=float)
        z_rear = np.asarray(z_rear, dtype=float)
        theta = pitch_from_ends_array(z_front, z_rear, length)
        k_m = fm.config.k_m
        return (k_m * np.asarray(i_front, dtype=float) * _pair_g_array(fm, 'front', z_front,
                                                                       theta),
                k_m * np.asarray(i_rear, dtype=float) * _pair_g_array(fm, 'rear', z_rear,
                                                                      theta))

    return force


def run_loads(run, *, mass: float, inertia: float, magnet_length: float,
              force_fn: ForceFunction, gravity: float = 9.80665,
              cutoff: Optional[float] = None):
    """
    Estimate the loads of a recorded run from its sensor measurement; align the truth.

    Parameters
    ----------
    run : msbs_analysis.run.Run
        Needs the ``measurement`` topic; ``truth`` for the comparison.
    mass, inertia, magnet_length, force_fn, gravity, cutoff
        As in :func:`estimate_loads`.

    Returns
    -------
    estimate : LoadEstimate
    true_lift, true_moment : numpy.ndarray or None
        Truth at the measurement steps [N], [N m] (None without truth).
    no_contact : numpy.ndarray of bool or None
        Neither end on a stop (None without truth).

    """
    meas = run.measurement
    if meas is None or len(meas) < 2:
        raise BalanceError(f'{run.path}: no sensor measurement to estimate loads from')
    values = {}
    for name in CHANNELS:
        v = np.array(meas[name], dtype=float)
        v[~np.asarray(meas[name + '_valid'], dtype=bool)] = np.nan
        values[name] = v
    estimate = estimate_loads(meas.t, values['z_front'], values['z_rear'],
                              values['current_front'], values['current_rear'], mass=mass,
                              inertia=inertia, magnet_length=magnet_length,
                              force_fn=force_fn, gravity=gravity, cutoff=cutoff)
    truth = run.truth
    if truth is None or len(truth) == 0:
        return estimate, None, None, None
    index = {int(s): i for i, s in enumerate(truth['step'])}
    rows = np.array([index.get(int(s), -1) for s in meas['step']])
    found = rows >= 0
    true_lift = np.full(meas.t.shape, np.nan)
    true_moment = np.full(meas.t.shape, np.nan)
    true_lift[found] = truth['aero_lift'][rows[found]]
    true_moment[found] = truth['aero_pitching_moment'][rows[found]]
    no_contact = np.zeros(meas.t.shape, dtype=bool)
    no_contact[found] = ~(truth['contact_front'][rows[found]]
                          | truth['contact_rear'][rows[found]])
    return estimate, true_lift, true_moment, no_contact

"""
Balance function of the MSBS: aerodynamic lift and pitching moment from currents and positions.

Rigid-body equations of the plant (Eq. 5 with exact kinematics of Eq. 13, docs/plant.md)
solved for the aerodynamic loads:

    F_L = m z_o'' + m g - F_f - F_b
    M   = J theta'' - (F_f - F_b) (L/2) cos(theta)

with z_o = (z_e1 + z_e5)/2, sin(theta) = (z_e1 - z_e5)/L (Eq. 13) from the measured end
positions and F_f, F_b from the force law (Eq. 6/9/10) at the measured currents and positions.
Accelerations are second derivatives of a Savitzky-Golay fit (docs/analysis.md); the force
terms pass through the same filter so that both sides of the equation see the same bandwidth.
Contact forces of the mechanical stops are not modelled: samples with an end on a stop are
not a valid balance reading.

"""

from typing import Callable, NamedTuple, Tuple

import numpy as np

__all__ = [
    'BalanceError',
    'LoadEstimate',
    'LoadErrors',
    'core_force_function',
    'estimate_loads',
    'load_errors',
    'run_loads',
    'savgol_filter',
]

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


def _savgol_coefficients(half: int, polyorder: int, deriv: int, dt: float) -> np.ndarray:
    k = np.arange(-half, half + 1, dtype=float)
    vander = np.vander(k, polyorder + 1, increasing=True)
    pinv = np.linalg.pinv(vander)
    factorial = float(np.prod(np.arange(1, deriv + 1))) if deriv else 1.0
    return pinv[deriv] * factorial / dt ** deriv


def savgol_filter(y, *, dt: float, window: int, polyorder: int = 3, deriv: int = 0):
    """
    Return the Savitzky-Golay smoothed value or derivative of uniformly sampled ``y``.

    Parameters
    ----------
    y : array_like, shape (n,)
        Samples.
    dt : float
        Sample period [s].
    window : int
        Odd number of samples of the least-squares window.
    polyorder : int
        Degree of the local polynomial (< window).
    deriv : int
        Derivative order (0 = smoothing).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Filtered values [unit / s^deriv]; NaN for the first and last ``window // 2`` samples.

    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 1:
        raise BalanceError('y must be 1-D')
    if window % 2 != 1 or window <= polyorder or window < 3:
        raise BalanceError(f'window must be odd and > polyorder, got {window}, {polyorder}')
    if deriv > polyorder:
        raise BalanceError('deriv must not exceed polyorder')
    if dt <= 0:
        raise BalanceError('dt must be positive')
    half = window // 2
    out = np.full(y.shape, np.nan)
    if y.size < window:
        return out
    coeff = _savgol_coefficients(half, polyorder, deriv, dt)
    out[half:y.size - half] = np.correlate(y, coeff, mode='valid')
    return out


def estimate_loads(t, z_front, z_rear, i_front, i_rear, *, mass: float, inertia: float,
                   magnet_length: float, force_fn: ForceFunction, gravity: float = 9.80665,
                   window: float = 0.05, polyorder: int = 3) -> LoadEstimate:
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
    window : float
        Savitzky-Golay window length [s] (rounded to an odd sample count).
    polyorder : int
        Savitzky-Golay polynomial degree.

    Returns
    -------
    LoadEstimate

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
    n_window = max(polyorder + 2, int(round(window / dt))) | 1
    z_o = 0.5 * (z_f + z_r)
    sin_theta = np.clip((z_f - z_r) / magnet_length, -1.0, 1.0)
    theta = np.arcsin(sin_theta)
    f_f, f_b = (np.asarray(f, dtype=float) for f in force_fn(z_f, z_r, i_f, i_r))
    smooth = dict(dt=dt, window=n_window, polyorder=polyorder)
    z_acc = savgol_filter(z_o, deriv=2, **smooth)
    theta_acc = savgol_filter(theta, deriv=2, **smooth)
    f_sum = savgol_filter(f_f + f_b, **smooth)
    f_moment = savgol_filter((f_f - f_b) * 0.5 * magnet_length * np.cos(theta), **smooth)
    lift = mass * z_acc + mass * gravity - f_sum          # Eq. 5, z row, solved for F_L
    moment = inertia * theta_acc - f_moment                # Eq. 5, theta row, solved for M
    return LoadEstimate(t, lift, moment)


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
    x_coil, sign = (fm.x_f, 1.0) if pair == 'front' else (fm.x_r, -1.0)
    out = np.full(np.shape(z_end), np.nan)
    ok = np.isfinite(z_end) & np.isfinite(theta)
    z, hc = z_end[ok], fm.half * np.cos(theta[ok])
    dxa = hc - x_coil
    dxb = -hc - x_coil
    d_u = np.maximum(fm.gap_u - z, MIN_DISTANCE)
    d_l = np.maximum(fm.gap_l + z, MIN_DISTANCE)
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
    from msbs_core.physics import fast_model  # ROS-free; imported lazily

    fm = fast_model(params)
    length = params.model.magnet_length

    def force(z_front, z_rear, i_front, i_rear):
        z_front = np.asarray(z_front, dtype=float)
        z_rear = np.asarray(z_rear, dtype=float)
        theta = np.arcsin(np.clip((z_front - z_rear) / length, -1.0, 1.0))
        return (fm.k_m * np.asarray(i_front, dtype=float) * _pair_g_array(fm, 'front', z_front,
                                                                          theta),
                fm.k_m * np.asarray(i_rear, dtype=float) * _pair_g_array(fm, 'rear', z_rear,
                                                                         theta))

    return force


def run_loads(run, *, mass: float, inertia: float, magnet_length: float,
              force_fn: ForceFunction, gravity: float = 9.80665, window: float = 0.05):
    """
    Estimate the loads of a recorded run from its sensor measurement; align the truth.

    Parameters
    ----------
    run : msbs_analysis.run.Run
        Needs the ``measurement`` topic; ``truth`` for the comparison.
    mass, inertia, magnet_length, force_fn, gravity, window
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
    for name in ('z_front', 'z_rear', 'current_front', 'current_rear'):
        v = np.array(meas[name], dtype=float)
        v[~np.asarray(meas[name + '_valid'], dtype=bool)] = np.nan
        values[name] = v
    estimate = estimate_loads(meas.t, values['z_front'], values['z_rear'],
                              values['current_front'], values['current_rear'], mass=mass,
                              inertia=inertia, magnet_length=magnet_length,
                              force_fn=force_fn, gravity=gravity, window=window)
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

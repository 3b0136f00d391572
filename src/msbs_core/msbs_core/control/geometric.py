"""
Decoupling by geometric feature transformation (Eq. 30-37).

The measured end heights are transformed into the centre-of-mass height and the pitch
(Eq. 32/33; the pitch by :func:`~msbs_core.physics.pitch_from_ends`, the exact inverse of
Eq. 13, where the paper writes arctan), the references likewise (Eq. 30/31); a PID on each feature
(Eq. 35/36) gives u_c,z and u_c,theta, allocated differentially to the two coil pairs,
u_l = u_c,z + u_c,theta and u_r = u_c,z - u_c,theta (Section 3.3), as current-deviation
demands for the inner current loop.

Error sign: Eq. 37 defines e = F1 y - F1 r (measured minus reference); the PID acts on the
control error -e (reference minus measured) so that positive gains are stabilising.
"""

from typing import NamedTuple

import numpy as np

from ..jit import kernel, python_source, record_type
from ..physics import pitch_from_ends, pitch_from_ends_array
from .gains import GeometricGains
from .pid import Pid, PidArrays, pid_preview, pid_record, pid_start, pid_step

__all__ = [
    'GeometricController',
    'GeometricArrays',
    'GeometricOutput',
    'GeometricRecord',
    'centre_height',
    'feature_matrix',
    'features_from_ends',
    'geometric_features',
    'geometric_preview',
    'geometric_record',
    'geometric_start',
    'geometric_step',
]


def feature_matrix(magnet_length: float) -> np.ndarray:
    """Return the geometric transformation matrix F1 of Eq. 34, shape (2, 2)."""
    length = float(magnet_length)
    return np.array([[0.5, 0.5], [1.0 / length, -1.0 / length]])


def geometric_features(z_front, z_rear, magnet_length: float) -> np.ndarray:
    """
    Return [z_c, theta] from the end heights (Eq. 32/33; Eq. 30/31 for the references).

    Parameters
    ----------
    z_front, z_rear : float or array_like
        Front and rear end heights [m].
    magnet_length : float
        Distance L_per between the suspension points [m].

    Returns
    -------
    numpy.ndarray
        [z_c [m], theta [rad]] (stacked along the first axis for array input).

    """
    z_front = np.asarray(z_front, dtype=float)
    z_rear = np.asarray(z_rear, dtype=float)
    if z_front.ndim == 0 and z_rear.ndim == 0:
        return np.array(features_from_ends(float(z_front), float(z_rear),
                                           float(magnet_length)))
    return np.array([_centre_height_array(z_front, z_rear),                # Eq. 30/32
                     pitch_from_ends_array(z_front, z_rear, magnet_length)])  # Eq. 33 (exact)


@kernel(inline=True)
def centre_height(z_front, z_rear):
    """Return the feature z_c = (z_e1 + z_e5) / 2 [m] of the end heights [m] (Eq. 30/32)."""
    return 0.5 * (z_front + z_rear)


# the same source on numpy arrays (interpreted: numpy evaluates it elementwise)
_centre_height_array = python_source(centre_height)


@kernel(inline=True)
def features_from_ends(z_front, z_rear, length):
    """
    Return the features ``(z_c [m], theta [rad])`` of two end heights [m] (Eq. 32/33).

    The same transform gives the references' features from the target end heights
    (Eq. 30/31); ``length`` is L_per [m]. theta by
    :func:`~msbs_core.physics.pitch_from_ends` (the exact inverse of Eq. 13).
    """
    return centre_height(z_front, z_rear), pitch_from_ends(z_front, z_rear, length)


@kernel(inline=True)
def geometric_step(geo, dt, z, reference, demand, feature_demand, error, features):
    """
    Advance the geometric controller one period in place (Eq. 30-37, Section 3.3).

    ``geo`` is the :class:`GeometricArrays` (the feature PIDs, the limits of the allocated
    demands, L_per). Written: ``demand`` [front, rear] [A], ``feature_demand`` [u_cz,
    u_ctheta] [A], ``error`` (Eq. 37, measured minus reference) and ``features`` [z_c, theta].
    """
    length = geo.length
    alloc_limits = geo.alloc_limits
    features[0], features[1] = features_from_ends(z[0], z[1], length)        # Eq. 32/33
    ref_z_c, ref_theta = features_from_ends(reference[0], reference[1], length)  # Eq. 30/31
    error[0] = features[0] - ref_z_c                                  # Eq. 37
    error[1] = features[1] - ref_theta
    control_error = -error
    unclipped = np.empty(2)
    saturated = np.empty(2, dtype=np.bool_)
    pid_step(geo.pid, dt, control_error, features, feature_demand, unclipped,
             saturated)                                               # Eq. 35/36
    u_l = feature_demand[0] + feature_demand[1]                      # allocation
    u_r = feature_demand[0] - feature_demand[1]
    demand[0] = min(max(u_l, alloc_limits[0, 0]), alloc_limits[1, 0])
    demand[1] = min(max(u_r, alloc_limits[0, 1]), alloc_limits[1, 1])


@kernel
def feature_rates(rate, length, out):
    """Write [dz_c/dt [m/s], dtheta/dt [rad/s]] of the end velocities ``rate`` [m/s]."""
    out[0] = 0.5 * (rate[0] + rate[1])
    out[1] = (rate[0] - rate[1]) / length


@kernel
def geometric_start(geo, dt, current_deviation, z, rate):
    """
    Start the feature PIDs from a measured state, in place (:func:`~.pid.pid_start`).

    The integrators hold ``current_deviation`` [front, rear] [A] deallocated into
    [u_c,z, u_c,theta]; the derivative filters take the feature rates of the end velocities
    ``rate`` [m/s]; ``z`` the end heights [m].
    """
    features = np.empty(2)
    features[0], features[1] = features_from_ends(z[0], z[1], geo.length)     # Eq. 32/33
    rates = np.empty(2)
    feature_rates(rate, geo.length, rates)
    integral = np.empty(2)
    integral[0] = 0.5 * (current_deviation[0] + current_deviation[1])       # deallocation
    integral[1] = 0.5 * (current_deviation[0] - current_deviation[1])
    pid_start(geo.pid, dt, integral, features, rates)


@kernel
def geometric_preview(geo, dt, z, reference, demand):
    """Write the allocated demand :func:`geometric_step` would give [A]; no state change."""
    length = geo.length
    features = np.empty(2)
    features[0], features[1] = features_from_ends(z[0], z[1], length)         # Eq. 32/33
    ref_z_c, ref_theta = features_from_ends(reference[0], reference[1], length)
    control_error = np.empty(2)
    control_error[0] = -(features[0] - ref_z_c)                               # -Eq. 37
    control_error[1] = -(features[1] - ref_theta)
    feature_demand = np.empty(2)
    pid_preview(geo.pid, dt, control_error, features, feature_demand)
    demand[0] = feature_demand[0] + feature_demand[1]                         # allocation
    demand[1] = feature_demand[0] - feature_demand[1]


class GeometricArrays(NamedTuple):
    """The geometric controller as :func:`geometric_step` takes it."""

    #: The feature PIDs (z_c, theta).
    pid: PidArrays
    #: Limits of the allocated demands [A], (2, 2): rows min, max; columns front, rear.
    alloc_limits: np.ndarray
    #: L_per [m].
    length: float


#: The record of :class:`GeometricArrays` (:func:`msbs_core.jit.record_type`) that the
#: controller's handle holds (:func:`geometric_record`).
GeometricRecord = record_type(GeometricArrays, 'GeometricRecord')


@kernel
def geometric_record(geo):
    """Return the :data:`GeometricRecord` of ``geo`` (the same arrays; its PID a record)."""
    return GeometricRecord(pid_record(geo.pid), geo.alloc_limits, geo.length)


class GeometricOutput(NamedTuple):
    """Output of one :meth:`GeometricController.update`."""

    #: Current-deviation demands [front, rear] after allocation [A], shape (2,).
    current_deviation: np.ndarray
    #: [u_c,z, u_c,theta] [A], shape (2,).
    feature_demand: np.ndarray
    #: Errors of Eq. 37, [e_zc [m], e_theta [rad]] (measured minus reference).
    error: np.ndarray
    #: Measured features [z_c [m], theta [rad]].
    features: np.ndarray


class GeometricController:
    """
    PID on z_c and theta with differential allocation (Section 3.3).

    Parameters
    ----------
    gains : GeometricGains
    magnet_length : float
        L_per [m] (the controller's model).
    dt : float
        Control period [s].
    deviation_min, deviation_max : array_like, shape (2,)
        Limits of the allocated current-deviation demands [A]. The z_c PID is limited to
        them, the theta PID to +-half their span; the allocation is clipped to them.

    """

    def __init__(self, gains: GeometricGains, *, magnet_length: float, dt: float,
                 deviation_min, deviation_max):
        """Build the two feature PIDs."""
        self.magnet_length = float(magnet_length)
        self._pid = Pid([gains.z_channel(), gains.theta_channel()], dt=dt,
                        output_min=[-1.0, -1.0], output_max=[1.0, 1.0])
        self.set_limits(deviation_min, deviation_max)
        self.gains = gains

    def set_limits(self, deviation_min, deviation_max):
        """Set the limits of the allocated current-deviation demands [A], shape (2,)."""
        lo = np.asarray(deviation_min, dtype=float).reshape(2)
        hi = np.asarray(deviation_max, dtype=float).reshape(2)
        span = float(np.min(hi - lo))
        self._alloc = np.array([lo, hi])
        self._pid.set_limits([float(np.max(lo)), -span / 2.0],
                             [float(np.min(hi)), span / 2.0])

    def set_gains(self, gains: GeometricGains):
        """Replace the gains (the integrator contributions are kept)."""
        self._pid.set_gains([gains.z_channel(), gains.theta_channel()])
        self.gains = gains

    def reset(self):
        """Reset both feature PIDs."""
        self._pid.reset()

    @staticmethod
    def allocate(feature_demand) -> np.ndarray:
        """Return [u_l, u_r] = [u_cz + u_ctheta, u_cz - u_ctheta] (Section 3.3)."""
        u_cz, u_ct = np.asarray(feature_demand, dtype=float)
        return np.array([u_cz + u_ct, u_cz - u_ct])

    @staticmethod
    def deallocate(current_deviation) -> np.ndarray:
        """Return [u_cz, u_ctheta] from [u_l, u_r] (inverse of :meth:`allocate`)."""
        u_l, u_r = np.asarray(current_deviation, dtype=float)
        return np.array([0.5 * (u_l + u_r), 0.5 * (u_l - u_r)])

    def _errors(self, z, reference):
        features = geometric_features(z[0], z[1], self.magnet_length)
        ref = geometric_features(reference[0], reference[1], self.magnet_length)
        return features, features - ref                               # Eq. 37

    def initialise(self, *, current_deviation, z, reference, rate, integral_limit=None):
        """
        Bumpless start: make the allocated output equal ``current_deviation`` now.

        Parameters
        ----------
        current_deviation : array_like, shape (2,)
            [front, rear] current-deviation demand to continue from [A].
        z, reference : array_like, shape (2,)
            Measured and reference end heights [m].
        rate : array_like, shape (2,)
            Estimated end velocities [m/s].
        integral_limit : float, optional
            Bound on each channel's integrator taken over [A] (:meth:`Pid.initialise`).

        """
        z = np.asarray(z, dtype=float)
        features, error = self._errors(z, np.asarray(reference, dtype=float))
        feature_rate = np.empty(2)
        feature_rates(np.asarray(rate, dtype=float).reshape(2), self.magnet_length,
                      feature_rate)
        self._pid.initialise(output=self.deallocate(current_deviation), error=-error,
                             measurement=features, rate=feature_rate,
                             integral_limit=integral_limit)

    def set_integral(self, current_deviation):
        """Set the integrators to hold ``current_deviation`` [front, rear] [A] (deallocated)."""
        self._pid.set_integral(self.deallocate(current_deviation))

    @property
    def arrays(self) -> GeometricArrays:
        """Return the :class:`GeometricArrays` of :func:`geometric_step` (state in place)."""
        return GeometricArrays(self._pid.arrays, self._alloc, self.magnet_length)

    def update(self, z, reference) -> GeometricOutput:
        """
        Advance one control period (:func:`geometric_step`).

        Parameters
        ----------
        z : array_like, shape (2,)
            Measured end heights [front, rear] [m].
        reference : array_like, shape (2,)
            Target end heights [front, rear] [m].

        Returns
        -------
        GeometricOutput

        """
        out = [np.empty(2) for _ in range(4)]
        geometric_step(self.arrays, self._pid.dt, np.asarray(z, dtype=float).reshape(2),
                       np.asarray(reference, dtype=float).reshape(2), *out)
        return GeometricOutput(*out)

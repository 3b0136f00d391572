"""
Gain value objects of every control strategy, with validation and the project's defaults.

All gains are SI. The PID of the ``pid`` and ``geometric`` strategies outputs a coil-current
demand, so its gains are in A per unit of error (A/m for positions, A/rad for pitch); the
nominal controller of ``feedback_decoupling`` outputs the new input v of Eq. 27 [m/s^3].
The defaults and how they were chosen are in ``docs/control.md`` (section "Default gains").
"""

from dataclasses import asdict, dataclass, fields, replace
import math
from typing import Mapping

import numpy as np

__all__ = [
    'ANTI_WINDUP_STRATEGIES',
    'GAIN_BOUNDS',
    'PID_OUTPUTS',
    'ControllerGains',
    'CurrentLoopGains',
    'DecouplingGains',
    'GainError',
    'GeometricGains',
    'PidGains',
    'default_gains',
]

#: Anti-windup strategies, named as in ros2_control's control_toolbox ``AntiWindupStrategy``.
ANTI_WINDUP_STRATEGIES = ('none', 'back_calculation', 'conditional_integration')

#: What the per-end PID of the ``pid`` strategy outputs (docs/control.md, "Output chain"):
#: ``current``, a coil-current deviation demand to the inner current loop (the default, the
#: paper's experimental chain), or ``voltage``, the coil voltage deviation from the operating
#: point directly (the paper's linear simulation, Eq. 38/39 with u the coil voltage).
PID_OUTPUTS = ('current', 'voltage')


#: Closed range of every gain value [its unit]; the controller node's parameter ranges too
#: (msbs_core.node_parameters). Some gains must be above the lower end (``positive``).
GAIN_BOUNDS = (0.0, 1e12)


class GainError(ValueError):
    """A gain is non-finite, out of :data:`GAIN_BOUNDS`, or otherwise invalid."""


def _number(owner, name, value, *, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise GainError(f'{owner}.{name} must be a real number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise GainError(f'{owner}.{name} must be finite, got {value!r}')
    low, high = GAIN_BOUNDS
    if positive and value <= low:
        raise GainError(f'{owner}.{name} must be > {low!r}, got {value!r}')
    if not low <= value <= high:
        raise GainError(f'{owner}.{name} must be in [{low!r}, {high!r}], got {value!r}')
    return value


@dataclass(frozen=True)
class PidGains:
    """
    Gains of one filtered PID, the form of Eq. 38/39: kp + ki/s + kd N s / (s + N).

    Attributes
    ----------
    kp : float
        Proportional gain [output unit per error unit], >= 0.
    ki : float
        Integral gain [output unit per (error unit s)], >= 0.
    kd : float
        Derivative gain [output unit s per error unit], >= 0.
    n : float
        Derivative filter coefficient N of Eq. 38 [rad/s], > 0.
    anti_windup : str
        One of :data:`ANTI_WINDUP_STRATEGIES`.
    tracking_time_constant : float
        T_t of ``back_calculation`` [s], >= 0; 0 selects the default sqrt(T_i T_d)
        (T_i = kp/ki, T_d = kd/kp; T_i when kd = 0), as control_toolbox does when it is 0.
    output : str
        One of :data:`PID_OUTPUTS`; only the ``pid`` strategy reads it. ``'current'``: the
        gains are in A per unit of error and the output goes to the current loop;
        ``'voltage'``: in V per unit of error, the output is the coil-voltage deviation.
    setpoint_weight : float
        b of the proportional term kp (b r - y) [-], >= 0; 1 is proportional action on the
        error (:mod:`msbs_core.control.pid`).

    """

    kp: float
    ki: float
    kd: float
    n: float
    anti_windup: str = 'back_calculation'
    tracking_time_constant: float = 0.0
    output: str = 'current'
    setpoint_weight: float = 1.0

    def __post_init__(self):
        """Validate every gain (raise :class:`GainError`)."""
        for name in ('kp', 'ki', 'kd', 'tracking_time_constant', 'setpoint_weight'):
            object.__setattr__(self, name, _number('pid', name, getattr(self, name)))
        object.__setattr__(self, 'n', _number('pid', 'n', self.n, positive=True))
        if self.anti_windup not in ANTI_WINDUP_STRATEGIES:
            raise GainError(f'pid.anti_windup must be one of {ANTI_WINDUP_STRATEGIES}, '
                            f'got {self.anti_windup!r}')
        if self.output not in PID_OUTPUTS:
            raise GainError(f'pid.output must be one of {PID_OUTPUTS}, got {self.output!r}')

    @property
    def tracking_time(self) -> float:
        """Return the back-calculation tracking time constant actually used [s]."""
        if self.tracking_time_constant > 0.0:
            return self.tracking_time_constant
        if self.ki <= 0.0 or self.kp <= 0.0:
            return 1.0
        ti = self.kp / self.ki
        td = self.kd / self.kp
        return math.sqrt(ti * td) if td > 0.0 else ti

    def replace(self, **changes) -> 'PidGains':
        """Return a validated copy with some gains changed."""
        return replace(self, **changes)


@dataclass(frozen=True)
class CurrentLoopGains:
    """
    Inner PI current loop, tuned by its closed-loop bandwidth (pole-zero cancellation).

    kp = L_model * omega_c [V/A], ki = R_model * omega_c [V/(A s)], omega_c = 2 pi bandwidth,
    so the continuous loop I/I* = omega_c / (s + omega_c) on the controller's coil model.

    Attributes
    ----------
    bandwidth : float
        Closed-loop bandwidth [Hz], > 0.
    anti_windup : str
        One of :data:`ANTI_WINDUP_STRATEGIES` (against the +-v_max voltage limit).

    """

    bandwidth: float = 80.0
    anti_windup: str = 'conditional_integration'

    def __post_init__(self):
        """Validate the bandwidth (raise :class:`GainError`)."""
        object.__setattr__(self, 'bandwidth', _number('current_loop', 'bandwidth',
                                                      self.bandwidth, positive=True))
        if self.anti_windup not in ANTI_WINDUP_STRATEGIES:
            raise GainError(f'current_loop.anti_windup must be one of '
                            f'{ANTI_WINDUP_STRATEGIES}, got {self.anti_windup!r}')

    def pi_gains(self, inductance, resistance):
        """
        Return (kp [V/A], ki [V/(A s)]) arrays for coil inductances and resistances.

        Parameters
        ----------
        inductance, resistance : array_like, shape (2,)
            Coil-pair model L [H] and R [ohm].

        """
        omega = 2.0 * math.pi * self.bandwidth
        return (np.asarray(inductance, dtype=float) * omega,
                np.asarray(resistance, dtype=float) * omega)


@dataclass(frozen=True)
class GeometricGains:
    """
    PIDs of the geometric strategy on z_c (Eq. 35, [A/m]) and on theta (Eq. 36, [A/rad]).

    The output of the theta PID is the differential current u_c,theta; the allocation after
    Eq. 29 adds it to the front and subtracts it from the rear demand.
    """

    kp_z: float
    ki_z: float
    kd_z: float
    n_z: float
    kp_theta: float
    ki_theta: float
    kd_theta: float
    n_theta: float
    anti_windup: str = 'back_calculation'
    #: Setpoint weights b of the proportional terms [-] (:class:`PidGains`).
    b_z: float = 1.0
    b_theta: float = 1.0

    def __post_init__(self):
        """Validate by building both channel PIDs (raise :class:`GainError`)."""
        self.z_channel()
        self.theta_channel()

    def z_channel(self) -> PidGains:
        """Return the z_c channel's PID gains (Eq. 35)."""
        return PidGains(self.kp_z, self.ki_z, self.kd_z, self.n_z, self.anti_windup,
                        setpoint_weight=self.b_z)

    def theta_channel(self) -> PidGains:
        """Return the theta channel's PID gains (Eq. 36)."""
        return PidGains(self.kp_theta, self.ki_theta, self.kd_theta, self.n_theta,
                        self.anti_windup, setpoint_weight=self.b_theta)


@dataclass(frozen=True)
class DecouplingGains:
    """
    Nominal controller K_vn of each decoupled 1/s^3 channel (Eq. 28/29).

    v = -(ki * integral(e) + kp * e + kd * de/dt + kdd * d2e/dt2), e = y - r, the paper's PID
    structure plus an acceleration term. Closed loop per channel:
    s^4 + kdd s^3 + kd s^2 + kp s + ki; the gains must make it Hurwitz.

    Attributes
    ----------
    ki : float
        Integral gain [1/s^4], >= 0.
    kp : float
        Position gain [1/s^3], > 0.
    kd : float
        Rate gain [1/s^2], > 0.
    kdd : float
        Acceleration gain [1/s], > 0.

    """

    ki: float
    kp: float
    kd: float
    kdd: float

    def __post_init__(self):
        """Validate the gains and the Hurwitz condition (raise :class:`GainError`)."""
        object.__setattr__(self, 'ki', _number('feedback_decoupling', 'ki', self.ki))
        for name in ('kp', 'kd', 'kdd'):
            object.__setattr__(self, name, _number('feedback_decoupling', name,
                                                   getattr(self, name), positive=True))
        roots = np.roots([1.0, self.kdd, self.kd, self.kp, self.ki])
        if self.ki > 0.0 and not np.all(roots.real < 0.0):
            raise GainError('feedback_decoupling gains do not stabilise the decoupled 1/s^3 '
                            'channel: s^4 + kdd s^3 + kd s^2 + kp s + ki has roots '
                            f'{np.round(roots, 3).tolist()}')
        if self.ki == 0.0:
            roots = np.roots([1.0, self.kdd, self.kd, self.kp])
            if not np.all(roots.real < 0.0):
                raise GainError('feedback_decoupling gains do not stabilise the decoupled '
                                '1/s^3 channel: s^3 + kdd s^2 + kd s + kp has roots '
                                f'{np.round(roots, 3).tolist()}')

    @classmethod
    def from_poles(cls, pole: float, integral_pole: float) -> 'DecouplingGains':
        """
        Place the closed-loop poles of a channel: (s + pole)^3 (s + integral_pole).

        Without integral action (s + pole)^3 returns an initial error e0 to zero without
        overshoot, e0 exp(-pole t) (1 + pole t + (pole t)^2 / 2); a slower integral pole
        adds zero steady-state error under model mismatch at the cost of a small overshoot.

        Parameters
        ----------
        pole : float
            Triple pole magnitude [rad/s], > 0.
        integral_pole : float
            Integral-action pole magnitude [rad/s], >= 0 (0: no integral action).

        """
        w = _number('feedback_decoupling', 'pole', pole, positive=True)
        wi = _number('feedback_decoupling', 'integral_pole', integral_pole)
        coeffs = np.polymul([1.0, 3.0 * w, 3.0 * w * w, w ** 3], [1.0, wi])
        return cls(kdd=float(coeffs[1]), kd=float(coeffs[2]), kp=float(coeffs[3]),
                   ki=float(coeffs[4]))

    def as_array(self) -> np.ndarray:
        """Return [ki, kp, kd, kdd]."""
        return np.array([self.ki, self.kp, self.kd, self.kdd])


@dataclass(frozen=True)
class ControllerGains:
    """All gains of the controller, one value object per strategy plus the current loop."""

    pid: PidGains
    geometric: GeometricGains
    feedback_decoupling: DecouplingGains
    current_loop: CurrentLoopGains

    def with_strategy_gains(self, strategy: str, changes: Mapping[str, float]
                            ) -> 'ControllerGains':
        """
        Return a copy with some gains of one strategy (or ``current_loop``) changed.

        Parameters
        ----------
        strategy : str
            ``'pid'``, ``'geometric'``, ``'feedback_decoupling'`` or ``'current_loop'``.
        changes : mapping
            Gain name -> new value; names as the attributes of that strategy's gain object.

        Raises
        ------
        GainError
            Unknown strategy or gain name, or an invalid value.

        """
        names = [f.name for f in fields(self)]
        if strategy not in names:
            raise GainError(f'unknown gain group {strategy!r}; valid: {names}')
        current = getattr(self, strategy)
        valid = [f.name for f in fields(current)]
        unknown = sorted(set(changes) - set(valid))
        if unknown:
            raise GainError(f'unknown {strategy} gain(s) {unknown}; valid: {valid}')
        try:
            updated = replace(current, **dict(changes))
        except TypeError as error:
            raise GainError(str(error)) from None
        return replace(self, **{strategy: updated})

    def to_flat(self) -> dict:
        """Return ``{'<group>.<name>': value}`` (the controller node's parameter names)."""
        flat = {}
        for group in fields(self):
            for name, value in asdict(getattr(self, group.name)).items():
                flat[f'{group.name}.{name}'] = value
        return flat


# Default gains: the output of msbs_core.control.design for the stated specifications below,
# rounded to 4 significant digits (test_control_design.py recomputes them from the specs;
# reasoning in docs/control.md, "Default gains").
#: Per-end PID (the paper's independent controllers), loop-shaped on the heave mode alone:
#: crossover 252 rad/s, PD zero at crossover/6, integral zero at crossover/40, N = 800 rad/s
#: (the paper's experimental N); PM 32 deg, GM 6.7 dB on heave, unstable pitch mode.
PID_DESIGN = dict(crossover=252.0, derivative_ratio=6.0, integral_ratio=40.0, n=800.0)
#: Geometric: the same three closed-loop poles in the z_c and theta channels, a pair at
#: 120 rad/s with damping 0.9 and an integral pole at 6 rad/s (slow enough for < 2 %
#: overshoot from an initial offset, fast enough to settle a switch within 0.3 s), setpoint
#: weights that cancel the integral pole in the reference path.
GEOMETRIC_DESIGN = dict(bandwidth=120.0, damping=0.9, integral_pole=6.0, n=800.0)
_PID = dict(kp=5598.0, ki=35270.0, kd=133.3, n=800.0)
_GEOMETRIC_Z = dict(kp_z=3178.0, ki_z=15990.0, kd_z=57.89, n_z=800.0, b_z=0.8961)
_GEOMETRIC_THETA = dict(kp_theta=287.6, ki_theta=1342.0, kd_theta=4.909, n_theta=800.0,
                        b_theta=0.9034)
_DECOUPLING_POLES = dict(pole=60.0, integral_pole=2.0)
_CURRENT_LOOP_BANDWIDTH = 80.0


def default_gains() -> ControllerGains:
    """Return the project's default gains (values and reasoning: ``docs/control.md``)."""
    return ControllerGains(
        pid=PidGains(**_PID),
        geometric=GeometricGains(**_GEOMETRIC_Z, **_GEOMETRIC_THETA),
        feedback_decoupling=DecouplingGains.from_poles(**_DECOUPLING_POLES),
        current_loop=CurrentLoopGains(bandwidth=_CURRENT_LOOP_BANDWIDTH),
    )

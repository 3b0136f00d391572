"""
Inner PI current loop of each coil pair (shared by the ``pid`` and ``geometric`` chains).

The paper's experiment processes the outer controller's output "through the current loop"
(Section 3.3). Per coil pair (Eq. 15/16, L dI/dt = u - R I) the loop is
u = kp (I* - I) + ki integral(I* - I), clipped at +-v_max, with kp = L omega_c and
ki = R omega_c from the controller's coil model: the PI zero cancels the coil pole R/L and
the continuous closed loop is I/I* = omega_c / (s + omega_c). The integrator holds the
steady voltage R I of the bias current. The bandwidth choice is in ``docs/control.md``.
"""

from typing import NamedTuple

import numpy as np

from .gains import CurrentLoopGains, PidGains
from .pid import Pid

__all__ = ['CurrentLoop', 'CurrentLoopOutput']


class CurrentLoopOutput(NamedTuple):
    """Output of one :meth:`CurrentLoop.update`."""

    #: Voltage command per coil pair after the +-v_max limit [V], shape (2,).
    voltage: np.ndarray
    #: Voltage before the limit [V], shape (2,).
    unclipped: np.ndarray
    #: The voltage was clipped, shape (2,).
    saturated: np.ndarray


class CurrentLoop:
    """
    PI current loops of the front and rear coil pairs.

    Parameters
    ----------
    gains : CurrentLoopGains
        Bandwidth and anti-windup strategy.
    dt : float
        Control period [s].
    inductance, resistance : array_like, shape (2,)
        Coil-pair model L [H] and R [ohm] (the controller's model, possibly mismatched).
    v_max : float
        Voltage limit [V].

    """

    def __init__(self, gains: CurrentLoopGains, *, dt: float, inductance, resistance,
                 v_max: float):
        """Build the two PI loops."""
        self._inductance = np.asarray(inductance, dtype=float).reshape(2)
        self._resistance = np.asarray(resistance, dtype=float).reshape(2)
        self.v_max = float(v_max)
        self._pi = None
        self.dt = float(dt)
        self.set_gains(gains)

    @property
    def gains(self) -> CurrentLoopGains:
        """Return the current-loop gains."""
        return self._gains

    @property
    def arrays(self):
        """Return the arrays of both PI loops, stepped by ``pid_step`` (see ``Pid.arrays``)."""
        return self._pi.arrays

    @property
    def pi_gains(self):
        """Return (kp [V/A], ki [V/(A s)]), each of shape (2,)."""
        return self._kp.copy(), self._ki.copy()

    def _pid_gains(self):
        return [PidGains(kp=float(kp), ki=float(ki), kd=0.0, n=1.0,
                         anti_windup=self._gains.anti_windup)
                for kp, ki in zip(self._kp, self._ki)]

    def set_gains(self, gains: CurrentLoopGains):
        """Apply new gains; the integrator (the held voltage) is kept."""
        self._gains = gains
        self._kp, self._ki = gains.pi_gains(self._inductance, self._resistance)
        if self._pi is None:
            self._pi = Pid(self._pid_gains(), dt=self.dt, output_min=-self.v_max,
                           output_max=self.v_max)
        else:
            self._pi.set_gains(self._pid_gains())

    def initialise(self, *, voltage, demand, current):
        """
        Set the integrator so the loop outputs ``voltage`` for this demand and current.

        Parameters
        ----------
        voltage : array_like, shape (2,)
            Voltage to continue from [V].
        demand, current : array_like, shape (2,)
            Current demand I* and measured current I [A].

        """
        error = np.asarray(demand, dtype=float) - np.asarray(current, dtype=float)
        self._pi.initialise(output=voltage, error=error, measurement=np.zeros(2),
                            rate=np.zeros(2))

    def set_integral(self, voltage):
        """Set the integrator (the voltage held at zero current error) [V], shape (2,)."""
        self._pi.start(integral=np.asarray(voltage, dtype=float).reshape(2),
                       measurement=np.zeros(2), rate=np.zeros(2))

    def preview(self, demand, current) -> np.ndarray:
        """Return the unclipped voltage update() would give, without changing the state."""
        error = np.asarray(demand, dtype=float) - np.asarray(current, dtype=float)
        return self._pi.preview(error, np.zeros(2))

    def update(self, demand, current) -> CurrentLoopOutput:
        """
        Advance one control period.

        Parameters
        ----------
        demand : array_like, shape (2,)
            Total current demand I* per coil pair (bias + deviation) [A].
        current : array_like, shape (2,)
            Current used as feedback [A].

        Returns
        -------
        CurrentLoopOutput

        """
        error = np.asarray(demand, dtype=float) - np.asarray(current, dtype=float)
        out = self._pi.update(error, np.zeros(2))
        return CurrentLoopOutput(out.output, out.unclipped, out.saturated)

"""
The offline closed loop as one compiled loop over the same kernels as the classes.

:func:`msbs_core.simulation.simulate` steps :class:`~msbs_core.plant.Plant`,
:class:`~msbs_core.sensor.SensorModel` and :class:`~msbs_core.control.controller.Controller`
once per control period from Python. Those classes keep their state in numpy arrays and do
their work in kernels (:mod:`msbs_core.jit`): :func:`~msbs_core.physics.nonlinear_integrate`
(Eq. 5, 6, 13, 15, 16), :func:`~msbs_core.sensor.sensor_step`,
:func:`~msbs_core.control.controller.controller_step` (Kalman filter, Eq. 23-39). This module
runs the same kernels on the same arrays from one compiled loop, :func:`closed_loop`, so that
nothing of the physics, the sensor or the control laws is written twice.

The compiled loop runs the ordinary steps. It hands a step back to Python, which runs it with
the classes, when

* a strategy switch is due at that step (``Controller.switch`` then ``Controller.update``),
* the controller declines the step (:func:`controller_step` returns 1: stale measurement,
  bumpless restart after the fail-safe),

and then resumes with the next plant step. Only the nonlinear plant variant runs here; the
linear variant and live changes (dynamic pressure set by hand, parameter updates) stay with
the step-by-step classes.
"""

import numpy as np

from .jit import kernel
from .physics import end_kinematics, nonlinear_integrate, plant_input, stop_force
from .control.controller import controller_step, S_FAILSAFE
from .sensor import sensor_step_drawn

__all__ = ['DIVERGED', 'closed_loop']

#: Returned by :func:`closed_loop` (as ``DIVERGED - k``) when the state of step k+1 is not
#: finite.
DIVERGED = -1


@kernel
def closed_loop(start, given, stop, events, p, dt, substeps, q, x, u_applied, sensor,
                strategy, controller, truth, z_true, contact, measured, measured_valid,
                voltage, demand, saturated, failsafe, state_estimate):
    """
    Run control steps ``start`` .. ``stop - 1`` of the closed loop, in place.

    Step k: the plant's state of step k is recorded; the sensor reads it
    (:func:`~msbs_core.sensor.sensor_step_drawn`); the controller answers
    (:func:`~msbs_core.control.controller.controller_step`); the plant integrates one period
    with the answer held (:func:`~msbs_core.physics.nonlinear_integrate`).

    Parameters
    ----------
    start : int
        First step.
    given : bool
        Step ``start`` was read and answered by the caller (its rows of ``measured`` ..
        ``state_estimate`` are filled); only its plant step is run.
    stop : int
        One past the last step.
    events : ndarray of int64
        Steps the caller runs itself (sorted): the loop returns at them.
    p : PlantConfig
        The plant's configuration (:func:`~msbs_core.physics.plant_config`).
    dt : float
        Control period [s].
    substeps : int
        RK4 sub-steps per period.
    q : ndarray, shape (stop,)
        Dynamic pressure over each period [Pa].
    x : ndarray, shape (6,)
        Plant state; updated.
    u_applied : ndarray, shape (2,)
        Voltages applied over the last period [V]; updated.
    sensor : SensorArrays
        The :class:`~msbs_core.sensor.SensorArrays` of the run.
    strategy : int
        Active strategy code.
    controller : tuple
        ``Controller.arrays``.
    truth : ndarray, shape (stop, 6)
        Written: plant state of each step.
    z_true : ndarray, shape (stop, 2)
        Written: true end heights [m] (Eq. 13).
    contact : ndarray of bool, shape (stop,)
        Written: an end is inside a stop.
    measured : ndarray, shape (stop, 4)
        Written: sensor readings (NaN where invalid).
    measured_valid : ndarray of bool, shape (stop, 4)
        Written: their validity.
    voltage, demand : ndarray, shape (stop, 2)
        Written: the controller's voltages [V] and current demands [A].
    saturated : ndarray of bool, shape (stop, 2)
        Written: the voltage was clipped.
    failsafe : ndarray of bool, shape (stop,)
        Written: the controller was in its fail-safe.
    state_estimate : ndarray, shape (stop, 6)
        Written: estimated X_v after the step.

    Returns
    -------
    int
        ``stop`` when done; a step in ``events`` or declined by the controller (its sensor
        reading is in ``measured``/``measured_valid``, nothing else of it is done); or
        ``DIVERGED - k`` when the plant state became non-finite after step k.

    """
    cfg, cs, estimator, pid, geometric, current_loop, decoupling = controller
    next_event = 0
    while next_event < events.shape[0] and events[next_event] < start + (1 if given else 0):
        next_event += 1
    y = np.empty(4)
    used = np.empty(4, dtype=np.bool_)
    errors = np.empty(2)
    for k in range(start, stop):
        if not (given and k == start):
            t = k * dt
            # end heights (Eq. 13) and contact flags as Plant.sample reports them, without
            # the forces nothing here records
            _, ze1, ze5, zd1, zd5 = end_kinematics(p, x[0], x[1], x[2], x[3])
            truth[k, :] = x
            z_true[k, 0] = ze1
            z_true[k, 1] = ze5
            contact[k] = stop_force(p, ze1, zd1)[1] or stop_force(p, ze5, zd5)[1]
            sensor_step_drawn(sensor.cfg, sensor.state, sensor.draws, k, t,
                              (ze1, ze5, x[4], x[5]))
            measured[k] = sensor.state.values
            measured_valid[k] = sensor.state.valid
            if next_event < events.shape[0] and events[next_event] == k:
                return k
            y[:] = measured[k]
            if controller_step(strategy, cfg, cs, estimator, pid, geometric, current_loop,
                               decoupling, t, np.nan, y, measured_valid[k], 1, voltage[k],
                               demand[k], saturated[k], errors, used):
                return k
            failsafe[k] = cs[S_FAILSAFE] != 0.0
            for c in range(6):
                state_estimate[k, c] = estimator[3][c] + estimator[5][c]
        u_f, u_b = plant_input(p, voltage[k, 0], voltage[k, 1], u_applied[0],
                               u_applied[1])[:2]
        u_applied[0] = u_f
        u_applied[1] = u_b
        x0, x1, x2, x3, x4, x5 = nonlinear_integrate(p, (x[0], x[1], x[2], x[3], x[4], x[5]),
                                                     u_f, u_b, q[k], dt / substeps, substeps)
        if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2) and np.isfinite(x3)
                and np.isfinite(x4) and np.isfinite(x5)):
            return DIVERGED - k
        x[0] = x0
        x[1] = x1
        x[2] = x2
        x[3] = x3
        x[4] = x4
        x[5] = x5
    return stop

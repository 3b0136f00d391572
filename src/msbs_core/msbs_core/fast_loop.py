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

from typing import NamedTuple

import numpy as np

from .jit import kernel
from .physics import end_kinematics, nonlinear_integrate, plant_input, stop_force
from .control.controller import controller_step, Measurement, StepOutput
from .sensor import sensor_step_drawn

__all__ = ['DIVERGED', 'LoopRecord', 'PlantRun', 'closed_loop']

#: Returned by :func:`closed_loop` (as ``DIVERGED - k``) when the state of step k+1 is not
#: finite.
DIVERGED = -1


class PlantRun(NamedTuple):
    """The plant's part of a run of :func:`closed_loop`."""

    #: The plant's configuration (:func:`~msbs_core.physics.plant_config`).
    cfg: tuple
    #: Control period [s].
    dt: float
    #: RK4 sub-steps per period.
    substeps: int
    #: Dynamic pressure over each period [Pa], shape (N,).
    q: np.ndarray
    #: Plant state, shape (6,); updated.
    x: np.ndarray
    #: Voltages applied over the last period [V], shape (2,); updated.
    u_applied: np.ndarray


class LoopRecord(NamedTuple):
    """The arrays :func:`closed_loop` writes, one row per step (N rows)."""

    #: Plant state of each step, (N, 6).
    truth: np.ndarray
    #: True end heights [m] (Eq. 13), (N, 2).
    z_true: np.ndarray
    #: An end is inside a stop, bool (N,).
    contact: np.ndarray
    #: Sensor readings (NaN where invalid), (N, 4).
    measured: np.ndarray
    #: Their validity, bool (N, 4).
    measured_valid: np.ndarray
    #: The controller's voltages [V], (N, 2).
    voltage: np.ndarray
    #: Its current demands [A], (N, 2).
    demand: np.ndarray
    #: The voltage was clipped, bool (N, 2).
    saturated: np.ndarray
    #: The controller was in its fail-safe, bool (N,).
    failsafe: np.ndarray
    #: Estimated X_v after the step, (N, 6).
    state_estimate: np.ndarray


@kernel
def closed_loop(start, given, stop, events, plant, sensor, controller, record):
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
        Step ``start`` was read and answered by the caller (its rows of ``record.measured``
        .. ``record.state_estimate`` are filled); only its plant step is run.
    stop : int
        One past the last step.
    events : ndarray of int64
        Steps the caller runs itself (sorted): the loop returns at them.
    plant : PlantRun
        The plant's configuration, schedule and state (updated).
    sensor : SensorArrays
        The :class:`~msbs_core.sensor.SensorArrays` of the run.
    controller : ControllerArrays
        ``Controller.arrays`` (the active strategy is ``controller.state.strategy``).
    record : LoopRecord
        Written: the rows of the steps run.

    Returns
    -------
    int
        ``stop`` when done; a step in ``events`` or declined by the controller (its sensor
        reading is in ``record.measured``/``measured_valid``, nothing else of it is done); or
        ``DIVERGED - k`` when the plant state became non-finite after step k.

    """
    p = plant.cfg
    x = plant.x
    u_applied = plant.u_applied
    dt = plant.dt
    substeps = plant.substeps
    cfg, cs, parts = controller
    estimator = parts.estimator
    measured = record.measured
    measured_valid = record.measured_valid
    next_event = 0
    while next_event < events.shape[0] and events[next_event] < start + (1 if given else 0):
        next_event += 1
    y = np.empty(4)
    errors = np.empty(2)
    used = np.empty(4, dtype=np.bool_)
    for k in range(start, stop):
        if not (given and k == start):
            t = k * dt
            # end heights (Eq. 13) and contact flags as Plant.sample reports them, without
            # the forces nothing here records
            _, ze1, ze5, zd1, zd5 = end_kinematics(p, x[0], x[1], x[2], x[3])
            record.truth[k, :] = x
            record.z_true[k, 0] = ze1
            record.z_true[k, 1] = ze5
            record.contact[k] = stop_force(p, ze1, zd1)[1] or stop_force(p, ze5, zd5)[1]
            sensor_step_drawn(sensor.cfg, sensor.state, sensor.draws, k, t,
                              (ze1, ze5, x[4], x[5]))
            measured[k] = sensor.state.values
            measured_valid[k] = sensor.state.valid
            if next_event < events.shape[0] and events[next_event] == k:
                return k
            y[:] = measured[k]
            out = StepOutput(record.voltage[k], record.demand[k], record.saturated[k], errors,
                             used)
            if controller_step(cfg, cs, parts, Measurement(t, np.nan, y, measured_valid[k], 1),
                               out):
                return k
            record.failsafe[k] = cs.failsafe
            for c in range(6):
                record.state_estimate[k, c] = estimator.x_op[c] + estimator.x[c]
        u_f, u_b = plant_input(p, record.voltage[k, 0], record.voltage[k, 1], u_applied[0],
                               u_applied[1])[:2]
        u_applied[0] = u_f
        u_applied[1] = u_b
        x0, x1, x2, x3, x4, x5 = nonlinear_integrate(p, (x[0], x[1], x[2], x[3], x[4], x[5]),
                                                     u_f, u_b, plant.q[k], dt / substeps,
                                                     substeps)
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

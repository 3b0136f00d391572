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

The loop runs every step, switches included: the switch schedule is data
(:class:`SwitchSchedule`), and at a scheduled step the loop requests the switch in the
controller's state record (:func:`~msbs_core.control.controller.request_switch`, what
``Controller.switch`` does) before the controller answers; the wait for a braking instant,
the transfer, the staged capture, the fail-safe and the restart after it are inside
:func:`~msbs_core.control.controller.controller_step`. Only the nonlinear plant variant runs
here; the linear variant and live changes (dynamic pressure set by hand, parameter updates)
stay with the step-by-step classes; a setpoint change re-linearises the controller's model
between two runs of the loop.
"""

from typing import NamedTuple

import numpy as np

from .jit import kernel
from .physics import end_kinematics, nonlinear_integrate, plant_input, stop_force
from .control.controller import controller_step, Measurement, request_switch, StepOutput
from .sensor import sensor_step_drawn

__all__ = ['DIVERGED', 'LoopRecord', 'PlantRun', 'SwitchLog', 'SwitchSchedule', 'closed_loop',
           'loop_record']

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


class SwitchSchedule(NamedTuple):
    """Strategy switches requested during a run of :func:`closed_loop`, in request order."""

    #: Step at which each request is made (non-decreasing), int64 (M,).
    steps: np.ndarray
    #: Requested strategy codes (index in ``msbs_core.control.STRATEGIES``), int64 (M,).
    codes: np.ndarray


class SwitchLog(NamedTuple):
    """The switches a run of :func:`closed_loop` applied (``count[0]`` rows used)."""

    #: Request time of each switch [s], (N,).
    t: np.ndarray
    #: Outgoing strategy code, int64 (N,).
    from_code: np.ndarray
    #: Incoming strategy code, int64 (N,).
    to_code: np.ndarray
    #: Step of the incoming strategy's first command, int64 (N,).
    step: np.ndarray
    #: Incoming minus outgoing command on the same measurement [V], (N, 2).
    jump: np.ndarray
    #: Rows used, int64 (1,).
    count: np.ndarray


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
    #: The strategy code after the step, int64 (N,).
    strategy: np.ndarray
    #: The switches applied.
    switches: SwitchLog


def loop_record(n: int) -> LoopRecord:
    """Return a :class:`LoopRecord` for ``n`` steps (zeros; no switch logged)."""
    return LoopRecord(
        truth=np.zeros((n, 6)), z_true=np.zeros((n, 2)), contact=np.zeros(n, dtype=bool),
        measured=np.zeros((n, 4)), measured_valid=np.zeros((n, 4), dtype=bool),
        voltage=np.zeros((n, 2)), demand=np.zeros((n, 2)),
        saturated=np.zeros((n, 2), dtype=bool), failsafe=np.zeros(n, dtype=bool),
        state_estimate=np.full((n, 6), np.nan), strategy=np.zeros(n, dtype=np.int64),
        switches=SwitchLog(np.zeros(n), np.zeros(n, dtype=np.int64),
                           np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                           np.zeros((n, 2)), np.zeros(1, dtype=np.int64)))


@kernel
def closed_loop(start, stop, schedule, plant, sensor, controller, record):
    """
    Run control steps ``start`` .. ``stop - 1`` of the closed loop, in place.

    Step k: the plant's state of step k is recorded; the sensor reads it
    (:func:`~msbs_core.sensor.sensor_step_drawn`); the switches scheduled for step k are
    requested (:func:`~msbs_core.control.controller.request_switch`, at t = k dt); the
    controller answers (:func:`~msbs_core.control.controller.controller_step`); the plant
    integrates one period with the answer held (:func:`~msbs_core.physics.nonlinear_integrate`).

    Parameters
    ----------
    start : int
        First step.
    stop : int
        One past the last step.
    schedule : SwitchSchedule
        Switch requests (those before ``start`` are skipped).
    plant : PlantRun
        The plant's configuration, schedule and state (updated).
    sensor : SensorArrays
        The :class:`~msbs_core.sensor.SensorArrays` of the run.
    controller : ControllerArrays
        ``Controller.arrays`` (the active strategy is ``controller.state.strategy``).
    record : LoopRecord
        Written: the rows of the steps run, and the switches applied.

    Returns
    -------
    int
        ``stop`` when done, or ``DIVERGED - k`` when the plant state became non-finite
        after step k.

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
    log = record.switches
    request = 0
    while request < schedule.steps.shape[0] and schedule.steps[request] < start:
        request += 1
    y = np.empty(4)
    errors = np.empty(2)
    used = np.empty(4, dtype=np.bool_)
    for k in range(start, stop):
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
        while request < schedule.steps.shape[0] and schedule.steps[request] == k:
            request_switch(cs, schedule.codes[request], t)
            request += 1
        y[:] = measured[k]
        out = StepOutput(record.voltage[k], record.demand[k], record.saturated[k], errors,
                         used)
        switches = cs.switch_count
        controller_step(cfg, cs, parts, Measurement(t, np.nan, y, measured_valid[k], 1), out)
        if cs.switch_count != switches:
            row = log.count[0]
            log.t[row] = cs.switch_time
            log.from_code[row] = cs.previous
            log.to_code[row] = cs.strategy
            log.step[row] = k
            log.jump[row, 0] = cs.jump[0]
            log.jump[row, 1] = cs.jump[1]
            log.count[0] = row + 1
        record.strategy[k] = cs.strategy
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

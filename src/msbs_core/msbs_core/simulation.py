"""
Offline closed loop without ROS: plant + sensor model + controller, in lockstep.

The same modules as the nodes (:mod:`msbs_core.plant`, :mod:`msbs_core.sensor`,
:mod:`msbs_core.control.controller`) and the same protocol: the plant's sample of step k
goes through the sensor to the controller, whose command is held by the plant over the
period to step k+1. The controller sees only the sensor readings, never the plant's truth.

Two engines run it: ``'python'`` steps the three objects from a Python loop, ``'compiled'``
runs the same kernels on the same objects' arrays from one compiled loop
(:mod:`msbs_core.fast_loop`), switches, fail-safe and restart included (a setpoint change
re-linearises the controller's model between two runs of that loop). ``'auto'`` (default) takes
``'compiled'`` for the nonlinear plant when the kernels are compiled (:mod:`msbs_core.jit`).
Both give the same result (the tests compare them).
"""

import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from . import jit
from .control import STRATEGIES
from .control.controller import Controller, EstimatorSettings, SwitchRecord
from .control.gains import ControllerGains
from .control.geometric import geometric_features
from .params import MsbsParams
from .plant import Plant, PlantDivergedError
from .sensor import sensor_arrays, SensorModel, SensorParams
from .settling import settling_time

__all__ = ['ENGINES', 'ResponseMetrics', 'SimulationResult', 'response_metrics', 'simulate']

#: Engines of :func:`simulate`.
ENGINES = ('auto', 'compiled', 'python')


class SimulationResult(NamedTuple):
    """Arrays of one offline run, one row per control step k = 0 .. N-1."""

    #: Step times [s], shape (N,).
    t: np.ndarray
    #: Plant state [z_o, theta, dz_o, dtheta, I_vf, I_vb] at each step, shape (N, 6).
    truth: np.ndarray
    #: True end heights [z_e1, z_e5] [m], shape (N, 2).
    z_true: np.ndarray
    #: Sensor readings [z_front, z_rear, I_front, I_rear] (NaN when invalid), shape (N, 4).
    measured: np.ndarray
    #: Validity flags of the readings, shape (N, 4).
    measured_valid: np.ndarray
    #: Voltage commands answering each step [V], shape (N, 2).
    voltage: np.ndarray
    #: Total current demands [A] (NaN under feedback_decoupling), shape (N, 2).
    current_demand: np.ndarray
    #: Voltage clipped at +-v_max, shape (N, 2).
    voltage_saturated: np.ndarray
    #: Controller in fail-safe, shape (N,).
    failsafe: np.ndarray
    #: Active strategy per step, shape (N,).
    strategy: np.ndarray
    #: Estimated X_v, shape (N, 6).
    state_estimate: np.ndarray
    #: Estimated pitch [rad], shape (N,).
    pitch_estimate: np.ndarray
    #: Plant contact with a stop at either end, shape (N,).
    contact: np.ndarray
    #: :class:`~msbs_core.control.controller.SwitchRecord` of every switch.
    switches: list

    @property
    def pitch(self) -> np.ndarray:
        """Return the true pitch [rad], shape (N,)."""
        return self.truth[:, 1]


def simulate(params: MsbsParams, *, strategy: str = 'pid', duration: float = 1.0,
             variant: str = 'nonlinear', pitch0_deg: float = 0.0, z_cm0: float = 0.0,
             controller_params: Optional[MsbsParams] = None,
             sensor_params: Optional[SensorParams] = None, seed: int = 0,
             switch_at: Optional[Sequence[Tuple[float, str]]] = None,
             gains: Optional[ControllerGains] = None,
             setpoints: Tuple[float, float] = (0.0, 0.0),
             setpoint_at: Optional[Sequence[Tuple[float, Tuple[float, float]]]] = None,
             max_measurement_age: float = 0.005,
             estimator: Optional[EstimatorSettings] = None,
             engine: str = 'auto') -> SimulationResult:
    """
    Run the closed loop offline.

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters.
    strategy : str
        Initial strategy.
    duration : float
        Simulated time [s]; N = round(duration / control_period) steps.
    variant : {'nonlinear', 'linear'}
        Plant variant.
    pitch0_deg : float
        Initial pitch [deg].
    z_cm0 : float
        Initial centre-of-mass height [m].
    controller_params : MsbsParams, optional
        The controller's model (default: the plant's ``params``; pass
        ``params.mismatched(...)`` for robustness studies).
    sensor_params : SensorParams, optional
        Default ``SensorParams()``; its seed is replaced by ``seed``.
    seed : int
        Seed of the sensor noise.
    switch_at : sequence of (float, str), optional
        Strategy switches (time [s], strategy), applied at the first step with t >= time.
    gains : ControllerGains, optional
        Controller gains (default gains otherwise).
    setpoints : tuple of float
        Target heights (front, rear) [m] at the start.
    setpoint_at : sequence of (float, (float, float)), optional
        Set-point changes (time [s], (front, rear) [m]), applied like ``switch_at`` at the
        first step with t >= time, before the controller answers that step
        (:meth:`Controller.set_setpoints`).
    max_measurement_age : float
        Controller fail-safe threshold [s].
    estimator : EstimatorSettings, optional
        Controller's Kalman filter settings.
    engine : {'auto', 'compiled', 'python'}
        How the loop is run (module docstring); ``'compiled'`` needs the nonlinear variant.

    Returns
    -------
    SimulationResult

    """
    if engine not in ENGINES:
        raise ValueError(f'engine must be one of {ENGINES}, got {engine!r}')
    if engine == 'compiled' and variant != 'nonlinear':
        raise ValueError("engine 'compiled' runs the nonlinear plant only")
    dt = params.timing.control_period
    n = int(round(float(duration) / dt))
    if n < 1:
        raise ValueError(f'duration {duration!r} is shorter than one control period')
    plant = Plant(params, variant=variant, z_cm0=z_cm0, pitch0=math.radians(pitch0_deg))
    sensor_params = SensorParams() if sensor_params is None else sensor_params
    sensor = SensorModel(sensor_params.replace(seed=int(seed)), control_period=dt)
    controller = Controller(params if controller_params is None else controller_params,
                            strategy=strategy, gains=gains, setpoints=setpoints,
                            max_measurement_age=max_measurement_age, estimator=estimator)
    pending = sorted([(float(t), ('switch', s)) for t, s in (switch_at or [])]
                     + [(float(t), ('setpoint', tuple(sp))) for t, sp in (setpoint_at or [])],
                     key=lambda item: item[0])
    if engine == 'compiled' or (engine == 'auto' and variant == 'nonlinear' and jit.ENABLED):
        return _simulate_compiled(plant, sensor_params.replace(seed=int(seed)), controller,
                                  n, pending)
    out = {name: [] for name in ('t', 'truth', 'z_true', 'measured', 'valid', 'voltage',
                                 'demand', 'sat', 'failsafe', 'strategy', 'xhat', 'pitch_hat',
                                 'contact')}
    sample = plant.reset()
    for k in range(n):
        t = sample.time
        reading = sensor.sample(k, t, sample.z_front, sample.z_rear, sample.current_front,
                                sample.current_rear)
        _apply_due(controller, pending, t)
        valid = (reading.z_front_valid, reading.z_rear_valid, reading.current_front_valid,
                 reading.current_rear_valid)
        command = controller.update(k, t, (reading.z_front, reading.z_rear),
                                    (reading.current_front, reading.current_rear), valid)
        out['t'].append(t)
        out['truth'].append(sample.state)
        out['z_true'].append((sample.z_front, sample.z_rear))
        out['measured'].append((reading.z_front, reading.z_rear, reading.current_front,
                                reading.current_rear))
        out['valid'].append(valid)
        out['voltage'].append(command.voltage)
        out['demand'].append(command.current_demand)
        out['sat'].append(command.voltage_saturated)
        out['failsafe'].append(command.failsafe_active)
        out['strategy'].append(command.strategy)
        out['xhat'].append(command.state_estimate)
        out['pitch_hat'].append(command.pitch_estimate)
        out['contact'].append(sample.contact_front or sample.contact_rear)
        sample = plant.step(command.voltage)
    return SimulationResult(
        t=np.array(out['t']), truth=np.array(out['truth']), z_true=np.array(out['z_true']),
        measured=np.array(out['measured']), measured_valid=np.array(out['valid'], dtype=bool),
        voltage=np.array(out['voltage']), current_demand=np.array(out['demand']),
        voltage_saturated=np.array(out['sat'], dtype=bool),
        failsafe=np.array(out['failsafe'], dtype=bool), strategy=np.array(out['strategy']),
        state_estimate=np.array(out['xhat']), pitch_estimate=np.array(out['pitch_hat']),
        contact=np.array(out['contact'], dtype=bool), switches=controller.switches)


def _switch_due(t: float, time: float) -> bool:
    """Return whether a switch requested for ``time`` applies at a step of time ``t`` [s]."""
    return t >= time - 1e-12


def _apply_due(controller, pending, t):
    """Apply the requests of ``pending`` (sorted (time, (kind, value))) due at ``t``."""
    while pending and _switch_due(t, pending[0][0]):
        kind, value = pending.pop(0)[1]
        if kind == 'switch':
            controller.switch(value, t)
        else:
            controller.set_setpoints(*value)


def _due_step(time: float, dt: float) -> int:
    """Return the first step k at which a request for ``time`` [s] is due (:func:`_switch_due`)."""
    k = max(0, math.ceil(time / dt))                    # then guard the rounding both ways
    while k > 0 and _switch_due((k - 1) * dt, time):
        k -= 1
    while not _switch_due(k * dt, time):
        k += 1
    return k


def _switch_schedule(pending, n, dt):
    """Return the :class:`~msbs_core.fast_loop.SwitchSchedule` of the switches in ``pending``."""
    from .fast_loop import SwitchSchedule
    requests = [(_due_step(time, dt), STRATEGIES.index(value))
                for time, (kind, value) in pending if kind == 'switch']
    requests = [(k, code) for k, code in requests if k < n]
    return SwitchSchedule(np.array([k for k, _ in requests], dtype=np.int64),
                          np.array([code for _, code in requests], dtype=np.int64))


def _simulate_compiled(plant: Plant, sensor_params: SensorParams, controller: Controller,
                       n: int, pending) -> SimulationResult:
    """Run :func:`simulate` with :func:`msbs_core.fast_loop.closed_loop`."""
    from .fast_loop import closed_loop, DIVERGED, loop_record, PlantRun
    dt = plant.dt
    run = PlantRun(plant.kernel_config, dt, plant.substeps, plant.dynamic_pressure_schedule(n),
                   np.array(plant.state), np.array(plant.applied_voltage))
    sensor = sensor_arrays(sensor_params, dt, n)
    record = loop_record(n)
    schedule = _switch_schedule(pending, n, dt)
    # setpoint changes re-linearise the model between runs of the loop (in request order)
    changes = [(_due_step(time, dt), value) for time, (kind, value) in pending
               if kind == 'setpoint']
    start = 0
    for k, setpoints in [c for c in changes if c[0] < n] + [(n, None)]:
        if k > start:
            end = closed_loop(start, k, schedule, run, sensor, controller.arrays, record)
            if end < 0:
                raise PlantDivergedError(f'non-finite plant state at step {DIVERGED - end + 1}')
            start = k
        if setpoints is not None:
            controller.set_setpoints(*setpoints)
    xhat = record.state_estimate
    pitch_hat = geometric_features(xhat[:, 0], xhat[:, 3], controller.length)[1]
    names = np.array([STRATEGIES[code] for code in record.strategy])    # as the Python loop's
    log = record.switches
    switches = [SwitchRecord(float(log.t[r]), STRATEGIES[log.from_code[r]],
                             STRATEGIES[log.to_code[r]], int(log.step[r]), log.jump[r].copy())
                for r in range(int(log.count[0]))]
    return SimulationResult(
        t=np.arange(n) * dt, truth=record.truth, z_true=record.z_true,
        measured=record.measured, measured_valid=record.measured_valid,
        voltage=record.voltage, current_demand=record.demand,
        voltage_saturated=record.saturated, failsafe=record.failsafe, strategy=names,
        state_estimate=xhat, pitch_estimate=pitch_hat, contact=record.contact,
        switches=switches)


class ResponseMetrics(NamedTuple):
    """Transient figures of one signal relaxing from ``initial`` to ``final``."""

    #: Time from t = 0 after which the signal stays in the band around ``final``
    #: (:func:`msbs_core.settling.settling_time`) [s]; inf when it is outside at the end.
    settling_time: float
    #: Largest excursion beyond ``final`` away from ``initial`` [% of |initial - final|].
    overshoot_percent: float
    #: Peak-to-peak of the signal over the last ``window`` seconds [signal unit].
    residual_peak_to_peak: float
    #: Largest |signal - final| over the last ``window`` seconds [signal unit].
    residual_max_error: float


def response_metrics(t, signal, *, initial: float, final: float = 0.0,
                     band_fraction: float = 0.02, window: float = 0.5) -> ResponseMetrics:
    """
    Return settling time, overshoot and residual oscillation of a transient.

    Definitions: band = ``band_fraction`` * |initial - final| around ``final`` (2 % band by
    default); settling time per :func:`msbs_core.settling.settling_time`, counted from t = 0;
    overshoot = the largest excursion past ``final`` on the side opposite ``initial``, in
    percent of |initial - final|; residual = peak-to-peak and maximal error over the last
    ``window``.

    Parameters
    ----------
    t, signal : array_like, shape (N,)
        Times [s] and samples.
    initial, final : float
        Initial offset and target value.
    band_fraction : float
        Settling band as a fraction of the initial offset.
    window : float
        Length of the final window for the residual figures [s].

    Returns
    -------
    ResponseMetrics

    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(signal, dtype=float)
    span = abs(float(initial) - float(final))
    if span == 0.0:
        raise ValueError('initial and final must differ')
    err = x - final
    settling = settling_time(t, err, band_fraction * span, start=0.0)
    direction = math.copysign(1.0, float(initial) - float(final))
    beyond = -direction * err
    overshoot = max(0.0, float(np.max(beyond))) / span * 100.0
    tail = x[t >= t[-1] - window]
    return ResponseMetrics(settling, overshoot, float(np.ptp(tail)),
                           float(np.max(np.abs(tail - final))))

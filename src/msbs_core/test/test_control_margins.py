"""Loop margins per mode, checked with python-control against loops built independently here."""

import math

import control
import numpy as np
import pytest

from msbs_core.control.controller import Controller
from msbs_core.control.feedback_decoupling import decoupling_law
from msbs_core.control.gains import default_gains
from msbs_core.control.margins import (
    controller_model, decoupling_model, loop_margins, margins_table, MarginError, mode_loop,
    pid_saturated_oscillation, sensor_delay)
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params
from msbs_core.sensor import SensorParams
from msbs_core.simulation import simulate


@pytest.fixture(scope='module')
def params():
    return load_params()


@pytest.fixture(scope='module')
def table(params):
    return {(r.strategy, r.mode, r.break_point): r
            for r in margins_table(params, break_points=('demand', 'voltage'))}


def _spectral_peak(t, y, f_min=5.0):
    y = y - np.polyval(np.polyfit(t, y, 1), t)
    n = 8 * (1 << int(np.ceil(np.log2(y.size))))
    spectrum = np.abs(np.fft.rfft(y * np.hanning(y.size), n))
    freq = np.fft.rfftfreq(n, t[1] - t[0])
    keep = freq >= f_min
    return float(freq[keep][np.argmax(spectrum[keep])])


# --------------------------------------------------------------- continuous decoupling (Eq. 28)
def test_eq27_state_feedback_makes_the_continuous_plant_exactly_diag_one_over_s_cubed(params):
    lin = analytic_linear_model(params)
    law = decoupling_law(lin.A, lin.B, lin.C)
    closed = control.ss(lin.A - lin.B @ law.K_bar, lin.B @ law.F_bar, lin.C, 0)
    for s in (2j * math.pi * 0.1, 2j * math.pi * 3.0, 2j * math.pi * 70.0,
              2j * math.pi * 900.0, 5.0 + 40.0j, -3.0 + 700.0j):
        h = closed(s)                                  # realised transfer matrix at s
        assert np.max(np.abs(h * s ** 3 - np.eye(2))) < 1e-9


# --------------------------------------------------------------- the implemented discrete loop
def _discrete_decoupling_closed_loop(params):
    """Return r -> measured [z_e1, z_e5] of the implemented loop (ZOH, latency, Kalman)."""
    dt = params.timing.control_period
    lin = analytic_linear_model(params)
    plant = control.c2d(control.ss(lin.A, lin.B, np.eye(6)[[0, 3, 2, 5]], 0), dt, 'zoh')
    delay = sensor_delay(SensorParams().latency_samples, dt)
    ctrl = decoupling_model(default_gains(), params, references=True)       # [y, r] -> u
    feedback = np.zeros((6, 4))
    feedback[:4, :4] = np.eye(4)                        # measured y back to the y inputs
    closed = control.feedback(delay * plant * ctrl, control.ss([], [], [], feedback, dt),
                              sign=1)
    select_r = control.ss([], [], [], np.vstack([np.zeros((4, 2)), np.eye(2)]), dt)
    positions = control.ss([], [], [], np.eye(4)[:2], dt)
    return positions * closed * select_r   # a pure delay from the true positions: same gain


def test_implemented_discrete_decoupling_loop_keeps_the_off_diagonal_below_minus_60_db(
        params):
    closed = _discrete_decoupling_closed_loop(params)
    omega = 2 * math.pi * np.logspace(-1, 2, 300)           # 0.1 .. 100 Hz
    mag = np.abs(closed.frequency_response(omega).complex)    # (2, 2, n)
    off_db = 20 * np.log10(np.maximum(mag[0, 1], mag[1, 0]))
    diag = np.minimum(mag[0, 0], mag[1, 1])
    assert np.max(off_db) < -60.0
    assert np.all(diag[omega < 2 * math.pi * 5.0] > 0.5)      # the diagonal does track


# --------------------------------------------------------------- margins vs python-control
def _pid_ss(kp, ki, kd, n, dt):
    """Eq. 38/39 discretised as the kernel does, written as a transfer function (order 2)."""
    z = control.tf([1.0, 0.0], [1.0], dt)
    return control.tf2ss(kp + ki * dt / (z - 1) + kd * n * (z - 1) / ((1 + n * dt) * z - 1))


def _mode_loop_ss(params, gains, mode, strategy):
    """Return the loop at the current demand of one mode, built from the mode's own model."""
    dt = params.timing.control_period
    lin = analytic_linear_model(params)
    sign = 1.0 if mode == 'heave' else -1.0
    b = lin.A[1, 2] + sign * lin.A[1, 5]
    a = lin.A[1, 0] + sign * lin.A[1, 3]
    coil_l, coil_r = params.coils.inductance_front, params.coils.resistance_front
    # mode plant from the mode voltage: states [d, d', I], outputs [d, I]
    mode_plant = control.c2d(control.ss([[0, 1, 0], [a, 0, b], [0, 0, -coil_r / coil_l]],
                                        [[0], [0], [1 / coil_l]], [[1, 0, 0], [0, 0, 1]], 0),
                             dt, 'zoh')
    to_d, to_i = mode_plant[0, 0], mode_plant[1, 0]
    z = control.tf([1.0, 0.0], [1.0], dt)
    delay = control.tf2ss(1 / z ** SensorParams().latency_samples)
    w_c = 2 * math.pi * gains.current_loop.bandwidth
    pi = control.tf2ss(coil_l * w_c + coil_r * w_c * dt / (z - 1))
    inner = control.feedback(pi, delay * to_i)                 # demand -> voltage
    if strategy == 'pid':
        law = _pid_ss(gains.pid.kp, gains.pid.ki, gains.pid.kd, gains.pid.n, dt)
    else:
        geo = gains.geometric
        length = params.model.magnet_length
        if mode == 'heave':                                    # z_c = d: gain 1
            law = _pid_ss(geo.kp_z, geo.ki_z, geo.kd_z, geo.n_z, dt)
        else:                                                  # theta = 2 d / L
            law = (2 / length) * _pid_ss(geo.kp_theta, geo.ki_theta, geo.kd_theta,
                                         geo.n_theta, dt)
    return law * delay * to_d * inner          # return ratio: the law acts on -d


@pytest.mark.parametrize('strategy,mode', [('pid', 'heave'), ('pid', 'pitch'),
                                           ('geometric', 'heave'), ('geometric', 'pitch')])
def test_margins_table_agrees_with_python_control_margin_on_an_independent_loop(
        params, table, strategy, mode):
    loop = _mode_loop_ss(params, default_gains(), mode, strategy)
    omega = np.logspace(-2, math.log10(0.999 * math.pi / loop.dt), 6000)
    gms, pms, _, w180, wc, _ = control.stability_margins(
        control.FRD(loop, omega, smooth=True), returnall=True)
    row = table[(strategy, mode, 'demand')]
    gm, pm, wcg, wcp = control.margin(control.FRD(loop, omega, smooth=True))
    assert row.gain_margin == pytest.approx(gm, rel=0.01)
    assert row.phase_margin == pytest.approx(pm, rel=0.01)
    assert row.phase_crossover == pytest.approx(wcg, rel=0.01)
    assert row.gain_crossover == pytest.approx(wcp, rel=0.01)
    upper = min([g for g in gms if g > 1.0], default=math.inf)
    assert row.upper_gain_margin == pytest.approx(upper, rel=0.01)


def test_the_per_end_pid_has_a_negative_pitch_phase_margin_and_a_stable_heave_mode(table):
    pitch, heave = table[('pid', 'pitch', 'demand')], table[('pid', 'heave', 'demand')]
    assert pitch.phase_margin < 0.0 and not pitch.stable
    assert heave.phase_margin > 30.0 and heave.gain_margin_db > 6.0 and heave.stable
    for strategy in ('geometric', 'feedback_decoupling'):
        for mode in ('heave', 'pitch'):
            row = table[(strategy, mode, 'voltage')]
            assert row.stable and row.phase_margin > 45.0


def test_margins_follow_the_loaded_gains_not_fixed_numbers(params):
    gains = default_gains()
    softer = gains.with_strategy_gains('pid', {'kp': gains.pid.kp / 2.5,
                                               'kd': gains.pid.kd / 2.5,
                                               'ki': gains.pid.ki / 2.5})
    row = loop_margins(params, 'pid', 'pitch', gains=softer)
    assert row.stable and row.phase_margin > 20.0


def test_unknown_names_and_a_missing_break_point_raise_margin_error(params):
    with pytest.raises(MarginError, match='strategy'):
        mode_loop(params, 'lqr', 'pitch')
    with pytest.raises(MarginError, match='mode'):
        mode_loop(params, 'pid', 'roll')
    with pytest.raises(MarginError, match='current demand'):
        mode_loop(params, 'feedback_decoupling', 'pitch', break_point='demand')


# --------------------------------------------------------------- the model is the controller
@pytest.mark.parametrize('strategy', ['pid', 'geometric', 'feedback_decoupling'])
def test_controller_model_reproduces_the_controller_objects_voltages(params, strategy):
    controller = Controller(params, strategy=strategy)
    lin = controller.linear_model
    x_op = np.asarray(lin.x_op)
    y_op = x_op[[0, 3, 2, 5]]
    rng = np.random.default_rng(3)
    dy = rng.normal(size=(60, 4)) * np.array([2e-6, 2e-6, 2e-3, 2e-3])
    model = controller_model(strategy, default_gains(), params)
    u_model = control.forced_response(model, U=dy.T).outputs.T
    volts = []
    controller.update(0, 0.0, y_op[:2], y_op[2:], [True] * 4)      # start at equilibrium
    for k in range(dy.shape[0]):
        y = y_op + dy[k]
        volts.append(controller.update(k + 1, (k + 1) * 5e-4, y[:2], y[2:],
                                       [True] * 4).voltage - lin.u_op)
    u_real = np.array(volts)
    scale = np.max(np.abs(u_real))
    assert scale > 1e-3
    assert np.max(np.abs(u_real - u_model)) < 1e-6 * scale


# --------------------------------------------------------------- the oscillation of the pid
def test_pid_pitch_instability_frequency_is_the_simulated_small_amplitude_oscillation(
        params, table):
    row = table[('pid', 'pitch', 'demand')]
    sensor = SensorParams(pixel_size=0.0, position_noise_std=0.0, current_noise_std=0.0,
                          current_adc_bits=0)
    run = simulate(params, strategy='pid', duration=0.4, pitch0_deg=2e-5,
                   sensor_params=sensor)
    keep = run.t >= 0.1
    assert np.max(np.abs(run.pitch)) < math.radians(0.01)         # stays linear
    assert not np.any(run.voltage_saturated)
    f = _spectral_peak(run.t[keep], run.pitch[keep])
    assert f == pytest.approx(row.dominant_frequency, rel=0.10)
    growth = np.log(np.abs(run.pitch[keep][-200:]).max() / np.abs(run.pitch[keep][:200]).max())
    assert growth / (run.t[keep][-100] - run.t[keep][100]) == pytest.approx(
        row.growth_rate, rel=0.3)


def test_saturated_pid_limit_cycle_frequency_is_the_describing_function_phase_balance(
        params, table):
    run = simulate(params, strategy='pid', duration=2.5, pitch0_deg=0.57)
    keep = run.t >= 1.5
    f_lc = _spectral_peak(run.t[keep], run.pitch[keep])
    linear = table[('pid', 'pitch', 'demand')].dominant_frequency
    assert f_lc < 0.7 * linear                      # the limit cycle is far below 74 Hz
    assert np.mean(run.voltage_saturated[keep]) > 0.5
    t = run.t[keep]
    i_diff = 0.5 * (run.truth[keep, 4] - run.truth[keep, 5])
    amplitude = 2 * abs(np.mean((i_diff - i_diff.mean()) * np.exp(-2j * math.pi * f_lc * t)))
    predicted = pid_saturated_oscillation(params, amplitude)
    assert predicted.frequency == pytest.approx(f_lc, rel=0.10)
    assert predicted.small_signal_frequency == pytest.approx(
        table[('pid', 'pitch', 'demand')].phase_crossover / (2 * math.pi), rel=0.02)


@pytest.mark.parametrize('strategy,mode', [('feedback_decoupling', 'pitch'),
                                           ('feedback_decoupling', 'heave'),
                                           ('geometric', 'pitch')])
def test_running_controller_measures_the_tabled_crossover_by_injection_at_the_voltage(
        params, table, strategy, mode):
    # the real Controller on the ZOH plant with one period of sensor latency; a sinusoid at
    # the table's gain crossover added to the plant input in the mode's direction; the loop
    # gain is minus the controller's returned component over the plant-input component
    row = table[(strategy, mode, 'voltage')]
    dt = params.timing.control_period
    lin = analytic_linear_model(params)
    plant = control.c2d(control.ss(lin.A, lin.B, np.eye(6), 0), dt, 'zoh')
    direction = np.array([1.0, 1.0]) if mode == 'heave' else np.array([1.0, -1.0])
    controller = Controller(params, strategy=strategy)
    y_op = np.asarray(lin.x_op)[[0, 3, 2, 5]]
    u_op = np.asarray(lin.u_op)
    n, omega = 6000, row.gain_crossover
    x = np.zeros(6)
    x_seen = np.zeros(6)                                     # the plant one period ago
    returned, applied = np.zeros(n), np.zeros(n)
    for k in range(n):
        y = y_op + x_seen[[0, 3, 2, 5]]
        u = controller.update(k, k * dt, y[:2], y[2:], [True] * 4).voltage - u_op
        u_plant = u + 1e-3 * math.sin(omega * k * dt) * direction
        returned[k], applied[k] = 0.5 * direction @ u, 0.5 * direction @ u_plant
        x_seen = x
        x = plant.A @ x + plant.B @ u_plant
    keep = slice(n // 2, n)
    phasor = np.exp(-1j * omega * dt * np.arange(n))[keep]
    loop = -np.sum(returned[keep] * phasor) / np.sum(applied[keep] * phasor)
    assert abs(loop) == pytest.approx(1.0, rel=0.01)
    phase_margin = (np.degrees(np.angle(loop)) % 360.0) - 180.0
    assert phase_margin == pytest.approx(row.phase_margin, rel=0.01)


def _reference_current_loop(demand, bias, latency, limits, pi, coil, dt):
    # the loop written plainly, a list for the late measurement, Python's min/max
    lo, hi, v_max, i_max = limits
    kp, ki, integral = pi
    ad, bd = coil
    i, history, out_current = bias, [bias] * (latency + 1), []
    for demanded in demand:
        history.append(i)
        measured = history[-1 - latency]
        history.pop(0)
        error = bias + min(max(demanded, lo), hi) - measured
        u = kp * error + integral
        out = min(max(u, -v_max), v_max)
        step = dt * ki * error
        if out != u and ((u > v_max and step > 0.0) or (u < -v_max and step < 0.0)):
            step = 0.0
        integral += step
        out_current.append(i)
        i = min(max(ad * i + bd * out, -i_max), i_max)
    return np.array(out_current)


@pytest.mark.parametrize('latency', [0, 1, 3])
def test_current_loop_kernel_gives_the_bits_of_the_plain_loop_through_every_limit(latency):
    # a demand that drives the loop through the demand clip, the voltage limit with the
    # integration stopped, and the current clamp, both ways
    from msbs_core import jit
    from msbs_core.control.margins import current_loop_response
    dt = 0.5e-3
    t = np.arange(4000) * dt
    demand = 9.0 * np.sin(2 * math.pi * 30.0 * t) + 0.3 * np.sin(2 * math.pi * 170.0 * t)
    args = (1.7, latency, (-6.0, 4.0, 20.0, 5.0), (2.0, 200.0, 3.1), (math.exp(-0.05), 0.04),
            dt)
    expected = _reference_current_loop(demand, *args)
    assert np.count_nonzero(np.abs(expected) == 5.0) > 0 and len(set(expected)) > 1000
    for function in (current_loop_response, jit.python_source(current_loop_response)):
        assert np.array_equal(function(demand, *args), expected)

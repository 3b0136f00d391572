"""
The paper's oscillations: documented parameter variants (docs/parameters.md, "Variants"), Fig. 8.

Offline (msbs_core.simulate with the scenario's own parameter file, sensor and gains, no ROS):
the voltage-output per-end PID on the 200 Hz variant's linear model oscillates anti-phase at
200 +- 20 Hz; the default per-end PID on the 60 V variant's nonlinear model limit-cycles
anti-phase near the experiment's 66.7 Hz; feedback decoupling with a 16x over-estimated coil
inductance oscillates sustained, low-amplitude and asymmetric (Fig. 8). Frequency and phase are
measured with the analysis' own spectrum functions, the ones that read the bags.
"""

import math

from msbs_analysis.spectrum import antiphase_index, dominant_vibration, phase_difference
from msbs_bringup.scenario import load_scenarios, resolve_params_file
from msbs_core.control.controller import EstimatorSettings
from msbs_core.control.gains import default_gains
from msbs_core.params import load_params
from msbs_core.sensor import SensorParams
from msbs_core.simulation import simulate
import numpy as np
import pytest

SCENARIOS = load_scenarios()


def _offline(name, duration):
    """Run scenario ``name``'s first segment offline with its parameters, sensor and gains."""
    scenario = SCENARIOS[name]
    params = load_params(resolve_params_file(scenario.params_file))
    controller = dict(scenario.controller)
    gains = default_gains().with_strategy_gains(
        'pid', {k.split('.', 1)[1]: v for k, v in controller.items() if k.startswith('pid.')})
    estimator = EstimatorSettings(
        latency_steps=int(controller.get('estimator.latency_steps', 1)))
    sensor = SensorParams(**{k: v for k, v in scenario.sensor.items()
                             if k in ('sample_period', 'latency_samples', 'current_range')})
    plant = scenario.plant
    return params, simulate(params, strategy=scenario.segments[0].strategy, duration=duration,
                            variant=plant.get('variant', 'nonlinear'),
                            pitch0_deg=plant.get('initial_pitch_deg', 0.0), gains=gains,
                            sensor_params=sensor, estimator=estimator, seed=scenario.seed)


def test_the_200_hz_variant_runs_the_voltage_output_pid_without_any_limit_in_effect():
    params = load_params(resolve_params_file(SCENARIOS['s9_paper_linear_200hz'].params_file))
    assert params.coils.inductance_front / params.coils.resistance_front < 0.25e-3
    assert SCENARIOS['s9_paper_linear_200hz'].controller['pid.output'] == 'voltage'
    assert default_gains().pid.output == 'current'           # the default is unchanged


def test_the_voltage_output_pid_on_the_200_hz_variant_oscillates_anti_phase_at_200_hz():
    params, run = _offline('s9_paper_linear_200hz', 0.6)
    tail = run.t >= 0.3
    front, rear = run.z_true[tail].T
    freq, phase = phase_difference(run.t[tail], front, rear)
    assert 180.0 <= freq <= 220.0
    assert phase >= 165.0                                     # anti-phase: the pitch mode
    assert antiphase_index(front, rear) > 0.99
    # not decaying: the last 0.1 s swings at least as much as 0.3-0.4 s
    assert np.ptp(run.z_true[run.t >= 0.5, 0]) >= np.ptp(run.z_true[tail & (run.t < 0.4), 0])
    # no limit acts: the oscillation is linear (no saturation, no stop contact)
    assert not run.voltage_saturated.any() and not run.contact.any()
    assert np.max(np.abs(run.voltage)) < params.coils.v_max


def test_two_mm_at_200_hz_needs_about_320_g_and_800_n_per_end():
    # the computation quoted in docs/parameters.md, from the default model's constants
    params = load_params()
    omega = 2 * math.pi * 200.0
    acceleration = omega ** 2 * 2e-3                          # end acceleration amplitude
    assert acceleration / 9.80665 == pytest.approx(322, abs=2)
    half = 0.5 * params.model.magnet_length
    moment = params.model.pitch_inertia * acceleration / half  # anti-phase = pure pitch
    force = moment / (2 * half)                               # +F front, -F rear
    assert force == pytest.approx(800, rel=0.01)
    assert force / (0.5 * params.model.mass * params.gravity) == pytest.approx(136, abs=1)


def test_the_60_v_variant_limit_cycles_anti_phase_near_the_experiments_66_7_hz():
    _, run = _offline('s10_experiment_60v_pid', 2.0)
    tail = run.t >= 1.0
    front, rear = run.z_true[tail].T
    freq, phase = phase_difference(run.t[tail], front, rear)
    assert abs(freq - 66.7) <= 0.15 * 66.7                   # 72 Hz measured
    assert phase >= 165.0
    assert np.ptp(front) > 1e-4 and not run.contact[tail].any()


def _decoupling_run(inductance_factor):
    params = load_params()
    return simulate(params, strategy='feedback_decoupling', duration=3.0, pitch0_deg=0.57,
                    controller_params=params.mismatched(inductance=inductance_factor), seed=1)


def test_an_over_estimated_coil_inductance_gives_fig_8s_sustained_asymmetric_oscillation():
    segment = SCENARIOS['s3b_feedback_decoupling_sustained_oscillation'].segments[1]
    factor = segment.controller['model_mismatch.inductance']
    run = _decoupling_run(factor)
    late, mid = run.t >= 2.5, (run.t >= 1.5) & (run.t < 2.0)
    tail = run.t >= 2.0
    for end in (0, 1):
        z = run.z_true[:, end]
        line = dominant_vibration(run.t[tail], z[tail], threshold=1e-6, f_min=50.0)
        assert line.amplitude > 5e-6                          # a coherent line, microns
        assert 120.0 < line.frequency < 190.0
        assert np.ptp(z[late]) >= 0.6 * np.ptp(z[mid])        # sustained
        assert np.ptp(z[late]) < 2e-4                         # low amplitude: well below 1 mm
    # asymmetric: the ends sit apart by more than one effective pixel (14 um)
    mean_front, mean_rear = run.z_true[tail].mean(axis=0)
    assert abs(mean_front - mean_rear) > 14e-6
    # bounded by the amplifier, not by the stops
    assert run.voltage_saturated[tail].mean() > 0.3 and not run.contact.any()


@pytest.mark.parametrize('factor', [1.0, 8.0])
def test_feedback_decoupling_settles_without_a_line_at_smaller_inductance_errors(factor):
    run = _decoupling_run(factor)
    tail = run.t >= 2.0
    for end in (0, 1):
        line = dominant_vibration(run.t[tail], run.z_true[tail, end], threshold=1e-5,
                                  f_min=50.0)
        assert line.amplitude < 1e-6
    assert not run.voltage_saturated[tail].any()

"""Each strategy closed around the plant with the sensor model, from the paper's 0.57 deg."""

import math

import numpy as np
import pytest

from msbs_core.control.controller import EstimatorSettings
from msbs_core.params import load_params
from msbs_core.simulation import response_metrics, simulate

PARAMS = load_params()
PITCH0 = 0.57


def _phase_deg(t, a, b):
    """Return the phase of a relative to b at a's dominant frequency [deg] and it [Hz]."""
    fa = np.fft.rfft(a - a.mean())
    fb = np.fft.rfft(b - b.mean())
    k = int(np.argmax(np.abs(fa[1:]))) + 1
    freq = np.fft.rfftfreq(len(a), t[1] - t[0])[k]
    return math.degrees(np.angle(fa[k] / fb[k])), freq


@pytest.fixture(scope='module')
def geometric():
    return simulate(PARAMS, strategy='geometric', duration=1.5, pitch0_deg=PITCH0, seed=1)


def test_geometric_converges_from_0_57_deg_to_within_0_01_deg_without_oscillation(geometric):
    pitch = np.degrees(geometric.pitch)
    m = response_metrics(geometric.t, pitch, initial=PITCH0, band_fraction=0.01 / PITCH0)
    assert m.settling_time < 0.5
    assert m.overshoot_percent < 2.0
    assert m.residual_max_error < 0.01
    assert not geometric.voltage_saturated[geometric.t > 0.05].any()
    # no oscillation: after the pitch has come within 10 % it never swings back beyond 2 %
    k = int(np.argmax(np.abs(pitch) < 0.1 * PITCH0))
    assert np.max(np.abs(pitch[k:])) < 0.1 * PITCH0 + 1e-9
    assert np.max(-pitch) < 0.02 * PITCH0


def test_geometric_returns_the_pitch_alone_with_the_ends_moving_as_mirror_images(geometric):
    # from a pure pitch offset the decoupled law moves only the pitch mode: the ends come
    # back in anti-phase about a centre of mass that stays put (no heave excited)
    zf, zr = geometric.z_true.T
    zc = geometric.truth[:, 0]
    offset = abs(zf[0] - zr[0]) / 2                                   # 2 mm at 0.57 deg
    assert np.max(np.abs(zc)) < 0.05 * offset
    transient = geometric.t < 0.3
    step_f, step_r = np.diff(zf[transient]), np.diff(zr[transient])
    assert np.corrcoef(step_f, step_r)[0, 1] < -0.99                   # opposite directions
    assert np.max(np.abs(zf[transient] + zr[transient])) < 0.05 * offset
    assert np.all(np.abs(zf[-200:]) < 5e-5) and np.all(np.abs(zr[-200:]) < 5e-5)


def test_pid_per_end_falls_into_a_sustained_anti_phase_oscillation():
    run = simulate(PARAMS, strategy='pid', duration=2.0, pitch0_deg=PITCH0, seed=1)
    zf, zr = run.z_true.T
    last = run.t >= 1.5
    before = (run.t >= 1.0) & (run.t < 1.5)
    phase, freq = _phase_deg(run.t[last], zf[last], zr[last])
    assert abs(abs(phase) - 180.0) < 20.0
    assert np.ptp(zf[last]) >= 0.5 * np.ptp(zf[before])
    assert np.ptp(zf[last]) > 1e-3                  # millimetres, not sensor noise
    assert 10.0 < freq < 200.0
    assert run.voltage_saturated[last].mean() > 0.3  # bounded by the voltage limit


def test_feedback_decoupling_on_the_linear_model_has_no_steady_state_error_nor_anti_phase():
    run = simulate(PARAMS, strategy='feedback_decoupling', variant='linear', duration=2.0,
                   pitch0_deg=PITCH0, seed=1)
    tail = run.t >= 1.5
    z = run.z_true[tail]
    assert np.all(np.abs(z.mean(axis=0)) < 14e-6)            # sensor resolution 14 um
    assert np.ptp(z[:, 0]) < 5e-5 and np.ptp(z[:, 1]) < 5e-5
    assert not run.voltage_saturated.any()


def test_mismatched_feedback_decoupling_with_the_papers_filter_is_measurably_worse():
    kwargs = dict(strategy='feedback_decoupling', variant='linear', duration=2.0,
                  pitch0_deg=PITCH0, seed=1)
    # the paper's filter (no load states): the law relies on the model alone
    kwargs['estimator'] = EstimatorSettings(load_std=0.0)
    nominal = simulate(PARAMS, **kwargs)
    wrong = PARAMS.mismatched(mass=1.15, inertia=0.85, stiffness=1.3, current_gain=0.9,
                              resistance=1.2, inductance=0.8)
    mismatched = simulate(PARAMS, controller_params=wrong, **kwargs)
    tail = nominal.t >= 1.5

    def rms(run):
        return float(np.sqrt(np.mean(run.z_true[tail] ** 2)))

    def overshoot(run):
        return response_metrics(run.t, np.degrees(run.pitch), initial=PITCH0).overshoot_percent

    assert rms(mismatched) > 5.0 * rms(nominal)
    assert overshoot(mismatched) > overshoot(nominal) + 3.0
    # the load states take the constant part of the mismatch: the tail error shrinks
    kwargs['estimator'] = EstimatorSettings()
    with_load = simulate(PARAMS, controller_params=wrong, **kwargs)
    assert rms(with_load) < 0.5 * rms(mismatched)

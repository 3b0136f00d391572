"""Unit tests of the PID, current loop, gains and geometric transform (no plant)."""

import math

import numpy as np
import pytest

from msbs_core.control.current_loop import CurrentLoop
from msbs_core.control.gains import (
    ControllerGains, CurrentLoopGains, DecouplingGains, default_gains, GainError,
    GeometricGains, PidGains)
from msbs_core.control.geometric import feature_matrix, geometric_features, \
    GeometricController
from msbs_core.control.pid import Pid
from msbs_core.params import load_params

DT = 5e-4


def _pid(**kw):
    gains = PidGains(**{**dict(kp=2.0, ki=10.0, kd=0.5, n=100.0), **kw})
    return Pid([gains], dt=DT, output_min=[-5.0], output_max=[5.0])


def test_pid_integrates_the_error_with_forward_euler():
    pid = _pid(kd=0.0)
    outs = [pid.update([0.1], [0.0]).output[0] for _ in range(11)]
    assert outs[0] == pytest.approx(2.0 * 0.1)
    assert outs[10] == pytest.approx(0.2 + 10 * DT * 10.0 * 0.1)


def test_pid_derivative_acts_on_measurement_and_settles_to_minus_kd_rate():
    pid = _pid(kp=0.0, ki=0.0, kd=0.5, n=100.0)
    slope = 0.2
    out = None
    for k in range(4000):
        out = pid.update([0.0], [slope * k * DT]).output[0]
    assert out == pytest.approx(-0.5 * slope, rel=1e-3)
    first = _pid(kp=0.0, ki=0.0).update([1.0], [0.0]).output[0]
    assert first == 0.0, 'a setpoint step must not kick the derivative'


@pytest.mark.parametrize('strategy', ['back_calculation', 'conditional_integration'])
def test_anti_windup_keeps_the_integrator_bounded_in_saturation(strategy):
    wound = _pid(anti_windup='none', kd=0.0)
    guarded = _pid(anti_windup=strategy, kd=0.0)
    for _ in range(20000):
        wound.update([10.0], [0.0])
        out = guarded.update([10.0], [0.0])
    assert out.saturated[0]
    assert wound.integral[0] > 900.0
    assert guarded.integral[0] < 5.0


def test_pid_initialise_makes_the_next_output_equal_the_target():
    pid = _pid()
    pid.update([0.3], [0.1])
    pid.initialise(output=[1.234], error=[0.05], measurement=[0.02], rate=[0.3])
    assert pid.update([0.05], [0.02]).output[0] == pytest.approx(1.234, abs=1e-12)


@pytest.mark.parametrize('bad', [dict(kp=-1.0), dict(ki=math.nan), dict(kd=math.inf),
                                 dict(n=0.0), dict(anti_windup='clamp'), dict(kp='1')])
def test_invalid_pid_gains_are_rejected(bad):
    with pytest.raises(GainError):
        PidGains(**{**dict(kp=1.0, ki=1.0, kd=0.1, n=100.0), **bad})


def test_decoupling_gains_must_stabilise_the_triple_integrator():
    with pytest.raises(GainError, match='stabilise'):
        DecouplingGains(ki=1e9, kp=1.0, kd=1.0, kdd=1.0)
    gains = DecouplingGains.from_poles(60.0, 2.0)
    roots = np.roots([1.0, gains.kdd, gains.kd, gains.kp, gains.ki])
    assert np.allclose(np.sort(roots.real), [-60.0, -60.0, -60.0, -2.0], atol=0.05)


def test_unknown_gain_names_are_rejected_with_the_valid_ones():
    with pytest.raises(GainError, match='kp'):
        default_gains().with_strategy_gains('pid', {'kq': 1.0})
    with pytest.raises(GainError):
        default_gains().with_strategy_gains('bogus', {})
    assert isinstance(default_gains(), ControllerGains)


def test_current_loop_tracks_a_demand_with_its_bandwidth_on_an_ideal_coil():
    inductance, resistance = 0.0115, 0.23
    loop = CurrentLoop(CurrentLoopGains(bandwidth=80.0), dt=DT, inductance=[inductance] * 2,
                       resistance=[resistance] * 2, v_max=20.0)
    current = np.zeros(2)
    delayed = np.zeros(2)
    trace = []
    for _ in range(400):
        u = loop.update([1.0, -0.5], delayed).voltage
        delayed = current.copy()                    # one-sample current-sensor latency
        current = current + DT * (u - resistance * current) / inductance
        trace.append(current.copy())
    trace = np.array(trace)
    assert np.allclose(trace[-1], [1.0, -0.5], atol=1e-3)
    assert np.max(trace[:, 0]) < 1.02, 'the current loop must not ring (double pole, wT = 1/4)'
    # with the latency the discrete loop z^2 - z + w T has a double pole at z = 1/2
    steps_to_63 = int(np.argmax(trace[:, 0] > 0.632))
    assert 1 <= steps_to_63 <= 4


def test_geometric_features_use_the_arcsin_inverse_of_eq_13_not_a_small_angle_form():
    length = 0.4
    zc, theta = geometric_features(0.003, -0.001, length)
    assert zc == pytest.approx(0.001, rel=1e-15)
    # arcsin(0.01) by its series 0.01 + 0.01^3/6 + 3 0.01^5/40 (hand-worked, not math.asin)
    assert theta == pytest.approx(0.01 + 1e-6 / 6 + 3e-10 / 40, rel=1e-13)
    f1 = feature_matrix(length)
    assert np.allclose(f1 @ [0.003, -0.001], [0.001, 0.004 / length])


def test_geometric_pitch_recovers_the_pitch_of_ends_placed_by_eq_13():
    # ends placed by the exact kinematics of Eq. 13, z_e1,5 = z_c +- (L/2) sin(theta): the
    # feature is the exact inverse, where the paper's arctan (Eq. 33) would read
    # atan(sin(theta)) = theta - theta^3/2 + O(theta^5) (docs/control.md, section 4)
    length, z_c = 0.4, 0.001
    for degrees in (0.57, 3.0, 20.0):
        exact = math.radians(degrees)
        z_front = z_c + 0.5 * length * math.sin(exact)
        z_rear = z_c - 0.5 * length * math.sin(exact)
        zc, theta = geometric_features(z_front, z_rear, length)
        assert zc == pytest.approx(z_c, rel=1e-12)
        assert theta == pytest.approx(exact, rel=1e-12)
        assert exact - math.atan((z_front - z_rear) / length) == pytest.approx(
            0.5 * exact ** 3, rel=0.1)


def test_geometric_step_reports_the_features_and_errors_of_eq_30_to_33():
    # the features and Eq. 37 errors of one step, against z_c = mean and the arcsin pitch
    # written out here; the array form of geometric_features gives the same values
    length = 0.4
    geo = GeometricController(default_gains().geometric, magnet_length=length, dt=DT,
                              deviation_min=[-5.0, -5.0], deviation_max=[5.0, 5.0])
    z, reference = [0.003, -0.001], [0.0005, 0.0025]
    out = geo.update(z, reference)
    theta = math.asin((z[0] - z[1]) / length)
    theta_ref = math.asin((reference[0] - reference[1]) / length)
    assert out.features.tolist() == pytest.approx([0.001, theta], rel=1e-15)
    assert out.error.tolist() == pytest.approx([0.001 - 0.0015, theta - theta_ref],
                                               rel=1e-13, abs=1e-18)
    both = geometric_features(np.array([z[0], reference[0]]), np.array([z[1], reference[1]]),
                              length)
    assert both[:, 0].tolist() == out.features.tolist()
    assert (both[:, 0] - both[:, 1]).tolist() == out.error.tolist()


def test_geometric_allocation_is_differential():
    alloc = GeometricController.allocate([1.0, 0.25])
    assert np.allclose(alloc, [1.25, 0.75])
    assert np.allclose(GeometricController.deallocate(alloc), [1.0, 0.25])


def test_default_geometric_gains_are_the_design_for_the_stated_poles():
    from msbs_core.control.design import closed_loop_poles, design_geometric, mode_plant
    from msbs_core.control.gains import GEOMETRIC_DESIGN
    params = load_params()
    bandwidth = default_gains().current_loop.bandwidth
    designed = design_geometric(params, current_bandwidth=bandwidth, **GEOMETRIC_DESIGN)
    geo = default_gains().geometric
    assert isinstance(geo, GeometricGains)
    for name in ('kp_z', 'ki_z', 'kd_z', 'b_z', 'kp_theta', 'ki_theta', 'kd_theta', 'b_theta'):
        assert getattr(geo, name) == pytest.approx(getattr(designed, name), rel=5e-4), name
    # independent check: eigenvalues of the closed discrete loop of each mode contain the
    # stated poles (pair 120 rad/s, damping 0.9; the integral pole), the rest inside
    w, zeta = GEOMETRIC_DESIGN['bandwidth'], GEOMETRIC_DESIGN['damping']
    wanted = np.exp(np.array([complex(-zeta * w, w * math.sqrt(1 - zeta ** 2)),
                              -GEOMETRIC_DESIGN['integral_pole']]) * params.timing.control_period)
    half = 0.5 * params.model.magnet_length
    for mode, (kp, ki, kd), scale in (
            ('heave', (geo.kp_z, geo.ki_z, geo.kd_z), 1.0),
            ('pitch', (geo.kp_theta, geo.ki_theta, geo.kd_theta), half)):
        eig = closed_loop_poles(mode_plant(params, mode, bandwidth), kp / scale, ki / scale,
                                kd / scale, geo.n_z)
        assert np.all(np.abs(eig) < 1.0)
        for z in wanted:
            assert np.min(np.abs(eig - z)) < 2e-3 * abs(z), (mode, z)

"""The balance estimate recovers known aerodynamic loads from synthetic currents and ends."""

import numpy as np
import pytest

from msbs_analysis.balance import BalanceError, estimate_loads, load_errors, savgol_filter

DT = 0.0005
M, J, L, G, K = 1.2, 0.02025, 0.4, 9.80665, 2.0


def linear_force(z_front, z_rear, i_front, i_rear):
    return K * np.asarray(i_front), K * np.asarray(i_rear)


def test_savgol_second_derivative_of_a_cubic_is_exact():
    t = np.arange(200) * DT
    y = 3 * t ** 3 - 2 * t ** 2 + t
    acc = savgol_filter(y, dt=DT, window=21, polyorder=3, deriv=2)
    inner = slice(10, -10)
    np.testing.assert_allclose(acc[inner], 18 * t[inner] - 4, rtol=1e-7, atol=1e-6)
    assert np.isnan(acc[:10]).all() and np.isnan(acc[-10:]).all()


def _manoeuvre(t, z_o, theta, z_acc, th_acc, lift, moment):
    f_sum = M * z_acc + M * G - lift
    f_diff = (J * th_acc - moment) / (0.5 * L * np.cos(theta))
    i_f, i_r = 0.5 * (f_sum + f_diff) / K, 0.5 * (f_sum - f_diff) / K
    z_f = z_o + 0.5 * L * np.sin(theta)
    z_r = z_o - 0.5 * L * np.sin(theta)
    return estimate_loads(t, z_f, z_r, i_f, i_r, mass=M, inertia=J, magnet_length=L,
                          force_fn=linear_force, gravity=G, window=0.05)


def test_estimator_is_exact_for_polynomial_motion_and_loads():
    t = np.arange(2000) * DT
    z_o = 1e-3 * t ** 3 - 2e-3 * t
    z_acc = 6e-3 * t
    theta = 2e-3 * t ** 2
    th_acc = np.full_like(t, 4e-3)
    lift = 0.2 + 0.1 * t - 0.05 * t ** 3
    moment = -0.01 + 0.02 * t ** 2
    est = _manoeuvre(t, z_o, theta, z_acc, th_acc, lift, moment)
    err = load_errors(est, lift, moment)
    assert err.samples == t.size - 100
    assert err.lift_max_abs < 1e-6
    # theta = arcsin(...) of the exact ends is polynomial to O(theta^3) ~ 1e-8 rad
    assert err.moment_max_abs < 1e-5


def test_estimator_tracks_quasi_static_load_steps_of_a_moving_model():
    t = np.arange(int(4.0 / DT)) * DT
    z_o = 1e-3 * np.sin(2 * np.pi * 0.5 * t)
    theta = 5e-3 * np.sin(2 * np.pi * 0.5 * t)
    z_acc = -(2 * np.pi * 0.5) ** 2 * z_o
    th_acc = -(2 * np.pi * 0.5) ** 2 * theta
    lift = 0.5 + 0.3 * np.tanh((t - 2.0) / 0.3)
    moment = -0.02 + 0.01 * np.tanh((t - 2.4) / 0.3)
    err = load_errors(_manoeuvre(t, z_o, theta, z_acc, th_acc, lift, moment), lift, moment)
    assert err.lift_max_abs < 1e-3 * 0.3
    assert err.moment_max_abs < 1e-3 * 0.01


def test_a_wrong_mass_shows_up_as_a_lift_bias_of_delta_m_times_g():
    t = np.arange(2000) * DT
    zeros = np.zeros_like(t)
    current = np.full_like(t, M * G / (2 * K))
    est = estimate_loads(t, zeros, zeros, current, current, mass=1.1 * M, inertia=J,
                         magnet_length=L, force_fn=linear_force, gravity=G)
    err = load_errors(est, zeros, zeros)
    assert err.lift_mean == pytest.approx(0.1 * M * G, rel=1e-9)


def test_nonuniform_sampling_and_bad_constants_are_rejected():
    t = np.array([0.0, 0.001, 0.003, 0.004])
    z = np.zeros(4)
    with pytest.raises(BalanceError):
        estimate_loads(t, z, z, z, z, mass=M, inertia=J, magnet_length=L,
                       force_fn=linear_force)
    with pytest.raises(BalanceError):
        estimate_loads(np.arange(4) * DT, z, z, z, z, mass=-1, inertia=J, magnet_length=L,
                       force_fn=linear_force)

"""The balance estimate recovers known aerodynamic loads from synthetic currents and ends."""

import numpy as np
import pytest

from msbs_analysis.balance import (BalanceError, DEFAULT_CUTOFF, EDGE_PERIODS, estimate_loads,
                                   load_errors, load_filter)

DT = 0.0005
M, J, L, G, K = 1.2, 0.02025, 0.4, 9.80665, 2.0


def linear_force(z_front, z_rear, i_front, i_rear):
    return K * np.asarray(i_front), K * np.asarray(i_rear)


def _manoeuvre(t, z_o, theta, z_acc, th_acc, lift, moment):
    f_sum = M * z_acc + M * G - lift
    f_diff = (J * th_acc - moment) / (0.5 * L * np.cos(theta))
    i_f, i_r = 0.5 * (f_sum + f_diff) / K, 0.5 * (f_sum - f_diff) / K
    z_f = z_o + 0.5 * L * np.sin(theta)
    z_r = z_o - 0.5 * L * np.sin(theta)
    return estimate_loads(t, z_f, z_r, i_f, i_r, mass=M, inertia=J, magnet_length=L,
                          force_fn=linear_force, gravity=G)


def test_estimator_is_exact_for_polynomial_motion_and_loads():
    # a Butterworth |H|^2 is flat to order 2 * FILTER_ORDER at 0 Hz: cubics pass unchanged
    t = np.arange(2000) * DT
    z_o = 1e-3 * t ** 3 - 2e-3 * t
    z_acc = 6e-3 * t
    theta = 2e-3 * t ** 2
    th_acc = np.full_like(t, 4e-3)
    lift = 0.2 + 0.1 * t - 0.05 * t ** 3
    moment = -0.01 + 0.02 * t ** 2
    est = _manoeuvre(t, z_o, theta, z_acc, th_acc, lift, moment)
    err = load_errors(est, lift, moment)
    edge = int(np.ceil(EDGE_PERIODS / (DEFAULT_CUTOFF * DT)))   # the filter transient
    assert err.samples == t.size - 2 * (edge + 1)       # + the second difference's ends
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


def test_a_35_hz_limit_cycle_is_filtered_out_of_a_load_step():
    # the pid limit cycle of the suspension: anti-phase ends +-1.2 mm at 35 Hz with a 3rd
    # harmonic, the coil forces that drive it, and a lift step of 0.4 N (wind on) at 1 s. The
    # currents are read one sample after the positions, so the inertial and the magnetic terms
    # of the oscillation no longer cancel exactly (a residual of 35 Hz * dt = 2 % of them).
    t = np.arange(int(2.0 / DT)) * DT
    w = 2 * np.pi * 35.0
    theta = 6e-3 * (np.sin(w * t) + 0.2 * np.sin(3 * w * t))
    th_acc = -6e-3 * w ** 2 * (np.sin(w * t) + 1.8 * np.sin(3 * w * t))
    z_o = 2e-4 * np.sin(w * t + 0.3)                     # heave part of an asymmetric cycle
    z_acc = -w ** 2 * z_o
    lift = 0.4 * (t >= 1.0)
    moment = np.full_like(t, 0.02)
    i_f, i_r = (np.concatenate([[i[0]], i[:-1]])
                for i in _currents(z_acc, theta, th_acc, lift, moment))
    ends = (z_o + 0.5 * L * np.sin(theta), z_o - 0.5 * L * np.sin(theta))

    def loads(**kw):
        est = estimate_loads(t, *ends, i_f, i_r, mass=M, inertia=J, magnet_length=L,
                             force_fn=linear_force, gravity=G, **kw)
        return est, load_errors(est, lift, moment)

    est, err = loads()
    assert est.filter.oscillation == pytest.approx(35.0, abs=0.5)
    assert est.filter.cutoff < 35.0 and est.filter.notch == pytest.approx(35.0, abs=0.5)
    assert err.lift_rms < 0.05 and err.moment_rms < 0.05 * 0.02
    # a fixed 60 Hz low-pass lets the oscillation through
    _, wide = loads(cutoff=60.0)
    assert wide.lift_rms > 5 * err.lift_rms and wide.moment_rms > 5 * err.moment_rms


def test_the_filter_is_chosen_below_the_measured_oscillation_and_default_without_one():
    t = np.arange(4000) * DT
    quiet = load_filter(DT, 1e-6 * np.sin(2 * np.pi * 20 * t), np.zeros_like(t))
    assert quiet.cutoff == DEFAULT_CUTOFF and np.isnan(quiet.notch)
    slow = load_filter(DT, 1e-3 * np.sin(2 * np.pi * 20 * t), -1e-3 * np.sin(2 * np.pi * 20 * t))
    assert slow.oscillation == pytest.approx(20.0, abs=0.3)
    assert slow.cutoff == pytest.approx(20.0 / np.sqrt(2.0), abs=0.3)
    fast = load_filter(DT, 1e-3 * np.sin(2 * np.pi * 200 * t), np.zeros_like(t))
    assert fast.cutoff == DEFAULT_CUTOFF and fast.notch == pytest.approx(200.0, abs=1.0)


def _currents(z_acc, theta, th_acc, lift, moment):
    f_sum = M * z_acc + M * G - lift
    f_diff = (J * th_acc - moment) / (0.5 * L * np.cos(theta))
    return 0.5 * (f_sum + f_diff) / K, 0.5 * (f_sum - f_diff) / K

"""Time-domain metrics reproduce the known answers of synthetic step responses."""

import numpy as np
import pytest

from msbs_analysis.metrics import (
    MetricError,
    step_metrics,
    sustain_ratio,
    tail_mask,
)

DT = 0.0005


def test_first_order_step_settles_at_tau_ln_50_without_overshoot():
    tau = 0.2
    t = np.arange(int(5.0 / DT)) * DT
    y = 0.003 * (1 - np.exp(-t / tau))
    m = step_metrics(t, y, reference=0.003)
    assert m.initial == 0.0
    assert m.final == pytest.approx(0.003, rel=1e-6)
    # the tail mean lies 4e-11 below the asymptote: overshoot is 0 to rounding
    assert m.overshoot == pytest.approx(0.0, abs=1e-6)
    assert m.settling_time == pytest.approx(tau * np.log(50), abs=2 * DT)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-8)
    assert m.peak == pytest.approx(np.max(y))


def test_underdamped_step_overshoot_matches_the_second_order_formula():
    zeta, wn = 0.3, 40.0
    t = np.arange(int(3.0 / DT)) * DT
    wd = wn * np.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2)
                                      * np.sin(wd * t))
    m = step_metrics(t, y)
    expected = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2))
    assert m.overshoot == pytest.approx(expected, rel=1e-3)
    assert m.peak == pytest.approx(1 + expected / 100, rel=1e-4)


def test_downward_step_uses_the_minimum_as_peak():
    zeta, wn = 0.5, 40.0
    t = np.arange(int(3.0 / DT)) * DT
    wd = wn * np.sqrt(1 - zeta ** 2)
    rise = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2)
                                         * np.sin(wd * t))
    y = 0.01 * (1 - rise)
    m = step_metrics(t, y)
    expected = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2))
    assert m.peak == pytest.approx(np.min(y))
    assert m.peak < 0
    assert m.overshoot == pytest.approx(expected, rel=1e-3)


def test_peak_of_an_oscillation_without_net_travel_is_its_largest_excursion():
    t = np.arange(4000) * DT
    y = 0.001 + 0.002 * np.sin(2 * np.pi * 7.3 * t) * np.exp(-t)
    m = step_metrics(t, y)
    assert m.peak == pytest.approx(y[np.argmax(np.abs(y - y[0]))])
    assert abs(m.peak - 0.001) > 0.0015


def test_change_below_min_change_is_no_step_and_has_no_overshoot_or_settling():
    t = np.arange(4000) * DT
    y = 1e-3 * np.sin(2 * np.pi * 200 * t)
    m = step_metrics(t, y, min_change=1e-5)
    assert np.isnan(m.overshoot) and np.isnan(m.settling_time)
    assert abs(m.peak) == pytest.approx(np.max(np.abs(y)), rel=1e-9)


def test_sustained_oscillation_never_settles_and_constant_signal_has_no_band():
    t = np.arange(4000) * DT
    y = 1 - np.exp(-t / 0.05) + 0.1 * np.sin(2 * np.pi * 20 * t)
    assert abs(y[-1] - 1) < 0.02  # ends inside the band, yet keeps leaving it
    assert np.isnan(step_metrics(t, y).settling_time)
    assert np.isnan(step_metrics(t, np.ones_like(t)).settling_time)
    assert np.isnan(step_metrics(t, np.ones_like(t)).overshoot)


def test_steady_state_error_is_the_tail_mean_minus_reference():
    t = np.arange(int(4.0 / DT)) * DT
    y = 0.001 + 0.002 * np.sin(2 * np.pi * 200 * t)
    m = step_metrics(t, y, reference=0.0)
    # the 0.5 s tail holds 1001 samples = 100 periods + 1: bias <= 0.002 / 1001
    assert m.steady_state_error == pytest.approx(0.001, abs=0.002 / 1001)
    assert m.rms_error == pytest.approx(np.sqrt(0.001 ** 2 + 0.002 ** 2 / 2), rel=1e-3)


def test_tail_window_is_the_longer_of_half_a_second_and_ten_percent():
    t = np.arange(int(20.0 / DT) + 1) * DT
    assert t[tail_mask(t)][0] == pytest.approx(18.0)
    short = t[t <= 2.0]
    assert short[tail_mask(short)][0] == pytest.approx(1.5)


def test_sustain_ratio_is_one_for_constant_and_e_inverse_for_unit_time_constant():
    t = np.arange(int(3.0 / DT)) * DT
    sustained = np.sin(2 * np.pi * 100 * t)
    decaying = np.exp(-t) * np.sin(2 * np.pi * 100 * t)
    assert sustain_ratio(t, sustained) == pytest.approx(1.0, abs=0.01)
    assert sustain_ratio(t, decaying) == pytest.approx(np.exp(-1), rel=0.02)
    assert np.isnan(sustain_ratio(t[t < 1.5], sustained[t < 1.5]))


def test_mismatched_or_empty_input_raises_a_metric_error():
    with pytest.raises(MetricError):
        step_metrics(np.arange(3.0), np.arange(4.0))
    with pytest.raises(MetricError):
        step_metrics(np.array([]), np.array([]))

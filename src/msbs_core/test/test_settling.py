"""The one settling-time definition, on hand-computed cases."""

import math

import numpy as np
import pytest

from msbs_core.settling import settling_time

T = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])


def test_time_of_the_sample_after_the_last_one_outside_the_band():
    # |e| > 0.1 at samples 0..2 (the 0.15 at 0.2 s too), inside from 0.3 s on
    error = [1.0, 0.5, 0.15, 0.05, -0.1, 0.0]
    assert settling_time(T, error, 0.1) == 0.3


def test_a_signal_that_leaves_the_band_again_settles_only_after_its_last_exit():
    error = [1.0, 0.05, 0.05, -0.2, 0.05, 0.0]
    assert settling_time(T, error, 0.1) == T[4]


def test_a_sample_on_the_band_edge_counts_as_inside():
    assert settling_time(T, [1.0, 0.1, -0.1, 0.1, 0.0, 0.0], 0.1) == T[1]


def test_a_signal_always_inside_settles_at_once_and_one_outside_at_the_end_never():
    assert settling_time(T, np.zeros(6), 0.1) == 0.0
    assert settling_time(T, [0.0, 0.0, 0.0, 0.0, 0.0, 0.2], 0.1) == math.inf


def test_start_sets_the_time_origin():
    error = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    assert settling_time(T, error, 0.1, start=0.15) == pytest.approx(0.3 - 0.15, abs=1e-15)
    assert settling_time(T + 2.0, error, 0.1) == pytest.approx(0.3, abs=1e-15)


def test_hold_demands_that_long_inside_at_the_end():
    error = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]        # last outside at 0.2 s, end at 0.5 s
    assert settling_time(T, error, 0.1, hold=0.25) == T[3]
    assert settling_time(T, error, 0.1, hold=0.3) == math.inf


def test_nan_counts_as_outside_and_mismatched_arrays_are_refused():
    assert settling_time(T, [0.0, math.nan, 0.0, 0.0, 0.0, 0.0], 0.1) == T[2]
    with pytest.raises(ValueError):
        settling_time(T, [0.0, 0.0], 0.1)

"""Cross-segment comparisons: degradation table and the voltage bump at a live switch."""

import math
from pathlib import Path

from msbs_analysis.comparisons import degradation, switch_bumps
from msbs_analysis.run import Run, Series
import numpy as np
import pytest


def _rows():
    return [
        {'scenario': 's3', 'segment': 0, 'rms_error_front': 2e-4, 'overshoot_front': 7.0,
         'settling_time_front': float('nan')},
        {'scenario': 's3', 'segment': 1, 'rms_error_front': 5e-4, 'overshoot_front': 1.0,
         'settling_time_front': 1.4},
    ]


def test_degradation_flags_a_larger_magnitude_in_the_candidate_segment_as_worse():
    items = {i['metric']: i for i in degradation(
        _rows(), scenario='s3',
        metrics=['rms_error_front', 'overshoot_front', 'settling_time_front'])}
    assert items['rms_error_front']['worse'] is True
    assert items['rms_error_front']['ratio'] == pytest.approx(2.5)
    assert items['overshoot_front']['worse'] is False
    assert items['settling_time_front']['worse'] is None
    assert math.isnan(items['settling_time_front']['ratio'])


def test_degradation_names_a_missing_segment():
    with pytest.raises(KeyError, match='no segment 5'):
        degradation(_rows(), scenario='s3', candidate=5)


def _run(switch_count, voltage_front):
    t = np.arange(len(switch_count)) * 0.5e-3
    strategy = np.array(['pid' if c == 0 else 'geometric' for c in switch_count], dtype=object)
    status = Series(t, {'switch_count': np.asarray(switch_count), 'strategy': strategy})
    command = Series(t, {'voltage_front': np.asarray(voltage_front, dtype=float),
                         'voltage_rear': np.zeros(len(t))})
    return Run(path=Path('synthetic'), metadata={}, truth=None, plant_measurement=None,
               measurement=None, command=command, status=status, clock=t, switches=())


def test_switch_bump_is_the_voltage_step_at_the_first_command_of_the_new_strategy():
    counts = [0] * 300 + [1] * 100
    volts = [1.0 + 0.01 * (k % 2) for k in range(300)] + [3.0] * 100
    (bump,) = switch_bumps(_run(counts, volts), v_max=20.0)
    assert (bump.from_strategy, bump.to_strategy) == ('pid', 'geometric')
    assert bump.t == pytest.approx(300 * 0.5e-3)
    assert bump.jump_front == pytest.approx(3.0 - 1.01)
    assert bump.typical_front == pytest.approx(0.01)
    assert bump.largest_front == pytest.approx(0.01)
    assert bump.jump_rear == 0.0
    assert bump.jump_percent_of_v_max == pytest.approx(100 * 1.99 / 20.0)


def test_a_restart_without_a_switch_count_increase_is_no_live_switch():
    assert switch_bumps(_run([0] * 200, [1.0] * 200), v_max=20.0) == []

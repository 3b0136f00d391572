"""
Comparisons across segments of one run: degradation under model mismatch, switch bumps.

ROS-free; works on the metric rows of :func:`msbs_analysis.evaluate.run_metrics` and on loaded
runs.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Mapping, Optional, Sequence

import numpy as np

from .run import Run

__all__ = ['DEGRADATION_METRICS', 'SwitchBump', 'degradation', 'switch_bumps']

#: Metrics compared between an exact-model and a mismatched-model segment (larger |value| =
#: worse for each of them).
DEGRADATION_METRICS = (
    'rms_error_front', 'rms_error_rear', 'steady_state_error_front', 'steady_state_error_rear',
    'pitch_tail_max_abs_deg', 'overshoot_front', 'overshoot_rear', 'settling_time_front',
    'settling_time_rear', 'vibration_amplitude_front', 'vibration_amplitude_rear')


def degradation(rows: Sequence[Mapping], *, scenario: str, reference: int = 0,
                candidate: int = 1,
                metrics: Sequence[str] = DEGRADATION_METRICS) -> List[Dict[str, object]]:
    """
    Compare two segments of one scenario metric by metric.

    Parameters
    ----------
    rows : sequence of mapping
        Metric rows (``run_metrics``).
    scenario : str
        Scenario (or run) name.
    reference, candidate : int
        Segment indices: the baseline (e.g. exact model) and the one examined (mismatched).
    metrics : sequence of str
        Metric keys to compare.

    Returns
    -------
    list of dict
        ``metric``, ``reference``, ``candidate``, ``ratio`` (|candidate| / |reference|) and
        ``worse`` (True when |candidate| > |reference|; None when either is undefined).

    """
    def row(index):
        for r in rows:
            if scenario in (r.get('scenario'), r.get('run')) and r.get('segment') == index:
                return r
        raise KeyError(f'{scenario}: no segment {index} in the metric rows')

    ref, cand = row(reference), row(candidate)
    out = []
    for key in metrics:
        a, b = ref.get(key), cand.get(key)
        defined = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (a, b))
        out.append({
            'metric': key, 'reference': a, 'candidate': b,
            'ratio': abs(b) / abs(a) if defined and a else float('nan'),
            'worse': (abs(b) > abs(a)) if defined else None})
    return out


@dataclass(frozen=True)
class SwitchBump:
    """
    The voltage step at a strategy switch, next to the step-to-step changes before it.

    Attributes
    ----------
    t : float
        Time of the first command of the new strategy [s].
    from_strategy, to_strategy : str
    jump_front, jump_rear : float
        |u(k_s) - u(k_s - 1)| of the commanded voltage [V].
    typical_front, typical_rear : float
        Median |u(k) - u(k - 1)| over the 0.1 s before the switch [V].
    largest_front, largest_rear : float
        Largest |u(k) - u(k - 1)| over the 0.1 s before the switch [V]: how far the outgoing
        strategy itself moved the voltage from one step to the next (a saturated limit cycle
        jumps between the limits).
    v_max : float
        Amplifier limit [V] (NaN when unknown).

    """

    t: float
    from_strategy: str
    to_strategy: str
    jump_front: float
    jump_rear: float
    typical_front: float
    typical_rear: float
    largest_front: float
    largest_rear: float
    v_max: float

    @property
    def jump_percent_of_v_max(self) -> float:
        """Return the larger jump in % of V_max."""
        return 100.0 * max(self.jump_front, self.jump_rear) / self.v_max


def switch_bumps(run: Run, v_max: Optional[float] = None) -> List[SwitchBump]:
    """
    Return the voltage bump at every live strategy switch of ``run``.

    A live switch is a step where the controller status's ``switch_count`` increases (a
    parameter change while running); a segment that restarted the nodes is not one.
    """
    status, command = run.status, run.command
    if status is None or command is None or len(command) < 3 or len(status) < 2:
        return []
    count = np.asarray(status['switch_count'], dtype=np.int64)
    t = command.t
    u = {end: command[f'voltage_{end}'] for end in ('front', 'rear')}
    bumps = []
    for i in np.flatnonzero(count[1:] > count[:-1]) + 1:
        k = int(np.searchsorted(t, status.t[i]))
        if k < 2 or k >= t.size:
            continue
        before = (t >= t[k] - 0.1) & (np.arange(t.size) < k)
        jumps, typical, largest = {}, {}, {}
        for end, values in u.items():
            jumps[end] = float(abs(values[k] - values[k - 1]))
            diffs = np.abs(np.diff(values[before]))
            typical[end] = float(np.median(diffs)) if diffs.size else float('nan')
            largest[end] = float(np.max(diffs)) if diffs.size else float('nan')
        bumps.append(SwitchBump(float(t[k]), str(status['strategy'][i - 1]),
                                str(status['strategy'][i]), jumps['front'], jumps['rear'],
                                typical['front'], typical['rear'], largest['front'],
                                largest['rear'], float('nan') if v_max is None else float(v_max)))
    return bumps

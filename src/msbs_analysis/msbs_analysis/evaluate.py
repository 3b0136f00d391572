"""
Per-segment metrics of a run: the table the report and the CLI print (docs/analysis.md).

Positions, pitch, currents and applied voltages come from the plant truth (the physical
behaviour); without a truth topic the sensor measurement and the commands are used and the
row says so in ``source``.

"""

from dataclasses import dataclass
import math
from typing import Dict, List

import numpy as np

from .metrics import half_peak_to_peak, rms, step_metrics, sustain_ratio, tail_mask, window_mask
from .run import Run, Series
from .segments import Segment, segment_series, split_segments
from .spectrum import antiphase_index, dominant_vibration, phase_difference

__all__ = ['METRIC_UNITS', 'MetricOptions', 'run_metrics', 'segment_metrics']


@dataclass(frozen=True)
class MetricOptions:
    """
    Knobs of the segment metrics.

    Attributes
    ----------
    reference_front, reference_rear : float
        End height setpoints [m] (0 = nominal suspension height).
    reference_pitch : float
        Pitch setpoint [rad].
    spectrum_window : float
        Length of the window at the segment's end used for spectra, phase and the
        anti-phase index [s].
    position_threshold : float
        Spectral amplitude below which an end counts as not vibrating [m].
    pitch_threshold : float
        Same for the pitch [rad].

    """

    reference_front: float = 0.0
    reference_rear: float = 0.0
    reference_pitch: float = 0.0
    spectrum_window: float = 1.0
    position_threshold: float = 1e-5
    pitch_threshold: float = 1e-4


#: Time into a segment after which ``end_error_max_after_settle`` counts [s] (the bound of
#: a live switch's transient, docs/control.md "Switching").
SETTLE_WINDOW = 0.3

#: Unit of every metric key ('' = dimensionless or text).
METRIC_UNITS: Dict[str, str] = {
    'duration': 's', 't_start': 's', 't_end': 's',
    'pitch_initial': 'rad', 'pitch_final': 'rad', 'pitch_peak': 'rad',
    'pitch_overshoot': '%', 'pitch_settling_time': 's', 'pitch_amplitude': 'rad',
    'pitch_tail_max_abs': 'rad', 'pitch_vibration_frequency': 'Hz',
    'pitch_vibration_amplitude': 'rad', 'pitch_initial_deg': 'deg',
    'pitch_amplitude_deg': 'deg', 'pitch_tail_max_abs_deg': 'deg',
    'pitch_max_abs': 'rad', 'pitch_max_abs_deg': 'deg', 'stop_contact_steps': '-',
    'end_error_max_after_settle': 'm',
    'z_cm_final': 'm', 'steady_state_error_z_cm': 'm',
    'phase_frequency': 'Hz', 'phase_difference': 'deg',
}
for _end in ('front', 'rear'):
    METRIC_UNITS.update({
        f'{_end}_initial': 'm', f'{_end}_final': 'm', f'steady_state_error_{_end}': 'm',
        f'peak_{_end}': 'm', f'overshoot_{_end}': '%', f'settling_time_{_end}': 's',
        f'rms_error_{_end}': 'm', f'vibration_frequency_{_end}': 'Hz',
        f'vibration_amplitude_{_end}': 'm', f'rms_voltage_{_end}': 'V',
        f'peak_current_{_end}': 'A'})


def _spectral_part(t, y):
    """Return (t, y) of the spectrum window, or None with fewer than 8 samples."""
    return (t, y) if t.size >= 8 else None


def segment_metrics(run: Run, segment: Segment, options: MetricOptions = MetricOptions()
                    ) -> Dict[str, object]:
    """
    Return the metrics of one segment as a flat dict (keys and units: :data:`METRIC_UNITS`).

    Parameters
    ----------
    run : Run
        Loaded bag.
    segment : Segment
        One of ``split_segments(run)``.
    options : MetricOptions
        References, spectrum window and vibration thresholds.

    Returns
    -------
    dict
        Text keys ``run``, ``scenario``, ``strategy``, ``source``; numbers otherwise (NaN
        where a metric is undefined, see docs/analysis.md).

    """
    if run.truth is not None and len(run.truth):
        data, source = segment_series(run.truth, segment), 'truth'
        pitch = data['pitch']
        z_cm = data['z_cm']
    else:
        data, source = segment_series(run.measurement, segment), 'measurement'
        pitch = None
        z_cm = 0.5 * (data['z_front'] + data['z_rear'])
    row: Dict[str, object] = {
        'run': run.name, 'scenario': run.scenario, 'segment': segment.index,
        'strategy': segment.strategy, 'label': segment.label or segment.strategy,
        'source': source, 't_start': segment.t_start,
        't_end': segment.t_end, 'duration': segment.duration, 'samples': len(data)}
    if len(data) < 2:
        return row
    t = data.t
    spec = window_mask(t, options.spectrum_window)
    refs = {'front': options.reference_front, 'rear': options.reference_rear}
    for end in ('front', 'rear'):
        y = data[f'z_{end}']
        step = step_metrics(t, y, reference=refs[end], min_change=options.position_threshold)
        row.update({
            f'{end}_initial': step.initial, f'{end}_final': step.final,
            f'steady_state_error_{end}': step.steady_state_error, f'peak_{end}': step.peak,
            f'overshoot_{end}': step.overshoot, f'settling_time_{end}': step.settling_time,
            f'rms_error_{end}': step.rms_error,
            f'sustain_ratio_{end}': sustain_ratio(t, y, options.spectrum_window)})
        part = _spectral_part(t[spec], y[spec])
        if part is not None:
            vib = dominant_vibration(*part, threshold=options.position_threshold)
            row.update({f'vibration_frequency_{end}': vib.frequency,
                        f'vibration_amplitude_{end}': vib.amplitude,
                        f'vibrating_{end}': vib.vibrating})
        row.update(_electrics(run, data, segment, end))
    if np.count_nonzero(spec) >= 8:
        front, rear = data['z_front'][spec], data['z_rear'][spec]
        vibrating = bool(row.get('vibrating_front') or row.get('vibrating_rear'))
        freq, phase = phase_difference(t[spec], front, rear)
        row['phase_frequency'] = freq if vibrating else float('nan')
        row['phase_difference'] = phase if vibrating else float('nan')
        row['antiphase_index'] = antiphase_index(front, rear)
    row['antiphase_index_segment'] = antiphase_index(data['z_front'], data['z_rear'])
    tail = tail_mask(t)
    # after a live switch: the largest end error from SETTLE_WINDOW into the segment on
    late = t >= t[0] + SETTLE_WINDOW
    if np.any(late):
        row['end_error_max_after_settle'] = float(max(
            np.max(np.abs(data['z_front'][late] - refs['front'])),
            np.max(np.abs(data['z_rear'][late] - refs['rear']))))
    if 'contact_front' in data.fields:
        row['stop_contact_steps'] = int(np.count_nonzero(
            np.asarray(data['contact_front'], dtype=bool)
            | np.asarray(data['contact_rear'], dtype=bool)))
    row['z_cm_final'] = float(np.mean(z_cm[tail]))
    row['steady_state_error_z_cm'] = row['z_cm_final'] - 0.5 * (refs['front'] + refs['rear'])
    if pitch is not None:
        row.update(_pitch_metrics(t, pitch, spec, tail, options))
    return row


def _pitch_metrics(t, pitch, spec, tail, options: MetricOptions) -> Dict[str, object]:
    step = step_metrics(t, pitch, reference=options.reference_pitch,
                        min_change=options.pitch_threshold)
    out = {'pitch_initial': step.initial, 'pitch_final': step.final, 'pitch_peak': step.peak,
           'pitch_overshoot': step.overshoot, 'pitch_settling_time': step.settling_time,
           'pitch_amplitude': half_peak_to_peak(t, pitch, options.spectrum_window),
           'pitch_tail_max_abs': float(np.max(np.abs(pitch[tail] - options.reference_pitch))),
           'pitch_max_abs': float(np.max(np.abs(pitch - options.reference_pitch)))}
    part = _spectral_part(t[spec], pitch[spec])
    if part is not None:
        vib = dominant_vibration(*part, threshold=options.pitch_threshold)
        out.update({'pitch_vibration_frequency': vib.frequency,
                    'pitch_vibration_amplitude': vib.amplitude,
                    'pitch_vibrating': vib.vibrating})
    for key in ('pitch_initial', 'pitch_amplitude', 'pitch_tail_max_abs', 'pitch_max_abs'):
        out[key + '_deg'] = math.degrees(out[key])
    return out


def _electrics(run: Run, data: Series, segment: Segment, end: str) -> Dict[str, float]:
    out = {}
    if 'current_' + end in data.fields:
        out[f'peak_current_{end}'] = float(np.max(np.abs(data['current_' + end])))
    if 'voltage_' + end in data.fields:
        out[f'rms_voltage_{end}'] = rms(data['voltage_' + end])
    elif run.command is not None and len(run.command):
        out[f'rms_voltage_{end}'] = rms(segment_series(run.command, segment)['voltage_' + end])
    return out


def run_metrics(run: Run, options: MetricOptions = MetricOptions()) -> List[Dict[str, object]]:
    """Return :func:`segment_metrics` of every segment of ``run``."""
    return [segment_metrics(run, seg, options) for seg in split_segments(run)]

"""
Report section "Loop margins per mode": margins table, Bode plot, pid oscillation explained.

The margins are computed by :mod:`msbs_core.control.margins` (python-control) from the
parameter set and gains given (the loop the controller runs, docs/control.md "Loop
margins"); the measured oscillation comes from the bags: the spectral peak of the pitch in
every pid segment (the ``pitch_vibration_frequency`` metric), the amplitude of the
differential coil current at that frequency and the share of commands at the voltage limit
over the same window.

"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, List, Mapping, Sequence, Tuple

import numpy as np

from .evaluate import MetricOptions
from .executors import InlineExecutor
from .metrics import window_mask
from .run import Run
from .segments import segment_series, split_segments
from .spectrum import amplitude_spectrum

__all__ = ['MarginsConfig', 'MarginsWork', 'SATURATED_SHARE', 'margins_config_from_params',
           'margins_section', 'pid_oscillations']

#: Share of commands at the voltage limit from which the saturation explains an oscillation
#: frequency that differs from the linear instability [-].
SATURATED_SHARE = 0.05


@dataclass(frozen=True)
class MarginsConfig:
    """
    What the margins section is computed from.

    Attributes
    ----------
    params : msbs_core.params.MsbsParams
        The plant's parameter set (the controller's model is taken equal to it).
    gains : msbs_core.control.gains.ControllerGains, optional
        The controller's gains; default ``msbs_core.control.gains.default_gains()``.
    tolerance : float
        Relative frequency difference up to which the predicted and measured oscillation
        frequencies count as agreeing [-].

    """

    params: object
    gains: object = None
    tolerance: float = 0.10


def margins_config_from_params(params, gains=None) -> MarginsConfig:
    """Return the margins configuration of a parameter set (and gains)."""
    return MarginsConfig(params=params, gains=gains)


def pid_oscillations(runs: Sequence[Run], rows: Sequence[Mapping],
                     options: MetricOptions = MetricOptions(), *, v_max: float
                     ) -> List[Dict[str, object]]:
    """
    Return the measured pitch oscillation of every pid segment that vibrates.

    Parameters
    ----------
    runs : sequence of Run
        Loaded bags.
    rows : sequence of dict
        Their metric rows (:func:`msbs_analysis.evaluate.run_metrics`).
    options : MetricOptions
        The spectrum window of the metrics.
    v_max : float
        Amplifier voltage limit [V].

    Returns
    -------
    list of dict
        ``run``, ``segment``, ``frequency`` [Hz] (pitch spectral peak), ``pitch_amplitude``
        [rad], ``current_amplitude`` [A] (of (I_f - I_r) / 2 at that frequency, NaN without
        currents), ``at_voltage_limit`` [-] (share of commands at +-v_max, NaN without
        commands), all over the last ``spectrum_window`` of the segment.

    """
    by_name = {run.name: run for run in runs}
    out = []
    for row in rows:
        if row.get('strategy') != 'pid' or not row.get('pitch_vibrating'):
            continue
        run = by_name[row['run']]
        segment = split_segments(run)[int(row['segment'])]
        item = {'run': run.name, 'segment': segment.index,
                'frequency': float(row['pitch_vibration_frequency']),
                'pitch_amplitude': float(row['pitch_vibration_amplitude']),
                'current_amplitude': math.nan, 'at_voltage_limit': math.nan}
        truth = segment_series(run.truth, segment)
        mask = window_mask(truth.t, options.spectrum_window)
        if 'current_front' in truth.fields and np.count_nonzero(mask) >= 8:
            diff = 0.5 * (truth['current_front'][mask] - truth['current_rear'][mask])
            spec = amplitude_spectrum(truth.t[mask], diff)
            k = int(np.argmin(np.abs(spec.frequency - item['frequency'])))
            item['current_amplitude'] = float(spec.amplitude[k])
        if run.command is not None and len(run.command):
            command = segment_series(run.command, segment)
            cmask = window_mask(command.t, options.spectrum_window)
            volts = np.abs(np.column_stack([command['voltage_front'][cmask],
                                            command['voltage_rear'][cmask]]))
            if volts.size:
                item['at_voltage_limit'] = float(np.mean(volts >= v_max * (1.0 - 1e-9)))
        out.append(item)
    return out


def _hz(omega: float) -> str:
    return f'{omega / (2.0 * math.pi):.1f}' if math.isfinite(omega) else '-'


def _db(value: float) -> str:
    if value == 0.0:
        return '-inf'
    return f'{20.0 * math.log10(value):.2f}' if math.isfinite(value) else 'inf'


def _saturated_oscillation(params, current_amplitude, gains):
    """``pid_saturated_oscillation``, or None where it has no phase balance (a pool task)."""
    from msbs_core.control import margins as core
    try:
        return core.pid_saturated_oscillation(params, current_amplitude, gains=gains)
    except core.MarginError:
        return None


def _margins_table(config: MarginsConfig):
    """Return the margins table of ``config`` (a pool task: it needs the parameters only)."""
    from msbs_core.control import margins as core
    return core.margins_table(config.params, gains=config.gains, break_points=core.BREAK_POINTS)


def _bode_figure(config: MarginsConfig, path: Path) -> Path:
    """Compute the loop of every strategy and mode and draw their Bode plot (a pool task)."""
    from msbs_core.control import margins as core
    from . import plots
    loops = []
    for strategy in ('pid', 'geometric', 'feedback_decoupling'):
        point = core.default_break_point(strategy)
        for mode in core.MODES:
            loop = core.mode_loop(config.params, strategy, mode, gains=config.gains,
                                  break_point=point)
            bode = core.bode_data(loop.loop)
            loops.append((f'{strategy} {mode} ({point})', bode.omega, bode.magnitude,
                          bode.phase_deg))
    return plots.plot_bode(loops, path,
                           title='Loop transfer per mode, broken at each law\'s output '
                                 '(python -m msbs_core.control.margins)')


class MarginsWork:
    """
    The parts of the margins section that can start before the section is written.

    The margins table and the Bode figure depend on the parameters only: they are submitted
    to ``executor`` on construction. The describing function of a pid oscillation needs its
    run: :meth:`add_run` submits those of one run as soon as the run is there (``make demo``
    while other scenarios still run). :func:`margins_section` then takes the results; the
    section is the same as without this head start.

    Parameters
    ----------
    config : MarginsConfig
        Parameters and gains of the analysed loop.
    fig_dir : pathlib.Path
        Directory of the Bode figure.
    plots_enabled : bool
        Draw the Bode figure.
    executor : concurrent.futures.Executor, optional
        Where the work runs (default: in this process, when submitted).

    """

    def __init__(self, config: MarginsConfig, fig_dir: Path, *, plots_enabled: bool = True,
                 executor=None):
        self.config = config
        self.executor = executor if executor is not None else InlineExecutor()
        self.table = self.executor.submit(_margins_table, config)
        self.bode = (self.executor.submit(_bode_figure, config, Path(fig_dir)
                                          / 'loop_margins_bode.png')
                     if plots_enabled else None)
        self._oscillations: Dict[Tuple[str, int, float], object] = {}

    def add_run(self, run: Run, rows: Sequence[Mapping],
                options: MetricOptions = MetricOptions()) -> None:
        """Submit the describing functions of the pid oscillations of ``run`` (its ``rows``)."""
        for item in pid_oscillations([run], rows, options,
                                     v_max=self.config.params.coils.v_max):
            self.oscillation(item)

    def oscillation(self, item: Mapping):
        """Return the future result of the describing function of a measured oscillation item."""
        amplitude = item['current_amplitude']
        if not math.isfinite(amplitude):
            return None
        key = (item['run'], int(item['segment']), float(amplitude))
        if key not in self._oscillations:
            self._oscillations[key] = self.executor.submit(
                _saturated_oscillation, self.config.params, amplitude, self.config.gains)
        return self._oscillations[key]


def margins_section(runs: Sequence[Run], rows: Sequence[Mapping], config: MarginsConfig,
                    fig_dir: Path, *, options: MetricOptions = MetricOptions(),
                    plots_enabled: bool = True, executor=None, work: 'MarginsWork' = None
                    ) -> Tuple[List[str], List[Path], List[Dict[str, object]]]:
    """
    Return the report lines, the figures written and the margin rows (for a CSV).

    Parameters
    ----------
    runs : sequence of Run
        Loaded bags.
    rows : sequence of dict
        Their metric rows.
    config : MarginsConfig
        Parameters and gains of the analysed loop.
    fig_dir : pathlib.Path
        Directory of the Bode figure.
    options : MetricOptions
        The metrics' spectrum window.
    plots_enabled : bool
        Write the Bode figure.
    executor : concurrent.futures.Executor, optional
        Where the Bode figure is drawn and the describing functions of the measured pid
        oscillations are solved (default: in this process, one after another); the figure
        list then holds the figure's future.
    work : MarginsWork, optional
        The table, figure and describing functions already started (on ``executor``'s
        behalf: ``executor`` is then not used); default: started here.

    """
    from msbs_core.control import margins as core
    from msbs_core.sensor import SensorParams

    if work is None:
        work = MarginsWork(config, fig_dir, plots_enabled=plots_enabled, executor=executor)
    params = config.params
    table = work.table.result()
    by_key = {(r.strategy, r.mode, r.break_point): r for r in table}
    latency = SensorParams().latency_samples
    lines = ['', '## Loop margins per mode', '',
             'Computed (not measured) with `msbs_core.control.margins` (python-control) on the '
             'discrete loop the controller runs, from the parameter set and gains of this '
             'report: the linear plant of Eq. 20-22 at the set-point, discretised with a '
             f'zero-order hold at T = {params.timing.control_period * 1e3:g} ms; {latency} '
             'control period(s) of sensor latency; the law as implemented (per-end PID or '
             'geometric feature PIDs, then the PI current loop on the measured current; for '
             'feedback_decoupling the latency-compensated Kalman filter and Eq. 27 with '
             'K_vn). The loop is broken at the plant input of one mode (heave: both ends '
             'together, pitch: front minus rear) with the other mode closed, at the current '
             'demand (the output of the pid / geometric law, the loop they are tuned on) or '
             'at the coil voltage (the amplifier input, where the voltage limit acts). GM '
             'and PM are python-control\'s `margin` (GM: the phase crossing nearest 0 dB; a '
             'negative GM is the gain reduction that destabilises the open-loop-unstable '
             'plant); upper GM: the gain increase that destabilises; the closed loop: its '
             'largest eigenvalue modulus per step with all modes closed, that eigenvalue\'s '
             'frequency and growth rate (> 0: unstable). Same table: '
             '`python -m msbs_core.control.margins`.', '']
    lines += core.format_margins_table(table).split('\n')
    figures: List[Path] = []
    if work.bode is not None:
        figures.append(work.bode if executor is not None else work.bode.result())
        lines += ['', '![loop_margins_bode](figures/loop_margins_bode.png)']
    heave = by_key[('pid', 'heave', 'demand')]
    pitch = by_key[('pid', 'pitch', 'demand')]
    from msbs_core.linearization import analytic_linear_model
    lin = analytic_linear_model(params)
    ratio = (lin.A[1, 2] - lin.A[1, 5]) / (lin.A[1, 2] + lin.A[1, 5])
    verdict = 'unstable' if not pitch.stable else 'stable'
    lines += ['', '### Why the per-end pid oscillates', '',
              f'The per-end PID is tuned on the heave mode: PM {heave.phase_margin:.1f} deg at '
              f'{_hz(heave.gain_crossover)} Hz, GM {_db(heave.upper_gain_margin)} dB at '
              f'{_hz(heave.phase_crossover)} Hz. The pitch mode\'s plant gain per ampere of '
              f'differential current is {ratio:.2f} times the heave mode\'s '
              f'({20 * math.log10(abs(ratio)):.1f} dB, more than that gain margin), so the same '
              f'PID crosses over in pitch at {_hz(pitch.gain_crossover)} Hz with a phase '
              f'margin of {pitch.phase_margin:.1f} deg: the pitch (anti-phase) loop is '
              f'{verdict}, its closed-loop pole at {pitch.dominant_frequency:.1f} Hz grows at '
              f'{pitch.growth_rate:.1f} 1/s; the heave loop is '
              f'{"stable" if heave.stable else "unstable"}.']
    measured = pid_oscillations(runs, rows, options, v_max=params.coils.v_max)
    balances = [work.oscillation(item) for item in measured]
    if measured:
        lines += ['', '### Predicted vs measured pid oscillation', '',
                  'Measured: spectral peak of the pitch over the last '
                  f'{options.spectrum_window:g} s of each pid segment (plant truth), the '
                  'amplitude of (I_f - I_r) / 2 at that frequency and the share of commands '
                  'at the voltage limit. Predicted: the linear instability above, and the '
                  'describing-function phase balance of the loop with the saturating current '
                  'loop at the measured current amplitude '
                  '(`msbs_core.control.margins.pid_saturated_oscillation`).', '',
                  'Differences: predicted minus measured, in % of the measured frequency.', '',
                  '| run | segment | measured [Hz] | linear instability [Hz] | difference [%] '
                  '| commands at +-v_max [%] | current amplitude [A] | describing function '
                  '[Hz] | difference [%] | current-loop lag there [deg] |',
                  '|---|---|---|---|---|---|---|---|---|---|']
        explained = []
        for item, balance in zip(measured, balances):
            f = item['frequency']
            linear_diff = 100.0 * (pitch.dominant_frequency - f) / f
            df = balance.result() if balance is not None else None
            df_f = df.frequency if df else math.nan
            df_diff = 100.0 * (df_f - f) / f if df else math.nan
            lines.append(f'| {item["run"]} | {item["segment"]} | {f:.2f} | '
                         f'{pitch.dominant_frequency:.1f} | {linear_diff:+.1f} | '
                         f'{100 * item["at_voltage_limit"]:.0f} | '
                         f'{item["current_amplitude"]:.2f} | {df_f:.1f} | {df_diff:+.1f} | '
                         f'{df.lag_deg if df else math.nan:.1f} |')
            explained.append((item, linear_diff, df, df_diff))
        lines.append('')
        for item, linear_diff, df, df_diff in explained:
            where = f'{item["run"]} segment {item["segment"]}'
            if abs(linear_diff) <= 100 * config.tolerance:
                lines.append(f'* {where}: the measured {item["frequency"]:.1f} Hz is the '
                             f'linear pitch instability ({linear_diff:+.1f} %).')
                continue
            text = (f'* {where}: the measured {item["frequency"]:.1f} Hz is not the linear '
                    f'instability ({linear_diff:+.1f} %)')
            saturated = item['at_voltage_limit'] >= SATURATED_SHARE
            if not saturated:
                text += (f'; the commands are at +-{params.coils.v_max:g} V only '
                         f'{100 * item["at_voltage_limit"]:.0f} % of the time, so saturation '
                         'does not explain it either: the recorded plant or gains are not '
                         'the ones analysed here.')
            else:
                text += (f': the instability grows until the voltage limit (commands at '
                         f'+-{params.coils.v_max:g} V {100 * item["at_voltage_limit"]:.0f} % '
                         'of the time); the saturated current loop can then change the '
                         f'current only at about '
                         f'{params.coils.v_max / params.coils.inductance_front:.0f} A/s and '
                         'lags its demand more, which lowers the frequency of the phase '
                         'balance.')
            if saturated and df is not None:
                agree = abs(df_diff) <= 100 * config.tolerance
                text += (f' Describing function at the measured current amplitude '
                         f'{item["current_amplitude"]:.2f} A: current-loop lag '
                         f'{df.lag_deg:.1f} deg, phase balance at {df.frequency:.1f} Hz '
                         f'({df_diff:+.1f} %, {"within" if agree else "outside"} '
                         f'{100 * config.tolerance:.0f} %; at small amplitude '
                         f'{df.small_signal_frequency:.1f} Hz, the linear phase crossover). '
                         f'Its gain condition is not met exactly (loop gain '
                         f'{df.loop_gain:.2f} instead of 1): the linear body lacks the force '
                         'law\'s nonlinearity at this amplitude and the heave offset the '
                         'oscillation rectifies, so the amplitude is the measured one.')
            lines.append(text)
    margin_rows = [{**r._asdict(), 'gain_margin_db': r.gain_margin_db} for r in table]
    return lines, figures, margin_rows

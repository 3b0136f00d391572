"""
Markdown report of a set of runs: provenance, claims vs measurements, metrics, balance, figures.

Everything measured comes from the bags; the paper's claims are data passed in (see
:mod:`msbs_analysis.claims`).

"""

from concurrent.futures import Future
import csv
from dataclasses import dataclass
import json
import math
from pathlib import Path
import re
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import plots
from .balance import load_errors, run_loads
from .claims import Claim, ClaimResult, evaluate_claims
from .evaluate import METRIC_UNITS, MetricOptions, run_metrics
from .executors import report_executor
from .loop_margins import MarginsConfig, margins_section, MarginsWork
from .run import Run
from .segments import split_segments

__all__ = ['BalanceConfig', 'Report', 'ReportWork', 'SUMMARY_COLUMNS',
           'balance_config_from_params', 'format_value', 'summary_table', 'write_report',
           'write_table']

#: Columns of the summary table (CLI and report), in order.
SUMMARY_COLUMNS = (
    'run', 'segment', 'label', 'strategy', 'duration', 'steady_state_error_front',
    'steady_state_error_rear', 'peak_front', 'peak_rear', 'vibration_frequency_front',
    'vibration_amplitude_front', 'phase_difference', 'antiphase_index', 'pitch_amplitude_deg',
    'pitch_overshoot', 'settling_time_front', 'rms_error_front', 'rms_voltage_front',
    'peak_current_front',
)


@dataclass(frozen=True)
class BalanceConfig:
    """
    Model constants and force law for the balance estimate (see :mod:`msbs_analysis.balance`).

    Attributes
    ----------
    mass : float
        m [kg].
    inertia : float
        J_y [kg m^2].
    magnet_length : float
        L_per [m].
    force_fn : callable
        ``(z_front, z_rear, i_front, i_rear) -> (F_f, F_b)`` [N].
    gravity : float
        g [m/s^2].
    cutoff : float, optional
        Low-pass cutoff of the load filter [Hz]; None: chosen from the end motion
        (:func:`msbs_analysis.balance.load_filter`).

    """

    mass: float
    inertia: float
    magnet_length: float
    force_fn: Callable
    gravity: float = 9.80665
    cutoff: Optional[float] = None


def balance_config_from_params(params) -> 'BalanceConfig':
    """Return the balance constants and force law of an ``msbs_core.params.MsbsParams``."""
    from .balance import core_force_function
    return BalanceConfig(mass=params.model.mass, inertia=params.model.pitch_inertia,
                         magnet_length=params.model.magnet_length,
                         force_fn=core_force_function(params), gravity=params.gravity)


@dataclass(frozen=True)
class Report:
    """
    What :func:`write_report` wrote.

    Attributes
    ----------
    path : pathlib.Path
        report.md.
    rows : list of dict
        Metric rows (one per run segment).
    claims : list of ClaimResult
    figures : list of pathlib.Path
    balance_rows : list of dict

    """

    path: Path
    rows: List[Dict[str, object]]
    claims: List[ClaimResult]
    figures: List[Path]
    balance_rows: List[Dict[str, object]]


def format_value(value, key: str = '') -> str:
    """Format a metric for a table (4 significant digits, '-' for NaN/missing)."""
    if value is None:
        return '-'
    if isinstance(value, (bool, np.bool_)):
        return 'yes' if value else 'no'
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return '-'
        return f'{value:.4g}'
    return str(value)


def _header(key: str) -> str:
    unit = METRIC_UNITS.get(key, '')
    return f'{key} [{unit}]' if unit else key


def summary_table(rows: Sequence[Mapping], columns: Sequence[str] = SUMMARY_COLUMNS) -> str:
    """Return a Markdown table of ``columns`` of ``rows``."""
    lines = ['| ' + ' | '.join(_header(c) for c in columns) + ' |',
             '|' + '---|' * len(columns)]
    for row in rows:
        lines.append('| ' + ' | '.join(format_value(row.get(c), c) for c in columns) + ' |')
    return '\n'.join(lines)


def _jsonable(value):
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return None if math.isnan(value) else float(value)
    return value


def write_table(rows: Sequence[Mapping], stem: Path) -> List[Path]:
    """Write rows as ``stem.csv`` and ``stem.json`` (NaN -> empty / null); return the paths."""
    keys: List[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    stem.parent.mkdir(parents=True, exist_ok=True)
    csv_path = stem.with_suffix('.csv')
    with csv_path.open('w', newline='', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ('' if _jsonable(row.get(k)) is None else _jsonable(row.get(k)))
                             for k in keys})
    json_path = stem.with_suffix('.json')
    json_path.write_text(json.dumps(
        {'units': {k: METRIC_UNITS.get(k, '') for k in keys},
         'rows': [{k: _jsonable(v) for k, v in row.items()} for row in rows]}, indent=1),
        encoding='utf-8')
    return [csv_path, json_path]


def _slug(text: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', text).strip('_') or 'run'


def _balance_rows(run: Run, config: BalanceConfig):
    estimate, true_lift, true_moment, no_contact = run_loads(
        run, mass=config.mass, inertia=config.inertia, magnet_length=config.magnet_length,
        force_fn=config.force_fn, gravity=config.gravity, cutoff=config.cutoff)
    rows = []
    if true_lift is not None:
        for seg in split_segments(run):
            err = load_errors(estimate, true_lift, true_moment,
                              mask=seg.mask(estimate.t) & no_contact)
            rows.append({'run': run.name, 'segment': seg.index, 'strategy': seg.strategy,
                         **err._asdict(), 'filter_cutoff': estimate.filter.cutoff,
                         'filter_notch': estimate.filter.notch})
    return estimate, true_lift, true_moment, rows


def _claims_table(results: Sequence[ClaimResult]) -> str:
    lines = ['| source | claim | paper | measured | unit | run / segment | check | note |',
             '|---|---|---|---|---|---|---|---|']
    for res in results:
        c: Claim = res.claim
        where = c.scenario + (f' / {c.strategy}' if c.strategy else '') + (
            f' #{c.segment}' if c.segment is not None else '')
        bounds = ''
        if c.min is not None or c.max is not None:
            bounds = f' [{format_value(c.min)}, {format_value(c.max)}]'
        lines.append(f'| {c.source} | {c.claim} | {format_value(c.paper)} | '
                     f'{format_value(res.measured)} (`{c.metric}`) | {c.unit} | {where} | '
                     f'{res.verdict}{bounds} | {c.note} |')
    return '\n'.join(lines)


def write_report(runs: Sequence[Run], out_dir, *, claims: Sequence[Claim] = (),
                 options: MetricOptions = MetricOptions(),
                 balance: Optional[BalanceConfig] = None, plots_enabled: bool = True,
                 title: str = 'msbs strategy comparison',
                 margins: Optional[MarginsConfig] = None, jobs: int = 1) -> Report:
    """
    Write ``out_dir/report.md`` with tables (CSV/JSON beside) and PNG figures.

    Parameters
    ----------
    runs : sequence of Run
        Loaded bags (:func:`msbs_analysis.run.load_run`).
    out_dir : str or pathlib.Path
        Output directory (created); figures go to ``out_dir/figures``.
    claims : sequence of Claim
        Paper claims to put beside the measured values.
    options : MetricOptions
        References, spectrum window and vibration thresholds of the metrics.
    balance : BalanceConfig, optional
        Estimate the aerodynamic loads of every run with a measurement and compare them with
        the truth.
    plots_enabled : bool
        Write the figures.
    title : str
        Report title.
    margins : MarginsConfig, optional
        Add the section "Loop margins per mode" (margins table, Bode plot, the pid pitch
        oscillation predicted and measured; :mod:`msbs_analysis.loop_margins`) computed
        from these parameters and gains; tables in ``margins.csv`` / ``margins.json``.
    jobs : int
        Processes that draw the figures and solve the describing functions of the margins
        section while this one computes the rest (1, the default: all in this process, one
        after another). The report is the same for any number.

    Returns
    -------
    Report

    """
    with ReportWork(out_dir, options=options, balance=balance, plots_enabled=plots_enabled,
                    margins=margins, jobs=jobs) as work:
        for run in runs:
            work.add_run(run)
        return work.write(runs, claims=claims, title=title)


class ReportWork:
    """
    A report whose work starts before every run is there (:func:`write_report` in steps).

    On construction the work that depends on the parameters only starts (the margins table
    and the Bode figure); :meth:`add_run` starts a run's figures, its balance estimate and the
    describing functions of its pid oscillations as soon as the run is there (``make demo``
    adds each bag while the other scenarios still run); :meth:`write` writes the report of
    the runs, adding those not added yet. The report is the one :func:`write_report` writes
    (which is this in one go), for any ``jobs`` and any order of :meth:`add_run`.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Output directory (created); figures go to ``out_dir/figures``.
    options, balance, plots_enabled, margins, jobs
        As for :func:`write_report`.
    nice : int
        Added to the nice value of the ``jobs`` processes (0: the caller's priority).

    """

    def __init__(self, out_dir, *, options: MetricOptions = MetricOptions(),
                 balance: Optional[BalanceConfig] = None, plots_enabled: bool = True,
                 margins: Optional[MarginsConfig] = None, jobs: int = 1, nice: int = 0):
        self.out = Path(out_dir)
        self.fig_dir = self.out / 'figures'
        self.out.mkdir(parents=True, exist_ok=True)
        self.options = options
        self.balance = balance
        self.plots_enabled = plots_enabled
        self.margins = margins
        self.pool = report_executor(jobs if plots_enabled or margins is not None else 1,
                                    nice=nice)
        self._margins = (MarginsWork(margins, self.fig_dir, plots_enabled=plots_enabled,
                                     executor=self.pool) if margins is not None else None)
        self._added: Dict[str, Tuple[List[Dict[str, object]], List[Future], Optional[tuple]]] \
            = {}

    def __enter__(self) -> 'ReportWork':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker processes (after :meth:`write`, or to abandon the report)."""
        self.pool.shutdown()

    def add_run(self, run: Run) -> None:
        """Compute the metrics of ``run`` and start its figures and describing functions."""
        if run.name in self._added:
            return
        rows = run_metrics(run, self.options)
        made: List[Future] = []
        if self.plots_enabled:
            slug = _slug(run.name)
            pool, fig_dir = self.pool, self.fig_dir
            made = [pool.submit(plots.plot_ends, run, fig_dir / f'{slug}_ends.png'),
                    pool.submit(plots.plot_centroid, run, fig_dir / f'{slug}_centroid.png'),
                    pool.submit(plots.plot_spectra, run, fig_dir / f'{slug}_spectra.png',
                                window=self.options.spectrum_window)]
            if run.truth is not None and 'pitch' in run.truth.fields:
                made.insert(1, pool.submit(plots.plot_pitch, run, fig_dir / f'{slug}_pitch.png'))
        balance = None
        if self.balance is not None and run.measurement is not None:
            estimate, true_lift, true_moment, brows = _balance_rows(run, self.balance)
            figure = None
            if self.plots_enabled:
                figure = self.pool.submit(
                    plots.plot_loads, estimate.t, estimate.lift, estimate.pitching_moment,
                    true_lift, true_moment, self.fig_dir / f'{_slug(run.name)}_balance.png',
                    title=f'{run.name}: balance estimate vs plant truth',
                    switches=[s.t for s in run.switches])
            balance = (brows, figure)
        if self._margins is not None:
            self._margins.add_run(run, rows, self.options)
        self._added[run.name] = (rows, made, balance)

    def write(self, runs: Sequence[Run], *, claims: Sequence[Claim] = (),
              title: str = 'msbs strategy comparison') -> Report:
        """Write ``report.md`` of ``runs`` (in this order) and return what was written."""
        for run in runs:
            self.add_run(run)
        return _write_report(runs, self.out, self._added, self.pool, claims=claims,
                             balance=self.balance, plots_enabled=self.plots_enabled,
                             title=title, margins=self.margins, margins_work=self._margins,
                             options=self.options)


def _write_report(runs, out, added, pool, *, claims, options, balance, plots_enabled, title,
                  margins, margins_work) -> Report:
    rows: List[Dict[str, object]] = []
    for run in runs:
        rows += added[run.name][0]
    tables = write_table(rows, out / 'metrics')
    results = evaluate_claims(claims, rows) if claims else []
    figures: List[Path] = []
    balance_rows: List[Dict[str, object]] = []
    lines = [f'# {title}', '',
             f'Generated by `msbs_analyse` from {len(runs)} bag(s). Every measured value '
             'below is computed from the bags; metric definitions: docs/analysis.md.', '',
             '## Runs', '',
             '| run | bag | git commit | seed | strategies | messages |',
             '|---|---|---|---|---|---|']
    for run in runs:
        strategies = ' \u2192 '.join(s.strategy for s in split_segments(run))
        lines.append(f'| {run.name} | `{run.path}` | {run.metadata.get("git_commit", "-")} | '
                     f'{run.metadata.get("seed", "-")} | {strategies} | '
                     f'{sum(run.counts.values())} |')
    if results:
        lines += ['', '## Paper claims beside the measured values', '', _claims_table(results)]
    lines += ['', '## Metrics per strategy segment', '',
              f'All metrics: [metrics.csv]({tables[0].name}), [metrics.json]({tables[1].name}).',
              '', summary_table(rows)]
    if balance is not None:
        for run in runs:
            if added[run.name][2] is None:
                continue
            brow, figure = added[run.name][2]
            balance_rows += brow
            if figure is not None:
                figures.append(figure)
        if balance_rows:
            btables = write_table(balance_rows, out / 'balance')
            cols = ['run', 'segment', 'strategy', 'lift_mean', 'lift_rms', 'lift_max_abs',
                    'moment_mean', 'moment_rms', 'moment_max_abs', 'samples']
            lines += ['', '## Balance: estimated minus true aerodynamic loads', '',
                      'Lift errors in N, moment errors in N m, samples with an end on a stop '
                      f'excluded ([balance.csv]({btables[0].name})).', '',
                      summary_table(balance_rows, cols)]
    if margins is not None:
        mlines, mfigures, mrows = margins_section(runs, rows, margins, out / 'figures',
                                                  options=options, plots_enabled=plots_enabled,
                                                  executor=pool, work=margins_work)
        mtables = write_table(mrows, out / 'margins')
        lines += mlines + ['', f'Margins table: [margins.csv]({mtables[0].name}).']
        figures += mfigures
    figures = [f.result() if isinstance(f, Future) else f for f in figures]
    if plots_enabled:
        lines += ['', '## Figures']
        for run in runs:
            slug = _slug(run.name)
            made = [f.result() for f in added[run.name][1]]
            figures += made
            lines += ['', f'### {run.name}', '']
            lines += [f'![{p.stem}](figures/{p.name})' for p in made]
            lines += [f'![{p.stem}](figures/{p.name})' for p in figures
                      if p.name == f'{slug}_balance.png']
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return Report(path, rows, results, figures, balance_rows)

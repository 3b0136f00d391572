"""
Robustness sweeps on the offline core, run in parallel through Dask.

A sweep runs every strategy on ``n_runs`` perturbed plants: run i of every strategy uses the
same parameter draw and the same sensor-noise seed, so the strategies are compared on the same
plants. The perturbation scales the six parameters of :meth:`MsbsParams.mismatched` (mass,
inertia, stiffness, current_gain, resistance, inductance) and is applied to the PLANT by
default: the controller keeps the nominal model it was designed on, and the question asked is
whether it still suspends a model that differs from it (``apply_to='controller'`` asks the
dual question: a nominal plant and a wrong controller model). ``stiffness`` scales the
positional stiffness of the analytic linear model only (``coils.stiffness_scale``, Eq. 9/10):
it changes the linear plant variant and the model inside feedback_decoupling, not the nonlinear
plant, whose stiffness follows from its field model (perturb ``current_gain`` for that).

A run counts as stable when all four hold (see :class:`StabilityCriteria`):

* every state is finite;
* neither end touches a mechanical stop at any step;
* the largest end error |z_e1|, |z_e5| over the last ``final_window`` of the run is below
  ``final_error_bound``;
* the pitch stays within +-``pitch_bound`` throughout.

The runs are independent :func:`msbs_core.simulation.simulate` calls mapped onto a
``dask.distributed`` client: a :class:`~distributed.LocalCluster` of one process per core by
default, or the scheduler at ``scheduler_address`` to scale out to a cluster (the workers need
msbs_core and msbs_analysis importable). Parameter draws are made on the caller's side from
``seed``, so a sweep is reproducible whatever the number of workers or the order in which they
finish. The settling times are :func:`msbs_core.settling.settling_time`.

Usage::

    python -m msbs_analysis.sweep --runs 40 --strategies pid geometric feedback_decoupling
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from typing import Dict, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from msbs_core.control import STRATEGIES
from msbs_core.params import load_params, MsbsParams
from msbs_core.settling import settling_time

__all__ = [
    'PERTURBED_PARAMETERS',
    'RunRecord',
    'SwitchRecord',
    'SwitchSweepResult',
    'StabilityCriteria',
    'StrategySummary',
    'SweepError',
    'SweepResult',
    'draw_factors',
    'evaluate_run',
    'format_switch_table',
    'format_table',
    'main',
    'run_sweep',
    'run_switch_sweep',
]

#: The factors of :meth:`MsbsParams.mismatched` a sweep may perturb.
PERTURBED_PARAMETERS = ('mass', 'inertia', 'stiffness', 'current_gain', 'resistance',
                        'inductance')
#: Smallest factor drawn from a normal distribution (factors must stay > 0).
MIN_FACTOR = 0.05

Perturbation = Union[float, Mapping[str, Union[float, Tuple[float, float]]]]


class SweepError(ValueError):
    """A sweep was asked for with invalid arguments (unknown strategy, bad perturbation ...)."""


@dataclasses.dataclass(frozen=True)
class StabilityCriteria:
    """What a stable run is (module docstring); lengths in m, angles in rad, times in s."""

    #: Largest end error allowed over the final window [m].
    final_error_bound: float = 5e-4
    #: Length of the final window [s].
    final_window: float = 0.25
    #: Largest |pitch| allowed at any step [rad].
    pitch_bound: float = math.radians(2.0)
    #: Settling band of the end errors [m]: settling time = first time after which the
    #: largest end error stays inside it.
    settling_band: float = 1e-4


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """Outcome of one run of a sweep."""

    #: Index of the parameter draw (the same plant for every strategy).
    index: int
    strategy: str
    #: Factors applied, name -> factor [-] (see :data:`PERTURBED_PARAMETERS`).
    factors: Mapping[str, float]
    #: Sensor-noise seed of the run.
    seed: int
    stable: bool
    #: Every state finite.
    finite: bool
    #: An end touched a stop.
    contact: bool
    #: Largest |z_e1|, |z_e5| over the final window [m] (inf if not finite).
    final_error: float
    #: Largest |pitch| over the run [rad] (inf if not finite).
    max_pitch: float
    #: Settling time of the end errors into the settling band [s] (inf: not settled).
    settling_time: float
    #: RMS of both end errors over the whole run [m] (inf if not finite).
    rms_error: float
    #: Wall time of the run [s].
    wall_seconds: float


@dataclasses.dataclass(frozen=True)
class StrategySummary:
    """Per-strategy summary of a sweep."""

    strategy: str
    runs: int
    stable: int
    #: Fraction of stable runs [-].
    fraction_stable: float
    #: Medians over all runs of the strategy (inf propagates as inf) [s], [m], [m].
    median_settling_time: float
    median_rms_error: float
    median_final_error: float


class SweepResult(NamedTuple):
    """Table of a sweep: one record per run, one summary per strategy."""

    runs: Tuple[RunRecord, ...]
    summary: Tuple[StrategySummary, ...]
    #: Wall time of the whole sweep [s].
    wall_seconds: float
    #: Number of Dask workers that ran it.
    workers: int
    #: Part of ``wall_seconds`` spent starting or connecting to the cluster [s].
    startup_seconds: float = 0.0
    #: Number of Dask tasks the runs were grouped into.
    tasks: int = 0


def _check_perturbation(perturbation: Perturbation) -> Dict[str, Union[float, Tuple]]:
    if isinstance(perturbation, (int, float)) and not isinstance(perturbation, bool):
        spec = {name: float(perturbation) for name in PERTURBED_PARAMETERS}
    elif isinstance(perturbation, Mapping):
        spec = dict(perturbation)
    else:
        raise SweepError(f'perturbation must be a number or a mapping, got {perturbation!r}')
    unknown = set(spec) - set(PERTURBED_PARAMETERS)
    if unknown:
        raise SweepError(f'unknown perturbed parameter(s) {sorted(unknown)}; '
                         f'allowed: {", ".join(PERTURBED_PARAMETERS)}')
    for name, value in spec.items():
        if isinstance(value, (tuple, list)):
            if len(value) != 2 or not all(math.isfinite(float(v)) for v in value) or \
                    not 0.0 < float(value[0]) <= float(value[1]):
                raise SweepError(f'{name}: a range must be (lo, hi) with 0 < lo <= hi, '
                                 f'got {value!r}')
            spec[name] = (float(value[0]), float(value[1]))
        else:
            value = float(value)
            if not math.isfinite(value) or value < 0.0:
                raise SweepError(f'{name}: relative std must be finite and >= 0, got {value!r}')
            spec[name] = value
    return spec


def draw_factors(perturbation: Perturbation, n_runs: int, seed: int) -> Tuple[Dict, ...]:
    """
    Draw the parameter factors of ``n_runs`` plants.

    Parameters
    ----------
    perturbation : float or mapping
        A relative standard deviation for all six parameters, or a mapping
        parameter -> relative std (factor ``1 + std * N(0, 1)``, at least ``MIN_FACTOR``) or
        parameter -> ``(lo, hi)`` (factor uniform in [lo, hi]). Parameters not named keep 1.
    n_runs : int
        Number of draws.
    seed : int
        Seed of the draws.

    Returns
    -------
    tuple of dict
        One mapping parameter -> factor per run, every parameter of
        :data:`PERTURBED_PARAMETERS` present.

    """
    spec = _check_perturbation(perturbation)
    if int(n_runs) < 1:
        raise SweepError(f'n_runs must be >= 1, got {n_runs!r}')
    rng = np.random.default_rng(int(seed))
    draws = []
    for _ in range(int(n_runs)):
        factors = {}
        for name in PERTURBED_PARAMETERS:       # fixed order: reproducible draws
            value = spec.get(name, 0.0)
            if isinstance(value, tuple):
                factors[name] = float(rng.uniform(*value))
            else:
                factors[name] = max(MIN_FACTOR, 1.0 + value * float(rng.standard_normal()))
        draws.append(factors)
    return tuple(draws)


def evaluate_run(t, truth, z_true, contact, criteria: StabilityCriteria) -> Dict[str, object]:
    """
    Return the stability verdict and metrics of one run's arrays.

    Parameters
    ----------
    t : array_like, shape (N,)
        Step times [s].
    truth : array_like, shape (N, 6)
        Plant states; column 1 is the pitch [rad].
    z_true : array_like, shape (N, 2)
        True end heights [m] (the setpoints are 0).
    contact : array_like of bool, shape (N,)
        Contact with a stop at either end.
    criteria : StabilityCriteria
        Bounds.

    Returns
    -------
    dict
        ``stable, finite, contact, final_error, max_pitch, settling_time, rms_error``.

    """
    t = np.asarray(t, dtype=float)
    truth = np.asarray(truth, dtype=float)
    z_true = np.asarray(z_true, dtype=float)
    contact = np.asarray(contact, dtype=bool)
    if truth.ndim != 2 or truth.shape[1] != 6 or z_true.shape != (t.size, 2) or \
            truth.shape[0] != t.size or contact.shape != (t.size,):
        raise SweepError('evaluate_run: inconsistent array shapes')
    finite = bool(np.all(np.isfinite(truth)) and np.all(np.isfinite(z_true)))
    touched = bool(contact.any())
    if not finite:
        return dict(stable=False, finite=False, contact=touched, final_error=math.inf,
                    max_pitch=math.inf, settling_time=math.inf, rms_error=math.inf)
    err = np.max(np.abs(z_true), axis=1)
    final = err[t >= t[-1] - criteria.final_window]
    final_error = float(final.max())
    max_pitch = float(np.max(np.abs(truth[:, 1])))
    settling = settling_time(t, err, criteria.settling_band, start=0.0)
    stable = (not touched) and final_error < criteria.final_error_bound and \
        max_pitch < criteria.pitch_bound
    return dict(stable=bool(stable), finite=True, contact=touched, final_error=final_error,
                max_pitch=max_pitch, settling_time=settling,
                rms_error=float(np.sqrt(np.mean(z_true ** 2))))


def _run_one(job):
    """Run one sweep job (executed on a Dask worker); return the fields of a RunRecord."""
    from msbs_core.simulation import simulate
    started = time.perf_counter()
    nominal = job['params']
    perturbed = nominal.mismatched(**job['factors'])
    plant, model = (perturbed, nominal) if job['apply_to'] == 'plant' else (nominal, perturbed)
    with np.errstate(all='ignore'):
        result = simulate(plant, strategy=job['strategy'], duration=job['duration'],
                          variant=job['variant'],
                          pitch0_deg=job['pitch0_deg'], z_cm0=job['z_cm0'],
                          controller_params=model, seed=job['seed'])
    verdict = evaluate_run(result.t, result.truth, result.z_true, result.contact,
                           job['criteria'])
    return dict(index=job['index'], strategy=job['strategy'], factors=job['factors'],
                seed=job['seed'], wall_seconds=time.perf_counter() - started, **verdict)


def _run_chunk(jobs):
    """Run several sweep jobs in one Dask task (a run is milliseconds of compiled work)."""
    return [_run_one(job) for job in jobs]


def _chunks(jobs, workers: int, tasks_per_worker: int):
    """Split ``jobs`` into about ``workers * tasks_per_worker`` contiguous groups."""
    count = max(1, min(len(jobs), int(workers) * int(tasks_per_worker)))
    size = -(-len(jobs) // count)
    return [jobs[i:i + size] for i in range(0, len(jobs), size)]


def _median(values: Sequence[float]) -> float:
    values = sorted(values)
    n = len(values)
    if n == 0:
        return math.nan
    mid = values[n // 2] if n % 2 else 0.5 * (values[n // 2 - 1] + values[n // 2])
    return float(mid)


def _summaries(records: Sequence[RunRecord], strategies) -> Tuple[StrategySummary, ...]:
    out = []
    for strategy in strategies:
        mine = [r for r in records if r.strategy == strategy]
        stable = sum(r.stable for r in mine)
        out.append(StrategySummary(
            strategy=strategy, runs=len(mine), stable=stable,
            fraction_stable=stable / len(mine) if mine else math.nan,
            median_settling_time=_median([r.settling_time for r in mine]),
            median_rms_error=_median([r.rms_error for r in mine]),
            median_final_error=_median([r.final_error for r in mine])))
    return tuple(out)


def run_sweep(*, strategies: Sequence[str] = STRATEGIES, n_runs: int = 20,
              perturbation: Perturbation = 0.1, duration: float = 1.0, seed: int = 0,
              apply_to: str = 'plant', variant: str = 'nonlinear', pitch0_deg: float = 0.57,
              z_cm0: float = 0.0,
              criteria: StabilityCriteria = StabilityCriteria(),
              params: Optional[MsbsParams] = None, client=None,
              scheduler_address: Optional[str] = None, n_workers: int = 2,
              tasks_per_worker: int = 4) -> SweepResult:
    """
    Run a robustness sweep: every strategy on ``n_runs`` perturbed plants, in parallel.

    Parameters
    ----------
    strategies : sequence of str
        Strategies to compare (``pid``, ``feedback_decoupling``, ``geometric``).
    n_runs : int
        Number of parameter draws; the sweep runs ``len(strategies) * n_runs`` simulations.
    perturbation : float or mapping
        See :func:`draw_factors` (default: 10 % relative std on all six parameters).
    duration : float
        Simulated time of each run [s].
    seed : int
        Seed of the parameter draws; run i uses sensor-noise seed ``seed + i``.
    apply_to : {'plant', 'controller'}
        Which side gets the perturbed parameters; the other keeps ``params``.
    variant : {'nonlinear', 'linear'}
        Plant variant.
    pitch0_deg, z_cm0 : float
        Initial pitch [deg] and centre-of-mass height [m].
    criteria : StabilityCriteria
        What a stable run is.
    params : MsbsParams, optional
        Nominal parameters (default: msbs_core's YAML).
    client : distributed.Client, optional
        Client to run on (left open). Default: connect to ``scheduler_address``, or start a
        LocalCluster of ``n_workers`` single-threaded worker processes (closed at the end).
    scheduler_address : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    n_workers : int
        Workers of the default LocalCluster.
    tasks_per_worker : int
        The runs are grouped into about this many Dask tasks per worker (>= 1): one compiled
        run takes milliseconds, less than Dask's own cost per task, so one task per run would
        leave the workers waiting on the scheduler.

    Returns
    -------
    SweepResult
        Records sorted by (strategy order, index) and one summary per strategy.

    Raises
    ------
    SweepError
        On an unknown strategy, a bad perturbation, ``apply_to`` or duration.

    """
    strategies = tuple(strategies)
    bad = [s for s in strategies if s not in STRATEGIES]
    if bad or not strategies:
        raise SweepError(f'unknown strategies {bad}; allowed: {", ".join(STRATEGIES)}')
    if apply_to not in ('plant', 'controller'):
        raise SweepError(f"apply_to must be 'plant' or 'controller', got {apply_to!r}")
    if variant not in ('nonlinear', 'linear'):
        raise SweepError(f"variant must be 'nonlinear' or 'linear', got {variant!r}")
    if not (math.isfinite(float(duration)) and float(duration) > 0.0):
        raise SweepError(f'duration must be a positive number of seconds, got {duration!r}')
    if int(tasks_per_worker) != tasks_per_worker or tasks_per_worker < 1:
        raise SweepError(f'tasks_per_worker must be an integer >= 1, got {tasks_per_worker!r}')
    params = load_params() if params is None else params
    draws = draw_factors(perturbation, n_runs, seed)
    jobs = [dict(index=i, strategy=s, factors=f, seed=int(seed) + i, params=params,
                 apply_to=apply_to, variant=variant, duration=float(duration),
                 pitch0_deg=float(pitch0_deg), z_cm0=float(z_cm0), criteria=criteria)
            for s in strategies for i, f in enumerate(draws)]
    started = time.perf_counter()
    rows, workers, startup, tasks = _map_jobs(jobs, _run_chunk, client, scheduler_address,
                                              n_workers, tasks_per_worker)
    order = {s: k for k, s in enumerate(strategies)}
    records = tuple(sorted((RunRecord(**row) for row in rows),
                           key=lambda r: (order[r.strategy], r.index)))
    return SweepResult(runs=records, summary=_summaries(records, strategies),
                       wall_seconds=time.perf_counter() - started, workers=workers,
                       startup_seconds=startup, tasks=tasks)


def _map_jobs(jobs, chunk_fn, client, scheduler_address, n_workers, tasks_per_worker):
    """Run ``chunk_fn`` over chunks of ``jobs`` on Dask; return (rows, workers, startup, tasks)."""
    started = time.perf_counter()
    owned = []
    try:
        if client is None:
            from distributed import Client, LocalCluster
            if scheduler_address:
                client = Client(scheduler_address)
            else:
                cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1,
                                       processes=True, dashboard_address=None)
                owned.append(cluster)
                client = Client(cluster)
            owned.insert(0, client)
        startup = time.perf_counter() - started
        workers = len(client.scheduler_info().get('workers', {})) or 1
        chunks = _chunks(jobs, workers, tasks_per_worker)
        futures = client.map(chunk_fn, chunks, pure=False)
        rows = [row for chunk in client.gather(futures) for row in chunk]
    finally:
        for item in owned:
            item.close()
    return rows, workers, startup, len(chunks)


@dataclasses.dataclass(frozen=True)
class SwitchRecord:
    """Outcome of one live switch out of the pid limit cycle (:func:`run_switch_sweep`)."""

    index: int
    #: Strategy switched to.
    target: str
    #: Time of the switch request [s].
    t_switch: float
    #: Largest |pitch| over the 0.1 s before the request [rad] (the limit cycle ran).
    pitch_before: float
    #: An end touched a stop after the request.
    contact: bool
    #: Largest |pitch| after the request [rad].
    max_pitch_after: float
    #: Time from the request until both ends stay within ``band`` of the setpoint [s]
    #: (inf: not by the end of the run).
    settling_time: float
    #: Strategy running at the end of the run.
    final_strategy: str


class SwitchSweepResult(NamedTuple):
    """Records of a switch sweep and its wall time."""

    runs: Tuple[SwitchRecord, ...]
    wall_seconds: float
    workers: int


def _run_switch_one(job):
    from msbs_core.simulation import simulate
    t_switch = job['t_switch']
    result = simulate(job['params'], strategy='pid', duration=t_switch + job['after'],
                      pitch0_deg=job['pitch0_deg'], seed=job['seed'],
                      switch_at=[(t_switch, job['target'])])
    k = int(np.searchsorted(result.t, t_switch - 1e-12))
    pitch = np.abs(result.truth[:, 1])
    err = np.max(np.abs(result.z_true - np.asarray(job['setpoints'])), axis=1)
    settling = settling_time(result.t[k:], err[k:], job['band'], start=t_switch)
    before = pitch[max(0, k - int(round(0.1 / (result.t[1] - result.t[0])))):k]
    return dict(index=job['index'], target=job['target'], t_switch=t_switch,
                pitch_before=float(before.max()) if before.size else 0.0,
                contact=bool(result.contact[k:].any()),
                max_pitch_after=float(pitch[k:].max()), settling_time=settling,
                final_strategy=str(result.strategy[-1]))


def _run_switch_chunk(jobs):
    return [_run_switch_one(job) for job in jobs]


def run_switch_sweep(*, n_runs: int = 200, targets: Sequence[str] = ('geometric',
                                                                     'feedback_decoupling'),
                     window: Tuple[float, float] = (1.0, 2.0), after: float = 0.4,
                     pitch0_deg: float = 0.57, seed: int = 0, band: float = 5e-5,
                     params: Optional[MsbsParams] = None, client=None,
                     scheduler_address: Optional[str] = None, n_workers: int = 2,
                     tasks_per_worker: int = 4) -> SwitchSweepResult:
    """
    Switch live out of the pid limit cycle at random instants: ``n_runs`` runs in all.

    Each run starts pid from ``pitch0_deg`` (the anti-phase limit cycle establishes itself
    within the first second), requests a switch to one of ``targets`` (alternating) at a time
    drawn uniformly from ``window`` [s] with ``seed``, and runs ``after`` seconds more.

    Returns
    -------
    SwitchSweepResult
        One :class:`SwitchRecord` per run, sorted by index.

    """
    targets = tuple(targets)
    bad = [s for s in targets if s not in STRATEGIES]
    if bad or not targets:
        raise SweepError(f'unknown strategies {bad}; allowed: {", ".join(STRATEGIES)}')
    if int(n_runs) < 1:
        raise SweepError(f'n_runs must be >= 1, got {n_runs!r}')
    params = load_params() if params is None else params
    rng = np.random.default_rng(int(seed))
    times = rng.uniform(float(window[0]), float(window[1]), int(n_runs))
    jobs = [dict(index=i, target=targets[i % len(targets)], t_switch=float(t),
                 params=params, after=float(after), pitch0_deg=float(pitch0_deg),
                 seed=int(seed) + i, band=float(band), setpoints=(0.0, 0.0))
            for i, t in enumerate(times)]
    started = time.perf_counter()
    rows, workers, _, _ = _map_jobs(jobs, _run_switch_chunk, client, scheduler_address,
                                    n_workers, tasks_per_worker)
    records = tuple(sorted((SwitchRecord(**row) for row in rows), key=lambda r: r.index))
    return SwitchSweepResult(records, time.perf_counter() - started, workers)


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return 'inf' if math.isinf(value) else f'{value * scale:.{digits}f}'


def format_table(result: SweepResult, *, runs: bool = True) -> str:
    """Return the sweep as Markdown: the per-run table (optional) and the summary."""
    lines = []
    if runs:
        lines += ['| strategy | run | ' + ' | '.join(PERTURBED_PARAMETERS)
                  + ' | stable | contact | final err [mm] | max pitch [deg] | settling [s] '
                  '| RMS err [mm] |',
                  '|' + '---|' * (len(PERTURBED_PARAMETERS) + 8)]
        for r in result.runs:
            lines.append(
                f'| {r.strategy} | {r.index} | '
                + ' | '.join(f'{r.factors[p]:.3f}' for p in PERTURBED_PARAMETERS)
                + f' | {"yes" if r.stable else "no"} | {"yes" if r.contact else "no"} | '
                f'{_fmt(r.final_error, 1e3)} | {_fmt(math.degrees(r.max_pitch), 1, 3)} | '
                f'{_fmt(r.settling_time)} | {_fmt(r.rms_error, 1e3)} |')
        lines.append('')
    lines += ['| strategy | runs | stable | fraction stable | median settling [s] | '
              'median RMS err [mm] | median final err [mm] |', '|' + '---|' * 7]
    for s in result.summary:
        lines.append(f'| {s.strategy} | {s.runs} | {s.stable} | {s.fraction_stable:.2f} | '
                     f'{_fmt(s.median_settling_time)} | {_fmt(s.median_rms_error, 1e3)} | '
                     f'{_fmt(s.median_final_error, 1e3)} |')
    return '\n'.join(lines)


def format_switch_table(result: SwitchSweepResult, *, runs: bool = True) -> str:
    """Return a switch sweep as Markdown: per run (optional), then per target."""
    lines = []
    if runs:
        lines += ['| run | target | request [s] | pitch before [deg] | contact | '
                  'max pitch after [deg] | within 50 um after [s] | final |', '|' + '---|' * 8]
        for r in result.runs:
            lines.append(f'| {r.index} | {r.target} | {r.t_switch:.4f} | '
                         f'{math.degrees(r.pitch_before):.3f} | {"yes" if r.contact else "no"} '
                         f'| {math.degrees(r.max_pitch_after):.3f} | {_fmt(r.settling_time)} '
                         f'| {r.final_strategy} |')
        lines.append('')
    lines += ['| target | runs | with contact | worst max pitch after [deg] | '
              'worst time to 50 um [s] | median time to 50 um [s] |', '|' + '---|' * 6]
    for target in sorted({r.target for r in result.runs}):
        mine = [r for r in result.runs if r.target == target]
        lines.append(f'| {target} | {len(mine)} | {sum(r.contact for r in mine)} | '
                     f'{max(math.degrees(r.max_pitch_after) for r in mine):.3f} | '
                     f'{_fmt(max(r.settling_time for r in mine))} | '
                     f'{_fmt(_median([r.settling_time for r in mine]))} |')
    lines.append(f'\n{len(result.runs)} runs on {result.workers} worker(s) in '
                 f'{result.wall_seconds:.1f} s wall')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Run a sweep from the command line and print its table."""
    parser = argparse.ArgumentParser(prog='python -m msbs_analysis.sweep',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=20, help='parameter draws')
    parser.add_argument('--strategies', nargs='+', default=list(STRATEGIES))
    parser.add_argument('--std', type=float, default=0.1,
                        help='relative std of every perturbed parameter')
    parser.add_argument('--duration', type=float, default=1.0, help='simulated s per run')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--apply-to', choices=('plant', 'controller'), default='plant')
    parser.add_argument('--variant', choices=('nonlinear', 'linear'), default='nonlinear')
    parser.add_argument('--workers', type=int, default=2, help='LocalCluster workers')
    parser.add_argument('--scheduler', default=None, help='Dask scheduler address')
    parser.add_argument('--summary-only', action='store_true')
    parser.add_argument('--switches', type=int, default=0, metavar='N',
                        help='instead: N live switches at random instants of the pid limit '
                             'cycle, alternately into geometric and feedback_decoupling')
    args = parser.parse_args(argv)
    if args.switches:
        result = run_switch_sweep(n_runs=args.switches, seed=args.seed,
                                  scheduler_address=args.scheduler, n_workers=args.workers)
        print(format_switch_table(result, runs=not args.summary_only))
        return 0
    try:
        result = run_sweep(strategies=args.strategies, n_runs=args.runs, perturbation=args.std,
                           duration=args.duration, seed=args.seed, apply_to=args.apply_to,
                           variant=args.variant,
                           scheduler_address=args.scheduler, n_workers=args.workers)
    except SweepError as exc:
        print(f'sweep: error: {exc}', file=sys.stderr)
        return 2
    print(format_table(result, runs=not args.summary_only))
    n = len(result.runs)
    compute = result.wall_seconds - result.startup_seconds
    print(f'\n{n} runs of {args.duration} s on {result.workers} worker(s) in '
          f'{result.wall_seconds:.1f} s wall ({n / result.wall_seconds:.2f} runs/s, '
          f'{n * args.duration / result.wall_seconds:.2f} simulated s per wall s); '
          f'without the {result.startup_seconds:.1f} s cluster start, {result.tasks} tasks: '
          f'{n / compute:.2f} runs/s, {n * args.duration / compute:.2f} simulated s per wall s')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Sweeps through Dask: table shape, stability verdicts, reproducible draws, random switches."""

import math

import numpy as np
import pytest

from msbs_analysis.sweep import (
    draw_factors, evaluate_run, format_table, PERTURBED_PARAMETERS, run_sweep,
    run_switch_sweep, StabilityCriteria, SweepError)
from msbs_core.params import load_params
from msbs_core.simulation import simulate

distributed = pytest.importorskip('distributed')

PARAMS = load_params()


@pytest.fixture(scope='module')
def client():
    """In-process Dask cluster (threads): no worker start-up cost, still the Dask code path."""
    cluster = distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                       dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _arrays(n=400, z=0.0, pitch=0.0, contact=False):
    t = np.arange(n) * 5e-4
    truth = np.zeros((n, 6))
    truth[:, 1] = pitch
    z_true = np.full((n, 2), z, dtype=float)
    return t, truth, z_true, np.full(n, contact)


def test_sweep_table_has_one_record_per_strategy_and_draw_on_the_same_plants(client):
    result = run_sweep(strategies=['geometric', 'pid'], n_runs=2, perturbation=0.05,
                       duration=0.05, seed=3, client=client, params=PARAMS)
    assert [(r.strategy, r.index) for r in result.runs] == [
        ('geometric', 0), ('geometric', 1), ('pid', 0), ('pid', 1)]
    # run i of every strategy sees the same plant and the same sensor seed
    assert result.runs[0].factors == result.runs[2].factors
    assert result.runs[1].seed == result.runs[3].seed == 4
    assert [s.strategy for s in result.summary] == ['geometric', 'pid']
    assert all(s.runs == 2 for s in result.summary)
    # each record is the run it names: the same plant and seed simulated here, outside Dask,
    # give its RMS end error (computed here from the end heights)
    for r in result.runs:
        assert r.finite
        direct = simulate(PARAMS.mismatched(**r.factors), strategy=r.strategy, duration=0.05,
                          pitch0_deg=0.57, controller_params=PARAMS, seed=r.seed)
        assert r.rms_error == pytest.approx(np.sqrt(np.mean(direct.z_true ** 2)), rel=1e-12)
        assert 0.0 < r.wall_seconds <= result.wall_seconds
    table = format_table(result)
    assert '| geometric | 0 |' in table and 'fraction stable' in table


def test_same_seed_reproduces_the_sweep_and_another_seed_changes_the_plants(client):
    kwargs = dict(strategies=['feedback_decoupling'], n_runs=2, perturbation=0.1,
                  duration=0.03, client=client, params=PARAMS)
    a = run_sweep(seed=11, **kwargs)
    b = run_sweep(seed=11, **kwargs)
    c = run_sweep(seed=12, **kwargs)
    strip = [(r.factors, r.rms_error, r.final_error, r.settling_time) for r in a.runs]
    assert strip == [(r.factors, r.rms_error, r.final_error, r.settling_time) for r in b.runs]
    assert [r.factors for r in c.runs] != [r.factors for r in a.runs]


def test_a_plant_with_too_little_current_gain_falls_on_its_stops_and_is_unstable(client):
    result = run_sweep(strategies=['geometric'], n_runs=1,
                       perturbation={'current_gain': (0.4, 0.4)}, duration=0.3, seed=0,
                       client=client, params=PARAMS)
    run = result.runs[0]
    assert run.factors['current_gain'] == pytest.approx(0.4)
    assert run.contact and not run.stable
    assert result.summary[0].fraction_stable == 0.0


def test_nominal_geometric_run_is_stable_and_settles(client):
    run = run_sweep(strategies=['geometric'], n_runs=1, perturbation=0.0, duration=0.6,
                    seed=1, params=PARAMS, client=client).runs[0]
    assert all(run.factors[p] == 1.0 for p in PERTURBED_PARAMETERS)
    assert run.stable and not run.contact
    assert 0.0 < run.settling_time < 0.5
    assert run.final_error < 1e-4


def test_stops_nan_or_a_large_final_error_make_a_run_unstable():
    crit = StabilityCriteria(final_error_bound=1e-3, final_window=0.05,
                             pitch_bound=math.radians(2.0), settling_band=1e-4)
    assert evaluate_run(*_arrays(z=2e-5), crit)['stable']
    assert not evaluate_run(*_arrays(z=2e-5, contact=True), crit)['stable']
    assert not evaluate_run(*_arrays(z=2e-3), crit)['stable']
    assert not evaluate_run(*_arrays(z=2e-5, pitch=math.radians(3.0)), crit)['stable']
    t, truth, z, contact = _arrays(z=2e-5)
    truth[10, 0] = np.nan
    verdict = evaluate_run(t, truth, z, contact, crit)
    assert not verdict['stable'] and not verdict['finite'] and verdict['rms_error'] == math.inf


def test_settling_time_is_the_first_time_the_error_stays_inside_the_band():
    crit = StabilityCriteria(settling_band=1e-4)
    t, truth, z, contact = _arrays(n=100)
    z[:40] = 5e-4
    z[60] = 2e-4
    assert evaluate_run(t, truth, z, contact, crit)['settling_time'] == pytest.approx(t[61])
    z[-1] = 2e-4
    assert evaluate_run(t, truth, z, contact, crit)['settling_time'] == math.inf


def test_draws_follow_the_perturbation_spec():
    draws = draw_factors({'mass': (0.9, 1.1), 'inductance': 0.2}, 200, seed=5)
    mass = np.array([d['mass'] for d in draws])
    ind = np.array([d['inductance'] for d in draws])
    assert np.all((mass >= 0.9) & (mass <= 1.1))
    assert abs(np.std(ind) - 0.2) < 0.04 and np.all(ind > 0.0)
    assert all(d['resistance'] == 1.0 for d in draws)
    assert draw_factors(0.1, 3, seed=5) == draw_factors(0.1, 3, seed=5)


@pytest.mark.parametrize('kwargs', [
    dict(strategies=['bang_bang']),
    dict(perturbation={'viscosity': 0.1}),
    dict(perturbation={'mass': (1.2, 0.8)}),
    dict(perturbation=-0.1),
    dict(apply_to='sensor'),
    dict(duration=0.0),
])
def test_invalid_sweep_arguments_are_refused_before_any_run(kwargs):
    with pytest.raises(SweepError):
        run_sweep(n_runs=1, client=object(), **kwargs)


def test_runs_are_grouped_into_a_few_tasks_per_worker_without_losing_or_reordering_any():
    from msbs_analysis.sweep import _chunks
    jobs = list(range(61))
    chunks = _chunks(jobs, workers=2, tasks_per_worker=4)
    assert len(chunks) == 8
    assert [job for chunk in chunks for job in chunk] == jobs
    assert _chunks(jobs[:3], workers=2, tasks_per_worker=4) == [[0], [1], [2]]
    with pytest.raises(SweepError, match='tasks_per_worker'):
        run_sweep(n_runs=1, duration=0.01, tasks_per_worker=0)


def test_two_hundred_switches_at_random_instants_never_touch_a_stop(client):
    # about 25 s of compiled runs: always run
    result = run_switch_sweep(n_runs=200, seed=0, client=client, params=PARAMS)
    assert len(result.runs) == 200
    assert {r.target for r in result.runs} == {'geometric', 'feedback_decoupling'}
    assert all(r.pitch_before > math.radians(0.1) for r in result.runs)   # in the cycle
    assert not [r for r in result.runs if r.contact]
    # peak pitch after a switch below the paper's initial offset of 0.57 deg
    assert all(r.max_pitch_after < math.radians(0.57) for r in result.runs)
    assert all(r.final_strategy == r.target for r in result.runs)
    # and both ends within 50 um of the set-points within 0.3 s of the request, for good
    assert all(r.settling_time <= 0.3 for r in result.runs)

"""The report's loop-margins section: table equal to python-control's margin, Bode plot, pid."""

import json
import math
from pathlib import Path
import sys

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

control = pytest.importorskip('control')
params_module = pytest.importorskip('msbs_core.params')

import synthetic_bag as syn  # noqa: E402
from msbs_analysis.cli import main  # noqa: E402
from msbs_analysis.loop_margins import MarginsConfig, pid_oscillations  # noqa: E402
from msbs_analysis.evaluate import run_metrics  # noqa: E402
from msbs_analysis.report import write_report  # noqa: E402
from msbs_analysis.run import load_run  # noqa: E402


@pytest.fixture(scope='module')
def params():
    return params_module.load_params()


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return syn.write_synthetic_bag(tmp_path_factory.mktemp('bags') / 'synthetic')


@pytest.fixture(scope='module')
def report(bag, params, tmp_path_factory):
    out = tmp_path_factory.mktemp('report')
    write_report([load_run(bag)], out, margins=MarginsConfig(params))
    return out


def _pid_pitch_loop(params):
    """Loop at the pitch-mode current demand from the mode's own model (state space)."""
    from msbs_core.control.gains import default_gains
    from msbs_core.linearization import analytic_linear_model
    g = default_gains()
    dt = params.timing.control_period
    lin = analytic_linear_model(params)
    b, a = lin.A[1, 2] - lin.A[1, 5], lin.A[1, 0] - lin.A[1, 3]
    coil_l, coil_r = params.coils.inductance_front, params.coils.resistance_front
    plant = control.c2d(control.ss([[0, 1, 0], [a, 0, b], [0, 0, -coil_r / coil_l]],
                                   [[0], [0], [1 / coil_l]], [[1, 0, 0], [0, 0, 1]], 0),
                        dt, 'zoh')
    z = control.tf([1.0, 0.0], [1.0], dt)
    delay = control.tf2ss(1 / z)                     # one sample of sensor latency
    w_c = 2 * math.pi * g.current_loop.bandwidth
    current_pi = control.tf2ss(coil_l * w_c + coil_r * w_c * dt / (z - 1))
    p = g.pid
    pid = control.tf2ss(p.kp + p.ki * dt / (z - 1) + p.kd * p.n * (z - 1) / (
        (1 + p.n * dt) * z - 1))
    return pid * delay * plant[0, 0] * control.feedback(current_pi, delay * plant[1, 0])


def test_report_margins_table_agrees_with_python_control_margin(report, params):
    rows = json.loads((report / 'margins.json').read_text())['rows']
    assert len(rows) == 10                      # 3 strategies x 2 modes, pid/geometric twice
    row = next(r for r in rows if (r['strategy'], r['mode'], r['break_point'])
               == ('pid', 'pitch', 'demand'))
    loop = _pid_pitch_loop(params)
    omega = np.logspace(-2, math.log10(0.999 * math.pi / loop.dt), 6000)
    gm, pm, wcg, wcp = control.margin(control.FRD(loop, omega, smooth=True))
    assert row['phase_margin'] == pytest.approx(pm, rel=0.01)
    assert row['gain_crossover'] == pytest.approx(wcp, rel=0.01)
    assert row['gain_margin'] == pytest.approx(gm, rel=0.01)
    assert row['phase_crossover'] == pytest.approx(wcg, rel=0.01)
    text = (report / 'report.md').read_text()
    assert f'| pid | pitch | demand | {20 * math.log10(gm):.2f} |' in text
    assert f'| {pm:.2f} |' in text


def test_report_shows_the_bode_plot_and_explains_the_pid_pitch_instability(report):
    text = (report / 'report.md').read_text()
    assert '## Loop margins per mode' in text
    assert (report / 'figures' / 'loop_margins_bode.png').stat().st_size > 10000
    assert '![loop_margins_bode](figures/loop_margins_bode.png)' in text
    why = text.split('### Why the per-end pid oscillates')[1].split('###')[0]
    assert 'pitch (anti-phase) loop is unstable' in why and 'heave loop is stable' in why


def test_measured_pid_oscillation_is_compared_with_the_predicted_instability(
        bag, report, params):
    run = load_run(bag)
    measured = pid_oscillations([run], run_metrics(run), v_max=params.coils.v_max)
    assert len(measured) == 1
    assert measured[0]['frequency'] == pytest.approx(syn.FREQUENCY, abs=0.5)
    # the synthetic currents are 5 A + 100 A/m z_front and 5.1 A - 100 A/m z_rear: with the
    # ends in anti-phase (I_f - I_r) / 2 is constant, no current at 200 Hz
    assert measured[0]['current_amplitude'] < 1e-9
    rows = json.loads((report / 'margins.json').read_text())['rows']
    linear = next(r for r in rows if (r['strategy'], r['mode'], r['break_point'])
                  == ('pid', 'pitch', 'demand'))['dominant_frequency']
    text = (report / 'report.md').read_text()
    section = text.split('### Predicted vs measured pid oscillation')[1]
    assert f'| synthetic | 0 | {measured[0]["frequency"]:.2f} | {linear:.1f} |' in section
    assert 'is not the linear instability' in section      # 200 Hz vs about 74 Hz
    assert 'saturation does not explain it either' in section   # never at the limit


def test_cli_margins_flag_adds_the_section(bag, tmp_path, capsys):
    assert main([str(bag), '--out', str(tmp_path), '--margins', '--no-plots']) == 0
    assert '## Loop margins per mode' in (tmp_path / 'report.md').read_text()
    assert not (tmp_path / 'figures' / 'loop_margins_bode.png').exists()


def test_a_report_written_by_two_processes_equals_the_one_written_by_one(
        bag, params, report, tmp_path):
    # the fixture's report is written in one process, one figure after another
    out = tmp_path / 'two'
    written = write_report([load_run(bag)], out, margins=MarginsConfig(params), jobs=2)
    assert written.path.read_text() == (report / 'report.md').read_text()
    for table in ('metrics.json', 'margins.json'):
        assert (out / table).read_text() == (report / table).read_text()
    names = sorted(p.name for p in (report / 'figures').iterdir())
    assert sorted(p.name for p in written.figures) == names
    assert sorted(p.name for p in (out / 'figures').iterdir()) == names
    assert all(p.stat().st_size > 0 for p in written.figures)


def test_a_report_whose_runs_were_added_early_and_out_of_order_equals_the_one_in_one_go(
        bag, params, tmp_path):
    # make demo: the margins start first, each run's work as its bag closes, in the order
    # the scenarios finish, in processes of lower priority; the report is write_report's
    from msbs_analysis.report import balance_config_from_params, ReportWork
    other = syn.write_synthetic_bag(tmp_path / 'bags' / 'other', scenario='other')
    runs = [load_run(bag), load_run(other)]
    options = dict(margins=MarginsConfig(params), balance=balance_config_from_params(params))
    once = write_report(runs, tmp_path / 'once', **options)
    with ReportWork(tmp_path / 'steps', jobs=2, nice=5, **options) as work:
        work.add_run(runs[1])
        work.add_run(runs[0])
        work.add_run(runs[1])                    # a second add changes nothing
        steps = work.write(runs)
    assert steps.path.read_text() == once.path.read_text()
    for table in ('metrics.json', 'margins.json', 'balance.json'):
        assert (tmp_path / 'steps' / table).read_text() == (tmp_path / 'once' / table).read_text()
    assert sorted(p.name for p in steps.figures) == sorted(p.name for p in once.figures)


def test_report_processes_run_at_the_lower_priority_asked_for():
    import os
    from msbs_analysis.executors import report_executor
    pool = report_executor(2, nice=7)
    try:
        assert pool.submit(os.nice, 0).result() == os.nice(0) + 7
    finally:
        pool.shutdown()

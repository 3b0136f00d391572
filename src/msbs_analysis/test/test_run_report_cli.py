"""A synthetic bag loads, segments, measures, reports and runs through the CLI as designed."""

from pathlib import Path
import sys

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

import synthetic_bag as syn  # noqa: E402
from msbs_analysis.claims import ClaimError, evaluate_claims, load_claims  # noqa: E402
from msbs_analysis.cli import main  # noqa: E402
from msbs_analysis.evaluate import run_metrics  # noqa: E402
from msbs_analysis.report import BalanceConfig, write_report  # noqa: E402
from msbs_analysis.run import BagReadError, load_run  # noqa: E402
from msbs_analysis.segments import split_segments  # noqa: E402


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return syn.write_synthetic_bag(tmp_path_factory.mktemp('bags') / 'synthetic')


@pytest.fixture(scope='module')
def run(bag):
    return load_run(bag)


@pytest.fixture(scope='module')
def rows(run):
    return run_metrics(run)


def test_load_run_reads_every_topic_and_the_custom_metadata(run):
    n = int(round(syn.T_END / syn.DT)) + 1
    assert len(run.truth) == len(run.measurement) == len(run.command) == len(run.status) == n
    assert run.clock.size == n
    # every custom_data entry the writer set, read back through rosbags (bag_custom_data)
    assert {k: run.metadata[k] for k in ('scenario', 'git_commit', 'seed')} == \
        {'scenario': 'synthetic', 'git_commit': 'test', 'seed': '1'}
    assert run.truth['variant'][0] == 'nonlinear'
    assert run.status['state_estimate'].shape == (n, 6)
    np.testing.assert_allclose(run.truth.t[:3], [0.0, syn.DT, 2 * syn.DT])


def test_segments_split_at_the_strategy_switch(run):
    assert [(s.t, s.previous, s.strategy) for s in run.switches] == [
        (pytest.approx(syn.T_SWITCH), 'pid', 'geometric')]
    segs = split_segments(run)
    assert [s.strategy for s in segs] == ['pid', 'geometric']
    assert segs[0].t_end == pytest.approx(syn.T_SWITCH)
    assert segs[1].t_end == pytest.approx(syn.T_END)


def test_pid_segment_shows_the_200_hz_antiphase_oscillation(rows):
    pid = rows[0]
    assert pid['vibration_frequency_front'] == pytest.approx(syn.FREQUENCY, abs=0.5)
    assert pid['vibration_amplitude_front'] == pytest.approx(syn.AMPLITUDE, rel=0.01)
    assert pid['phase_difference'] == pytest.approx(180.0, abs=1.0)
    assert pid['antiphase_index'] == pytest.approx(1.0, abs=1e-3)
    assert pid['steady_state_error_front'] == pytest.approx(syn.OFFSET, abs=1e-5)
    assert pid['sustain_ratio_front'] == pytest.approx(1.0, abs=0.01)
    t, z_front, _, _, _ = syn.signals()
    expected = np.max(5.0 + 100.0 * z_front[t < syn.T_SWITCH])  # current law of the bag
    assert pid['peak_current_front'] == pytest.approx(expected, rel=1e-12)


def test_geometric_segment_settles_in_phase_without_vibration(rows):
    geo = rows[1]
    assert not geo['vibrating_front'] and not geo['vibrating_rear']
    assert geo['vibration_frequency_front'] == 0.0
    assert np.isnan(geo['phase_difference'])
    assert geo['antiphase_index_segment'] == pytest.approx(0.0, abs=1e-9)
    assert geo['settling_time_front'] == pytest.approx(syn.TAU * np.log(50), abs=2 * syn.DT)
    assert geo['pitch_overshoot'] == pytest.approx(0.0, abs=1e-3)
    assert geo['pitch_settling_time'] == pytest.approx(syn.TAU * np.log(50), abs=2 * syn.DT)
    assert geo['pitch_initial_deg'] == pytest.approx(np.degrees(syn.PITCH_START), rel=1e-6)


def test_report_writes_markdown_tables_figures_and_claims(tmp_path, run):
    claims_file = tmp_path / 'claims.yaml'
    claims_file.write_text(
        'claims:\n'
        '  - {id: f, source: Table 2, claim: vibration frequency, paper: 200, unit: Hz,\n'
        '     scenario: synthetic, strategy: pid, metric: vibration_frequency_front,\n'
        '     min: 180, max: 220}\n'
        '  - {id: g, claim: no vibration, paper: 0, scenario: synthetic,\n'
        '     strategy: geometric, metric: vibration_frequency_front, max: 0.5}\n'
        '  - {id: h, claim: absent, paper: 1, scenario: other, metric: peak_front}\n')
    claims = load_claims(claims_file)

    def force(z_f, z_r, i_f, i_r):
        return 2.0 * np.asarray(i_f), 2.0 * np.asarray(i_r)

    report = write_report([run], tmp_path / 'out', claims=claims, balance=BalanceConfig(
        mass=1.2, inertia=0.02, magnet_length=syn.LENGTH, force_fn=force))
    text = report.path.read_text()
    verdicts = [r.verdict for r in report.claims]
    assert verdicts == ['within bounds', 'within bounds', 'not measured']
    assert '| Table 2 | vibration frequency | 200 |' in text
    for name in ('metrics.csv', 'metrics.json', 'balance.csv'):
        assert (tmp_path / 'out' / name).is_file()
    names = sorted(p.name for p in report.figures)
    assert names == ['synthetic_balance.png', 'synthetic_centroid.png', 'synthetic_ends.png',
                     'synthetic_pitch.png', 'synthetic_spectra.png']
    for p in report.figures:
        assert p.stat().st_size > 10_000
        assert f'figures/{p.name}' in text
    assert len(report.balance_rows) == 2


def test_malformed_claims_file_is_a_claim_error(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('claims:\n  - {id: x, claim: y}\n')
    with pytest.raises(ClaimError, match='lacks'):
        load_claims(bad)
    assert evaluate_claims([], []) == []


def test_cli_prints_the_summary_and_writes_the_report(tmp_path, bag, capsys):
    assert main([str(bag), '--out', str(tmp_path / 'r'), '--no-plots']) == 0
    out = capsys.readouterr().out
    assert 'geometric' in out and 'pid' in out
    assert (tmp_path / 'r' / 'report.md').is_file()


def test_cli_exits_2_with_a_message_for_a_missing_bag(tmp_path, capsys):
    assert main([str(tmp_path / 'nope'), '--out', str(tmp_path / 'r')]) == 2
    assert 'not a rosbag2 bag directory' in capsys.readouterr().err


def test_cli_exits_2_for_a_corrupt_bag(tmp_path, bag, capsys):
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text((bag / 'metadata.yaml').read_text())
    mcap = next(bag.glob('*.mcap'))
    (broken / mcap.name).write_bytes(mcap.read_bytes()[:5000])
    assert main([str(broken), '--out', str(tmp_path / 'r')]) == 2
    assert 'cannot read bag' in capsys.readouterr().err
    with pytest.raises(BagReadError):
        load_run(broken)


def test_run_without_status_is_one_unknown_segment(tmp_path):
    run = load_run(syn.write_synthetic_bag(tmp_path / 'nostatus', drop_status=True))
    assert [s.strategy for s in split_segments(run)] == ['unknown']

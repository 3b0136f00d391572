"""The README's Performance table is the block `make bench` generates from its results JSON."""

import json
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))

import performance_table as pt  # noqa: E402

#: A results JSON as run_all.py writes it (only the entries the short table reads).
RESULTS = {
    'mode': 'full', 'cpus': 2,
    'lockstep': {'graph': {'duration': 10.0, 'real_time_factor': 0.371,
                           'wall_per_step_s': 0.001347},
                 'floor': {'wall_per_step_s': 0.000907}, 'ratio_to_floor': 1.4851},
    'realtime': {'realtime_priority': 0, 'control_period': 0.0005, 'missed_fraction': 0.6316,
                 'stale_command_fraction': 0.0123,
                 'latency_p99_s': 0.011747, 'contact_fraction': 0.5288},
    'realtime_fifo': {'realtime_priority': 20, 'control_period': 0.0005,
                      'missed_fraction': 0.3132, 'latency_p99_s': 0.010669,
                      'contact_fraction': 0.0384},
    'realtime_fifo_1khz': {'realtime_priority': 20, 'control_period': 0.001,
                           'missed_fraction': 0.0762, 'latency_p99_s': 0.001653,
                           'contact_fraction': 0.0},
    'offline': {
        'single_run': {
            'geometric, compiled loop': {'duration': 2.0, 'engine': 'compiled',
                                         'real_time_factor': 80.3},
            'pid, compiled loop': {'duration': 2.0, 'engine': 'compiled',
                                   'real_time_factor': 88.2},
            'feedback_decoupling, compiled loop': {'duration': 2.0, 'engine': 'compiled',
                                                   'real_time_factor': 92.4},
            'geometric, python loop': {'duration': 2.0, 'engine': 'python',
                                       'real_time_factor': 9.47}},
        'batch': {'runs': 600, 'duration': 1.0, 'workers': 2, 'simulated_s_per_wall_s': 117.3,
                  'runs_per_s': 117.3}},
    'analysis': {'bag_seconds': 60.0, 'bag_mib': 110.2,
                 'with_plots': {'total_s': 1.58, 'peak_rss_mib': 378.4}},
    'memory': {'run': {'duration': 600.0}, 'rss': {
        'plant': {'peak_mib': 208.9, 'second_half_slope_mib_per_sim_min': 0.004},
        'sensor': {'peak_mib': 195.6, 'second_half_slope_mib_per_sim_min': -0.002},
        'controller': {'peak_mib': 211.3, 'second_half_slope_mib_per_sim_min': -0.001},
        'recorder': {'peak_mib': 82.3, 'second_half_slope_mib_per_sim_min': 0.16}}},
    'demo': {'wall_s': 47.93, 'cpu_s': 92.4, 'scenarios': 11},
}

#: The block for RESULTS, written out by hand.
EXPECTED = '\n'.join([
    'Measured by `make bench` (full mode, 2 CPUs); each figure alone by the command beside '
    'it. Full table, targets and what limits each figure: `docs/performance.md`.',
    '',
    '| figure | value | target | met | measured alone by |',
    '|---|---|---|---|---|',
    '| lockstep real-time factor, 2 kHz graph with recording (10 s simulated) | 0.37 | >= 1 '
    '| no | `python benchmarks/run_all.py --only lockstep` |',
    '| lockstep wall time per step / relay floor (DDS alone) | 1.49 (1.347 ms / 0.907 ms) '
    '| <= 1.5 | yes | `python benchmarks/run_all.py --only lockstep` |',
    '| real time 2 kHz: periods without a fresh command (normal scheduling / SCHED_FIFO 20) '
    '| 1.2 % / 31.3 % | < 1 % | no | `python benchmarks/run_all.py --only realtime` |',
    '| real time 2 kHz: command latency p99 (normal scheduling / SCHED_FIFO 20) '
    '| 11.75 ms / 10.67 ms | < 0.50 ms | no | `python benchmarks/run_all.py --only realtime` |',
    '| real time 2 kHz: truth samples with the model on a stop (normal scheduling / '
    'SCHED_FIFO 20) | 52.9 % / 3.8 % | 0 % | no | '
    '`python benchmarks/run_all.py --only realtime` |',
    '| real time 1 kHz, SCHED_FIFO 20: commands missed / samples on a stop | 7.6 % / 0.0 % '
    '| < 1 % / 0 % | no | `python benchmarks/run_all.py --only realtime` |',
    '| offline real-time factor, compiled core (geometric / pid / feedback_decoupling, 2 s '
    'runs) | 80 / 88 / 92 | >= 50 | yes | `python benchmarks/run_all.py --only offline` |',
    '| sweep throughput, 600 runs x 1 s on 2 Dask workers (cluster start included) '
    '| 117 simulated s per wall s (117 runs/s) |  |  | '
    '`python benchmarks/run_all.py --only offline` |',
    '| analysis of a 60 s bag (110 MiB): load_run + run_metrics + write_report with plots '
    '| 1.58 s | < 2 s | yes | `python benchmarks/run_all.py --only analysis` |',
    '| analysis peak memory (RSS, with plots) | 378 MiB |  |  | '
    '`python benchmarks/run_all.py --only analysis` |',
    '| node memory, peak RSS over 600 s simulated (controller / plant / recorder / sensor) '
    '| 211 / 209 / 82 / 196 MiB |  |  | `python benchmarks/run_all.py --only memory` |',
    '| node memory growth over the second half of the run (largest of the nodes) '
    '| 0.16 MiB per simulated minute | flat |  | `python benchmarks/run_all.py --only memory` |',
    '| `make demo` wall time (11 scenarios through the graph, analysis and report) | 47.9 s '
    '| < 60 s | yes | `python benchmarks/run_all.py --only demo` |',
])


def test_short_table_of_a_given_json_is_the_hand_written_one():
    assert pt.summary_markdown(RESULTS) == EXPECTED


def test_a_composed_graph_run_is_held_to_its_targets_against_the_composed_floor():
    lockstep = dict(RESULTS['lockstep'],
                    graph={'duration': 10.0, 'real_time_factor': 2.1,
                           'wall_per_step_s': 0.000238},
                    composed_floor_with_tap={'wall_per_step_s': 0.000170},
                    ratio_to_composed_floor_with_tap=1.4)
    text = pt.summary_markdown(dict(RESULTS, lockstep=lockstep))
    assert '| lockstep real-time factor, 2 kHz graph with recording (10 s simulated) | 2.10 ' \
        '| >= 2 | yes |' in text
    assert '| lockstep wall time per step / composed floor (same publish/take, no work) ' \
        '| 1.40 (0.238 ms / 0.170 ms) | <= 1.5 | yes |' in text
    assert 'relay floor (DDS alone)' not in text


#: The lockstep entries the full table reads, as run_all.py writes them.
FULL_LOCKSTEP = {
    'graph': {'duration': 10.0, 'wall_per_step_s': 0.000080, 'real_time_factor': 6.25,
              'cpu_fraction': {'graph': 0.9, 'recorder': 0.3}},
    'graph_without_recorder': {'wall_per_step_s': 0.000070, 'real_time_factor': 7.14},
    'floor': {'wall_per_step_s': 0.000100, 'real_time_factor': 5.0},
    'ratio_to_floor': 0.8, 'ratio_to_floor_without_recorder': 0.7,
}


def test_the_default_parameter_run_is_a_row_of_its_own_held_to_a_real_time_factor_of_five():
    label = 'lockstep RTF, composed graph + recorder, default parameters'
    for rtf, met in ((4.2, False), (5.0, True)):
        defaults = {'duration': 10.0, 'wall_per_step_s': 0.0005 / rtf, 'real_time_factor': rtf}
        results = {'record_batch_steps': 20,
                   'lockstep': dict(FULL_LOCKSTEP, graph_default_parameters=defaults)}
        rows = pt.table_rows(results)
        assert ('a lockstep', label, rtf, '-', '>= 5', met) in rows
        assert ('a lockstep', 'lockstep wall per step, composed graph + recorder, default '
                'parameters (10 s)', 0.0005 / rtf, 'ms', None, None) in rows
        assert f'| a lockstep | {label} | {rtf:.3g} | - | >= 5 | {"yes" if met else "NO"} |' \
            in pt.format_rows(rows).split('\n')
    # the recorded run names the steps per RecordBatch of the record taps it was recorded from
    assert rows[0][1] == 'graph wall per step (10 s, recording, record taps of 20 steps)'
    # results without the run have no row for it
    rows = pt.table_rows({'lockstep': FULL_LOCKSTEP})
    assert not [row for row in rows if 'default parameters' in row[1]]


def test_the_median_pair_is_the_one_whose_ratio_is_in_the_middle():
    # ratios 2.0, 1.6, 2.2: the middle one is 2.0, not the pair of the middle graph time
    pairs = [(0.000070, 0.000035), (0.000064, 0.000040), (0.000066, 0.000030)]
    assert pt.median_pair(pairs) == (0.000070, 0.000035)
    assert pt.median_pair(pairs[:1]) == pairs[0]


def test_a_ratio_measured_in_pairs_shows_the_median_pair_and_their_number():
    pairs = [dict(graph_wall_per_step_s=g, floor_wall_per_step_s=f)
             for g, f in ((0.000070, 0.000035), (0.000064, 0.000040), (0.000066, 0.000030))]
    lockstep = dict(RESULTS['lockstep'],
                    graph={'duration': 10.0, 'real_time_factor': 7.1,
                           'wall_per_step_s': 0.000070},
                    composed_floor_with_tap={'wall_per_step_s': 0.000035},
                    ratio_pairs=pairs, ratio_pair=pairs[0],
                    ratio_to_composed_floor_with_tap=2.0)
    text = pt.summary_markdown(dict(RESULTS, lockstep=lockstep))
    assert '| lockstep wall time per step / composed floor (same publish/take, no work), ' \
        'median of 3 pairs | 2.00 (0.070 ms / 0.035 ms) | <= 1.5 | no |' in text


def test_a_quick_run_names_the_quick_commands_and_marks_missing_sections():
    quick = {'mode': 'quick', 'cpus': 2, 'offline': RESULTS['offline']}
    text = pt.summary_markdown(quick)
    assert text.startswith('Measured by `make bench BENCH_ARGS=--quick` (quick mode, 2 CPUs)')
    rows = [line for line in text.split('\n') if line.startswith('| ') and '---' not in line]
    assert len(rows) == 1 + 13                       # header + the same thirteen figures
    assert '| 80 / 88 / 92 | >= 50 | yes | `python benchmarks/run_all.py --only offline ' \
        '--quick` |' in text
    # a quick run analyses the memory run's bag: measured alone with both sections
    assert '`python benchmarks/run_all.py --only analysis memory --quick` |' in text
    missing = [r for r in rows[1:] if '| not measured |' in r]
    assert len(missing) == 11                        # all but the two offline figures


def test_readme_block_is_what_the_generator_writes_from_the_json(tmp_path):
    readme = (ROOT / 'README.md').read_text()
    copy = tmp_path / 'README.md'
    copy.write_text(readme)
    data = tmp_path / 'performance.json'
    data.write_text(json.dumps(RESULTS))
    subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'performance_table.py'),
                    str(data), '--update-readme', str(copy)], check=True,
                   capture_output=True, timeout=60)
    new = copy.read_text()
    assert pt.block_content(new) == EXPECTED
    # only the block changed: the text before BEGIN and from END on is the README's own
    head, tail = readme.split(pt.BEGIN)[0], readme.split(pt.END)[1]
    assert new.startswith(head + pt.BEGIN + '\n') and new.endswith(pt.END + tail)


def test_readme_holds_one_generated_block_in_the_generators_layout():
    content = pt.block_content((ROOT / 'README.md').read_text())
    lines = content.split('\n')
    assert lines[0].startswith('Measured by `make bench')
    assert lines[2:4] == ['| figure | value | target | met | measured alone by |',
                          '|---|---|---|---|---|']
    assert len(lines) == 4 + 13
    for row in lines[4:]:
        assert '`python benchmarks/run_all.py --only ' in row     # every figure names its command


def test_a_file_without_exactly_one_block_is_refused():
    with pytest.raises(pt.BlockError):
        pt.update_block('no markers here', 'x')
    with pytest.raises(pt.BlockError):
        pt.update_block(f'{pt.END}\n{pt.BEGIN}\n', 'x')
    with pytest.raises(pt.BlockError):
        pt.update_block(f'{pt.BEGIN}\n{pt.END}\n{pt.BEGIN}\n{pt.END}\n', 'x')
    text = f'a\n{pt.BEGIN}\nold\n{pt.END}\nb'
    assert pt.update_block(text, 'new\nrows') == f'a\n{pt.BEGIN}\nnew\nrows\n{pt.END}\nb'
    assert pt.update_block(pt.update_block(text, 'y'), 'y') == pt.update_block(text, 'y')

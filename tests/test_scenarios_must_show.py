"""
What the scenarios must show, from bags recorded by the real graph.

Scenarios 1-8 of ``scenarios/scenarios.yaml`` run through the installed plant, sensor,
controller and recorder executables in lockstep (as ``make demo`` runs them); every assertion
reads the bag.
"""

from concurrent.futures import ThreadPoolExecutor
import json
import math

import pytest

pytest.importorskip('rclpy')

from msbs_analysis.comparisons import degradation, switch_bumps  # noqa: E402
from msbs_analysis.evaluate import run_metrics  # noqa: E402
from msbs_analysis.report import balance_config_from_params, write_report  # noqa: E402
from msbs_analysis.run import load_run  # noqa: E402
from msbs_bringup.run_scenarios import run_scenario  # noqa: E402
from msbs_bringup.scenario import load_scenarios  # noqa: E402
from msbs_core.control.controller import SWITCH_MAX_DELAY  # noqa: E402
from msbs_core.params import default_params_path, load_params  # noqa: E402

SCENARIOS = ['s1_linear_pid_vs_feedback_decoupling', 's2_nonlinear_pid_vs_geometric',
             's3_nonlinear_feedback_decoupling_mismatch', 's4_live_switch_pid_to_geometric',
             's6_live_switch_pid_to_feedback_decoupling', 's7_live_switch_geometric_pid_geometric',
             's8_live_switch_under_wind_on', 's5_wind_on_step']
SENSOR_RESOLUTION = 14e-6  # one effective CCD pixel [m] (docs/sensor.md)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    # two at a time, each in a domain of its own, as make demo runs them
    out = tmp_path_factory.mktemp('bags')
    scenarios = load_scenarios()
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(run_scenario, scenarios[name], out_dir=out,
                                     domain_id=150 + offset)
                   for offset, name in enumerate(SCENARIOS)}
    return {name: future.result() for name, future in futures.items()}


@pytest.fixture(scope='module')
def rows(bags):
    table = {}
    for name, result in bags.items():
        for row in run_metrics(load_run(result.bag)):
            table[(name, row['segment'])] = row
    return table


@pytest.mark.graph
def test_every_graph_topic_has_one_message_per_step_in_every_bag(bags):
    for name, result in bags.items():
        run = load_run(result.bag)
        for topic, count in run.counts.items():
            if topic.endswith('parameter_events'):
                continue
            expected = result.steps + 1 if topic == '/clock' else result.steps
            assert count == expected, f'{name}: {topic} has {count}, expected {expected}'


@pytest.mark.graph
def test_every_loop_node_stopped_at_a_pause_had_its_messages_acknowledged_by_the_recorder(bags):
    # A node flushes its publishers at a stop until the recorder has acknowledged every message
    # (msbs_ros_common.node_main.flush_publishers); a flush that runs out is logged. The runner
    # starts the graph once, and again at each reset, and stops every graph it starts.
    scenarios = load_scenarios()
    logs = []
    for name, result in bags.items():
        logs += sorted(result.bag.parent.glob(f'{name}.logs/graph-*/graph.log'))
    starts = sum(1 + sum(seg.reset for seg in scenarios[name].segments[1:]) for name in bags)
    assert len(logs) == starts
    for log in logs:
        text = log.read_text(errors='replace')
        assert 'paused at step' in text, log
        assert 'did not acknowledge' not in text, f'{log}:\n{text[-2000:]}'


@pytest.mark.graph
def test_scenario2_pid_shows_a_sustained_antiphase_oscillation(rows):
    row = rows[('s2_nonlinear_pid_vs_geometric', 0)]
    assert row['strategy'] == 'pid'
    assert row['vibrating_front'] and row['vibrating_rear']
    assert 160.0 <= row['phase_difference'] <= 180.0
    assert row['sustain_ratio_front'] >= 0.5 and row['sustain_ratio_rear'] >= 0.5


@pytest.mark.graph
def test_scenario2_geometric_brings_pitch_to_zero_without_overshoot_or_oscillation(rows):
    row = rows[('s2_nonlinear_pid_vs_geometric', 1)]
    assert row['strategy'] == 'geometric'
    assert row['pitch_initial_deg'] == pytest.approx(0.57, abs=0.01)
    assert row['pitch_tail_max_abs_deg'] < 0.01
    assert row['pitch_overshoot'] < 2.0
    assert not row['pitch_vibrating']
    assert not row['vibrating_front'] and not row['vibrating_rear']
    # the ends move together: both settle, at the same time (no mode left behind)
    t_f, t_r = row['settling_time_front'], row['settling_time_rear']
    assert math.isfinite(t_f) and math.isfinite(t_r)
    assert abs(t_f - t_r) <= 0.2 * max(t_f, t_r)


@pytest.mark.graph
def test_scenario1_feedback_decoupling_has_zero_error_and_no_antiphase_oscillation(rows):
    row = rows[('s1_linear_pid_vs_feedback_decoupling', 1)]
    assert row['strategy'] == 'feedback_decoupling'
    assert abs(row['steady_state_error_front']) <= SENSOR_RESOLUTION
    assert abs(row['steady_state_error_rear']) <= SENSOR_RESOLUTION
    assert not row['vibrating_front'] and not row['vibrating_rear']
    pid = rows[('s1_linear_pid_vs_feedback_decoupling', 0)]
    assert pid['vibrating_front'] and 160.0 <= pid['phase_difference'] <= 180.0


@pytest.mark.graph
def test_scenario3_mismatched_feedback_decoupling_is_measurably_worse(rows):
    table = list(rows.values())
    items = {i['metric']: i for i in degradation(
        table, scenario='s3_nonlinear_feedback_decoupling_mismatch')}
    assert items['rms_error_front']['worse'] and items['rms_error_rear']['worse']
    assert items['rms_error_front']['ratio'] > 1.2


@pytest.mark.graph
def test_scenario4_live_switch_is_made_through_the_service_at_its_step_and_logged(bags):
    run = load_run(bags['s4_live_switch_pid_to_geometric'].bag)
    assert [(s.previous, s.strategy) for s in run.switches] == [('pid', 'geometric')]
    # requested at 2.0 s; applied at once or, out of a pushing phase of the pid limit cycle,
    # at most SWITCH_MAX_DELAY later (docs/control.md, "Switching")
    assert 2.0 - 1e-9 <= run.switches[0].t <= 2.0 + SWITCH_MAX_DELAY + 1e-9
    assert [e['strategy'] for e in run.strategy_timeline] == ['pid', 'geometric']
    changes = [c for c in run.parameter_changes if c.name == 'strategy']
    # the controller's declaration of its initial strategy (a new parameter, 'pid') is in the
    # bag when the recorder matched /parameter_events before the controller started; the one
    # value set during the run, through the service, is 'geometric'
    assert [c.value for c in changes] in (['geometric'], ['pid', 'geometric'])
    (bump,) = switch_bumps(run, v_max=load_params().coils.v_max)
    assert math.isfinite(bump.jump_front) and math.isfinite(bump.jump_rear)


@pytest.mark.graph
def test_scenario4_live_switch_touches_no_stop_and_settles(rows):
    row = rows[('s4_live_switch_pid_to_geometric', 1)]
    assert row['strategy'] == 'geometric'
    assert row['stop_contact_steps'] == 0
    assert row['pitch_max_abs_deg'] < 0.57
    assert row['end_error_max_after_settle'] < 50e-6


def _held_after_switch(row):
    # no stop contact, peak |pitch| below 0.57 deg, ends within 50 um from 0.3 s after it
    assert row['stop_contact_steps'] == 0
    assert row['pitch_max_abs_deg'] < 0.57
    assert row['end_error_max_after_settle'] < 50e-6


@pytest.mark.graph
def test_scenario6_live_switch_out_of_the_pid_limit_cycle_into_feedback_decoupling_is_held(
        bags, rows):
    # the staged switch: geometric captures the model, then feedback_decoupling takes over
    # (docs/control.md)
    run = load_run(bags['s6_live_switch_pid_to_feedback_decoupling'].bag)
    assert [(s.previous, s.strategy) for s in run.switches] == [
        ('pid', 'geometric'), ('geometric', 'feedback_decoupling')]
    row = rows[('s6_live_switch_pid_to_feedback_decoupling', 1)]   # from the request on
    assert row['strategy'] == 'feedback_decoupling'
    _held_after_switch(row)


@pytest.mark.graph
def test_scenario7_geometric_pid_geometric_comes_back_to_a_held_model(bags, rows):
    # into pid the model enters pid's limit cycle (on no stop); back into geometric it is held
    run = load_run(bags['s7_live_switch_geometric_pid_geometric'].bag)
    assert [(s.previous, s.strategy) for s in run.switches] == [
        ('geometric', 'pid'), ('pid', 'geometric')]
    assert rows[('s7_live_switch_geometric_pid_geometric', 1)]['stop_contact_steps'] == 0
    row = rows[('s7_live_switch_geometric_pid_geometric', 2)]
    assert row['strategy'] == 'geometric'
    _held_after_switch(row)


@pytest.mark.graph
def test_scenario8_switches_under_a_wind_on_load_touch_no_stop_and_settle(bags, rows):
    # wind on (q 0 -> 2000 Pa) at 0.5 s under pid; pid -> geometric at 1.2 s, geometric ->
    # feedback_decoupling at 2.2 s, both under the load: the bounds after each switch
    run = load_run(bags['s8_live_switch_under_wind_on'].bag)
    assert [(s.previous, s.strategy) for s in run.switches] == [
        ('pid', 'geometric'), ('geometric', 'feedback_decoupling')]
    for segment, strategy in ((1, 'geometric'), (2, 'feedback_decoupling')):
        row = rows[('s8_live_switch_under_wind_on', segment)]
        assert row['strategy'] == strategy
        assert row['stop_contact_steps'] == 0
        assert row['pitch_max_abs_deg'] < 0.57
        assert row['end_error_max_after_settle'] < 50e-6


@pytest.mark.graph
def test_a_demo_bag_opens_with_the_independent_mcap_reader_and_every_message_decodes(bags):
    # mcap + mcap-ros2-support decode with the message definitions stored in the file itself,
    # independently of rosbags (which wrote it).
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = bags['s4_live_switch_pid_to_geometric'].bag
    (path,) = bag.glob('*.mcap')
    decoded = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
            if channel.topic.endswith('plant/truth'):
                assert math.isfinite(msg.z_front) and msg.variant == 'nonlinear'
    assert decoded == dict(load_run(bag).counts)


@pytest.mark.graph
def test_scenario5_balance_estimate_under_pid_is_within_0_05_n_of_the_true_lift(bags, tmp_path):
    # the report's balance table (as make demo writes it) against the plant's true lift
    run = load_run(bags['s5_wind_on_step'].bag)
    write_report([run], tmp_path, plots_enabled=False,
                 balance=balance_config_from_params(load_params(default_params_path())))
    rows = json.loads((tmp_path / 'balance.json').read_text())['rows']
    (pid,) = [row for row in rows if row['strategy'] == 'pid']
    assert pid['samples'] > 1000
    assert pid['lift_rms'] < 0.05

"""
Message loss (sensor dropouts), physics limits (stops, singular decoupling) and long runs.

Dropouts: the geometric strategy from 0.57 deg pitch in lockstep, with 1 % and 10 % of the
sensor's measurements dropped (every flag invalid): pitch converges, no contact, and the
controller's status counts every miss. Stops: full voltage drives the model into its stops;
contact is reported and everything stays finite. A degenerate parameter set whose decoupling
matrix E_v is singular (Eq. 25) is refused by controller_node with a clear fatal log. Long run:
``SHORT_RUN_STEPS`` through the whole graph by default, 10 simulated minutes with --run-slow.

Memory: every publisher keeps the last ``PUBLISHER_DEPTH`` (10000) messages for late-joining
readers, so each node's RSS grows while those histories fill (the plant, with three writers,
the most) and is flat from then on (docs/reliability.md, R4). The flatness check
therefore starts once the histories are full, and the short run is long enough to have a
steady part of ``STEADY_STEPS`` after that.
"""

import math
import signal
import time

from msbs_ros_common.environment import PUBLISHER_DEPTH
from msbs_core.params import default_params_path
from msbs_interfaces.msg import ControllerStatus, PlantTruth, VoltageCommand
from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
import pytest
from rosbags.rosbag2 import Reader
import yaml

from fault_tools import IDEAL_SENSOR, non_finite_fields, wait_until  # noqa: I100

pytestmark = pytest.mark.graph

DROPOUT_STEPS = 2000
#: Steps of the steady part of the short run, after the publisher histories are full.
STEADY_STEPS = 6000
#: Margin after the histories are full before the flatness check starts [steps].
HISTORY_MARGIN = 1000
SHORT_RUN_STEPS = PUBLISHER_DEPTH + HISTORY_MARGIN + STEADY_STEPS
LONG_RUN_STEPS = 1_200_000


def _loop(graph, probe, *, steps, sensor=None, bag=None):
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS, keep=lambda m: (
        m.step, m.pitch, m.contact_front or m.contact_rear, not non_finite_fields(m)))
    status = probe.collect(ControllerStatus, 'msbs/controller/status', PUBLISHER_QOS,
                           keep=lambda m: (m.step, m.measurement_valid,
                                           m.invalid_measurements, not non_finite_fields(m)))
    reader = {}
    if bag is not None:
        graph.start('recorder_node', {'output_dir': str(bag), 'scenario': 'reliability'})
        reader = {'wait_for_reader': '/recorder_node'}  # no message before the recorder reads
    graph.start('plant_node', {'mode': 'lockstep', 'initial_pitch_deg': 0.57,
                               'republish_period': 0.05, 'max_steps': steps, **reader})
    graph.start('sensor_node', {**IDEAL_SENSOR, **(sensor or {}), **reader})
    graph.start('controller_node', {'strategy': 'geometric', 'use_sim_time': True, **reader})
    return truth, status


def _bag_messages(path, topic, keep):
    from msbs_ros_common.wire import project_typestore
    store = project_typestore()
    with Reader(path) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        assert connections, f'{topic} not in the bag'
        return [keep(store.deserialize_cdr(raw, c.msgtype))
                for c, _, raw in reader.messages(connections=connections)]


def _stop_recorder(graph):
    recorder = graph.processes['recorder_node']
    recorder.send_signal(signal.SIGINT)
    recorder.popen.wait(timeout=120.0)
    assert recorder.popen.returncode == 0, recorder.log()


@pytest.mark.parametrize('probability', [0.01, 0.10])
def test_geometric_stays_stable_under_sensor_dropouts_and_status_counts_them(
        graph, probe, tmp_path, probability):
    # every step is read from the bag: the nodes publish only once the recorder reads each
    # topic, and it loses nothing (a live probe may match a publisher after its first steps)
    bag = tmp_path / 'bag'
    truth, status = _loop(graph, probe, steps=DROPOUT_STEPS, bag=bag,
                          sensor={'dropout_probability': probability, 'seed': 7})
    wait_until(lambda: status and status[-1][0] >= DROPOUT_STEPS - 1, 120.0, graph,
               f'{DROPOUT_STEPS} steps')
    time.sleep(0.3)
    _stop_recorder(graph)
    sensor = _bag_messages(bag, '/msbs/sensor/measurement', lambda m: (m.step, m.z_front_valid))
    status = _bag_messages(bag, '/msbs/controller/status', lambda m: (
        m.step, m.measurement_valid, m.invalid_measurements, not non_finite_fields(m)))
    assert [step for step, _ in sensor] == list(range(DROPOUT_STEPS))
    assert [row[0] for row in status] == list(range(DROPOUT_STEPS))
    truth = _bag_messages(bag, '/msbs/plant/truth', lambda m: (
        m.step, m.pitch, m.contact_front or m.contact_rear, not non_finite_fields(m)))
    assert [row[0] for row in truth] == list(range(DROPOUT_STEPS))
    dropped = {step for step, valid in sensor if not valid}
    flagged = {step for step, valid, _, _ in status if not valid}
    assert dropped == flagged
    # the sensor's first reading is invalid by its latency; the rest are dropouts
    expected = probability * DROPOUT_STEPS
    assert 0.5 * expected <= len(dropped) <= 1.5 * expected + 3
    assert status[-1][2] == len(flagged)
    assert all(ok for *_, ok in status) and all(row[3] for row in truth)
    assert not any(row[2] for row in truth), 'contact under dropouts'
    assert abs(truth[0][1]) > math.radians(0.5)
    assert abs(truth[-1][1]) < 0.05 * abs(truth[0][1]), 'pitch did not converge'


# the mirror image (-40 V, the model into its lower stops) with --run-slow
@pytest.mark.parametrize('voltage', [40.0, pytest.param(-40.0, marks=pytest.mark.slow)])
def test_full_voltage_drives_the_model_into_its_stops_reports_contact_and_stays_finite(
        graph, probe, voltage):
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS)
    commands = probe.publisher(VoltageCommand, 'msbs/controller/command', LOOP_QOS)
    graph.start('plant_node', {'mode': 'lockstep', 'republish_period': 0.05})
    probe.wait_for_subscribers(commands)
    wait_until(lambda: truth, 30.0, graph, 'step 0')
    steps = 1500
    for step in range(steps):
        command = VoltageCommand(step=step, voltage_front=voltage, voltage_rear=voltage)
        command.header.stamp.sec, command.header.stamp.nanosec = divmod(step * 500_000, 10**9)
        commands.publish(command)
        wait_until(lambda: truth[-1].step == step + 1, 10.0, graph, f'step {step + 1}')
    assert all(not non_finite_fields(t) for t in truth)
    last = truth[-1]
    assert last.contact_front and last.contact_rear
    assert last.voltage_saturated_front and last.voltage_saturated_rear
    if voltage > 0:
        assert last.z_front > 0.014 and last.z_rear > 0.014
    else:
        assert last.z_front < -0.014 and last.z_rear < -0.014


def test_controller_refuses_a_singular_decoupling_matrix_with_a_clear_fatal_log(graph, tmp_path):
    params = yaml.safe_load(default_params_path().read_text())
    # J -> infinity: the pitch channel vanishes, both pairs act on the ends alike (Eq. 20/21),
    # so the rows of E_v (Eq. 24) are equal to 1e-13: E_v is singular (Eq. 25)
    params['model']['pitch_inertia'] = 1.0e12
    path = tmp_path / 'singular.yaml'
    path.write_text(yaml.safe_dump(params))
    process = graph.start('controller_node', {'params_file': str(path)})
    assert wait_for_exit(process, 30.0), 'controller_node kept running on a singular E_v'
    assert process.popen.returncode == 1
    log = process.log()
    assert 'FATAL' in log and 'SingularDecouplingError' in log and 'E_v' in log, log
    assert 'Traceback' not in log, log


def wait_for_exit(process, timeout):
    """Wait (bounded) for a process to exit; return True when it did."""
    deadline = time.monotonic() + timeout
    while process.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    return not process.alive()


def _rss_kb(pid):
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


def _long_run(graph, probe, tmp_path, steps):
    bag = tmp_path / 'bag'
    truth, status = _loop(graph, probe, steps=steps, bag=bag)
    samples = []
    deadline = time.monotonic() + steps / 150.0 + 60.0
    while not (status and status[-1][0] >= steps - 1):
        graph.assert_running()
        assert time.monotonic() < deadline, f'long run too slow: {status[-1][0]} steps'
        if status and (not samples or status[-1][0] - samples[-1][0] >= steps // 20):
            samples.append((status[-1][0], {name: _rss_kb(p.pid)
                                            for name, p in graph.processes.items()}))
        time.sleep(0.5)
    time.sleep(0.5)
    _stop_recorder(graph)
    for name, process in graph.processes.items():
        assert 'ERROR' not in process.log() and 'Traceback' not in process.log(), name
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/msbs/plant/truth', '/msbs/sensor/measurement', '/msbs/controller/command',
                  '/msbs/controller/status'):
        assert counts[topic] == steps, (topic, counts[topic])
    assert all(row[3] for row in truth) and all(row[3] for row in status)
    assert not any(row[2] for row in truth)
    # memory flat: once the publisher histories are full (and after the first quarter of a
    # long run), no node grows by more than 10 MB
    settled = [s for s in samples if s[0] >= max(steps // 4, PUBLISHER_DEPTH + HISTORY_MARGIN)]
    assert len(settled) >= 3, samples
    for name in ('plant_node', 'sensor_node', 'controller_node'):
        growth = settled[-1][1][name] - settled[0][1][name]
        assert growth < 10_000, f'{name} grew by {growth} kB: {samples}'
    return samples


def test_short_run_through_the_graph_is_complete_finite_and_flat(graph, probe, tmp_path):
    _long_run(graph, probe, tmp_path, SHORT_RUN_STEPS)


@pytest.mark.slow
def test_ten_simulated_minutes_through_the_graph_are_complete_finite_and_flat(
        graph, probe, tmp_path):
    _long_run(graph, probe, tmp_path, LONG_RUN_STEPS)

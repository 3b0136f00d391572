"""
Stops at random instants: every node exits 0 without a traceback, every bag is complete.

One trial starts the recorder, sensor, controller and plant (lockstep, geometric) from the
install tree with a CPU burner beside them, waits until the loop runs, then stops the four nodes
in a random order, each after a random delay, with one kind of stop: SIGINT, SIGTERM, or two
SIGINTs 10-100 ms apart (what ``ros2 launch`` without a terminal sends). The first node of each
trial is stopped while the loop steps; the kinds and first nodes rotate. Checks per trial:

* every node exits with 0 and its log holds no ``Traceback``;
* the bag has ``metadata.yaml``, its MCAP has the end record (mcap's reader reads the summary)
  and ``msbs_analysis.run.load_run`` loads it; at the end ``msbs_analyse`` reads every bag;
* per topic, the count in metadata.yaml equals the messages in the MCAP and the recorder's own
  closing line; on every loop topic the steps run from 0 without a gap (the lockstep plant
  offers the measurement of a step again while its command is overdue, so that topic may
  repeat a step); once the loop has stopped (a loop node was stopped before the recorder) the
  loop's topics end within one step of each other, while a recorder stopped in the middle of
  the flow holds a gap-free beginning of each topic.

The quick variant runs 3 trials (one of each kind); ``--run-slow`` runs 51 (51 stops of each
node, 17 of each kind).
"""

import itertools
import json
import random
import re
import signal
import subprocess
import sys
import time

from fault_tools import EXECUTABLES, Graph, IDEAL_SENSOR, next_domain_id, Probe, wait_until
from mcap.reader import make_reader
from msbs_bringup.processes import find_executable
from msbs_analysis.run import load_run
import pytest
from rclpy.qos import qos_profile_sensor_data
import yaml

from rosgraph_msgs.msg import Clock  # noqa: I100

KINDS = ('SIGINT', 'SIGTERM', 'double SIGINT')
NODES = tuple(EXECUTABLES)
LOOP_SERIES = ('truth', 'plant_measurement', 'measurement', 'command', 'status')


def _announcement_period() -> float:
    """Return the participant announcement period of the project's Fast DDS profile [s]."""
    from xml.etree import ElementTree
    from msbs_ros_common.environment import fastdds_profile_path
    ns = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
    period = ElementTree.parse(fastdds_profile_path()).getroot().find(
        f'.//{ns}leaseAnnouncement')
    return int(period.find(f'{ns}sec').text) + 1e-9 * int(period.find(f'{ns}nanosec').text)


#: Participant announcement period of msbs_ros_common/config/fastdds_profile.xml [s].
ANNOUNCEMENT_PERIOD = _announcement_period()
#: The record taps of the loop nodes: how every per-step message reaches the recorder.
TAPS = ('/msbs/record/plant_node', '/msbs/record/sensor_node', '/msbs/record/controller_node')


def _stop(process, kind, rng):
    """Send the stop of ``kind`` to ``process``'s group."""
    process.send_signal(signal.SIGTERM if kind == 'SIGTERM' else signal.SIGINT)
    if kind == 'double SIGINT':
        time.sleep(rng.uniform(0.010, 0.100))
        process.send_signal(signal.SIGINT)


def _recorder_matched(probe):
    """True once the probe sees, on every record tap, a publisher and the recorder's reader."""
    node = probe.node
    for topic in TAPS:
        readers = [info.node_name for info in node.get_subscriptions_info_by_topic(topic)]
        if not node.get_publishers_info_by_topic(topic) or \
                not any(name.startswith('recorder_node') for name in readers):
            return False
    return True


def _mcap_counts(bag):
    """Return {topic: messages} of the bag's MCAP, read through its summary (end record)."""
    files = sorted(bag.glob('*.mcap'))
    assert len(files) == 1, files
    counts = {}
    with open(files[0], 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None, f'{files[0]}: no summary (end record missing)'
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _check_bag(bag, recorder_log, *, loop_stopped_first):
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    declared = {item['topic_metadata']['name']: item['message_count']
                for item in metadata['topics_with_message_count']}
    mcap = _mcap_counts(bag)
    assert {k: v for k, v in declared.items() if v} == mcap, (declared, mcap)
    printed = {name: int(count) for name, count in
               re.findall(r'recorder: (\S+): (\d+) messages', recorder_log)}
    assert printed == declared, (printed, declared)
    run = load_run(bag)
    distinct = {}
    for attr in LOOP_SERIES:
        series = getattr(run, attr)
        steps = sorted(set(series['step'].tolist())) if series is not None and len(series) \
            else []
        assert steps == list(range(len(steps))), f'{attr}: the steps have a gap'
        distinct[attr] = len(steps)
    if loop_stopped_first:
        assert max(distinct.values()) - min(distinct.values()) <= 1, distinct
    assert distinct['truth'] == declared['/msbs/plant/truth'], 'truth repeats a step'
    return declared


def _trial(tmp_path, index, kind, first, rng):
    graph = Graph(next_domain_id(), tmp_path / f'trial{index}')
    burner = subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                              start_new_session=True)
    probe = None
    bag = tmp_path / f'bag{index}'
    try:
        graph.start('recorder_node', {'output_dir': str(bag)})
        reader = {'wait_for_reader': '/recorder_node'}  # no message before the recorder reads
        graph.start('sensor_node', dict(IDEAL_SENSOR, seed=index, **reader))
        graph.start('controller_node', {'strategy': 'geometric', 'use_sim_time': True, **reader})
        graph.start('plant_node', {'initial_pitch_deg': 0.3, **reader})
        probe = Probe(graph.domain_id, 'shutdown_probe')
        clock = probe.collect(Clock, '/clock', qos_profile_sensor_data,
                              keep=lambda msg: msg.clock.nanosec)
        wait_until(lambda: len(clock) > 50, 60.0, graph, 'the loop to step')
        wait_until(lambda: _recorder_matched(probe), 60.0, graph,
                   'the recorder to subscribe to every record tap')
        # Seen by the probe is not yet seen by the recorder: a participant whose first
        # announcements were lost on a loaded machine is found at its next one, after
        # ANNOUNCEMENT_PERIOD (the project's Fast DDS profile). A node stopped before that is
        # not in the bag (its transient-local history dies with it), which is no fault of the
        # stop; the trial therefore starts stopping one period after the graph is complete.
        time.sleep(ANNOUNCEMENT_PERIOD + 0.5)
        order = [first] + rng.sample([name for name in NODES if name != first], 3)
        processes = {name: graph.processes[name] for name in order}
        for name in order:
            time.sleep(rng.uniform(0.0, 0.4))
            _stop(processes[name], kind, rng)
        codes = {}
        for name, process in processes.items():
            try:
                codes[name] = process.popen.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                codes[name] = 'hung'
        logs = {name: process.log() for name, process in processes.items()}
        bad = {name: code for name, code in codes.items() if code != 0}
        assert not bad, f'{kind}, order {order}: exit codes {bad}\n' + graph.logs()
        traced = [name for name, log in logs.items() if 'Traceback' in log]
        assert not traced, f'{kind}, order {order}: tracebacks in {traced}\n' + graph.logs()
        try:
            return _check_bag(bag, logs['recorder_node'],
                              loop_stopped_first=order[0] != 'recorder_node')
        except AssertionError as error:
            raise AssertionError(f'{kind}, order {order}, bag {bag}: {error}') from None
    finally:
        burner.kill()
        burner.wait()
        if probe is not None:
            probe.close()
        graph.stop_all()


def _trials(tmp_path, count):
    rng = random.Random(20260)
    plan = zip(range(count), itertools.cycle(KINDS), itertools.cycle(NODES))
    summary = []
    for index, kind, first in plan:
        counts = _trial(tmp_path, index, kind, first, rng)
        summary.append({'kind': kind, 'first': first,
                        'truth': counts.get('/msbs/plant/truth', 0)})
    print(json.dumps(summary))
    # every bag through the analysis command itself, as a user would read them
    analyse = find_executable('msbs_analysis', 'msbs_analyse')
    bags = [str(tmp_path / f'bag{index}') for index in range(count)]
    done = subprocess.run([str(analyse), *bags, '--out', str(tmp_path / 'analysis'),
                           '--no-plots'], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert 'Traceback' not in done.stderr and (tmp_path / 'analysis' / 'report.md').is_file()


@pytest.mark.graph
def test_nodes_stopped_at_random_instants_exit_cleanly_and_leave_complete_bags(tmp_path):
    _trials(tmp_path, 3)


@pytest.mark.graph
@pytest.mark.slow
def test_fifty_stops_of_every_node_exit_cleanly_and_leave_complete_bags(tmp_path):
    _trials(tmp_path, 51)

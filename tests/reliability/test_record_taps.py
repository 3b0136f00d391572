"""
The recorder reading the loop nodes' record taps records the bag a per-topic recording makes.

The expectation is the per-topic recording of the same seeded scenario: every message of every
topic, byte for byte, with the same bag timestamps, and every step once.
"""

import time

from fault_tools import first_sample_against_clock, next_domain_id, pause_plant, wait_until
from msbs_bringup.bag_io import project_typestore
from msbs_bringup.processes import start_graph
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

PERIOD_NS = 500_000
#: The topics with one message per step.
STEP_TOPICS = ('/msbs/plant/truth', '/msbs/plant/measurement', '/msbs/sensor/measurement',
               '/msbs/controller/command', '/msbs/controller/status')
#: PlantTruth ends with command_latency (float64, the plant's wall-clock round trip) and
#: late_ticks (uint32): the bytes of the latency differ from run to run.
_LATENCY = slice(-12, -4)


def _messages(bag):
    """Return topic -> [(bag timestamp, bytes)] of a bag, in file order."""
    from rosbags.rosbag2 import Reader
    out = {}
    with Reader(bag) as reader:
        for connection, stamp, raw in reader.messages():
            out.setdefault(connection.topic, []).append((stamp, bytes(raw)))
    return out


def _changes(events):
    """Return (bag timestamp, node, changed names) of the events that change a parameter."""
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    for stamp, raw in events:
        event = store.deserialize_cdr(raw, 'rcl_interfaces/msg/ParameterEvent')
        if event.changed_parameters:
            out.append((stamp, event.node, [p.name for p in event.changed_parameters]))
    return out


def _without_latency(raw):
    data = bytearray(raw)
    data[_LATENCY] = bytes(8)
    return bytes(data)


def test_a_tapped_recording_equals_a_per_topic_recording_of_the_same_run(tmp_path):
    from msbs_bringup.run_scenarios import run_scenario
    from msbs_bringup.scenario import load_scenarios
    import yaml
    tap = {'record_batch_steps': 9}
    # 9 steps per tap and per truth/status batch divide none of the segments: the pauses, the
    # reset and the end of the run publish taps not yet full; the wind step is a change at a
    # pause in the middle of a segment
    plan = {'defaults': {'seed': 5, 'plant': dict(tap, mode='lockstep', variant='nonlinear',
                                                  batch_steps=9),
                         'sensor': dict(tap), 'controller': dict(tap, batch_steps=9)},
            'scenarios': {'tapped': {
                'title': 'taps vs per topic', 'paper': 'none',
                'plant': {'initial_pitch_deg': 0.57},
                'segments': [
                    {'strategy': 'pid', 'duration': 0.1},
                    {'strategy': 'geometric', 'duration': 0.15,
                     'events': [{'at': 0.05, 'plant': {'dynamic_pressure': 500.0}}]},
                    {'strategy': 'geometric', 'duration': 0.05, 'reset': True}]}}}
    path = tmp_path / 'scenarios.yaml'
    path.write_text(yaml.safe_dump(plan))
    scenario = load_scenarios(path)['tapped']
    bags = {}
    for taps in (False, True):
        result = run_scenario(scenario, out_dir=tmp_path / f'taps_{taps}',
                              domain_id=next_domain_id(), record_taps=taps)
        bags[taps] = _messages(result.bag)
    per_topic, tapped = bags[False], bags[True]
    steps = int(round(0.3 / 0.0005))
    assert sorted(per_topic) == sorted(tapped)
    for topic in STEP_TOPICS:
        assert len(per_topic[topic]) == len(tapped[topic]) == steps, topic
    # every step's /clock and that of the pause at each segment boundary and at the end
    assert len(per_topic['/clock']) == len(tapped['/clock']) > steps
    for topic, messages in per_topic.items():
        if topic == '/parameter_events':
            continue                    # their bytes hold the wall time of the change
        if topic == '/msbs/plant/truth':
            messages = [(t, _without_latency(raw)) for t, raw in messages]
            tapped[topic] = [(t, _without_latency(raw)) for t, raw in tapped[topic]]
        assert sorted(messages) == sorted(tapped[topic]), topic
        assert [t for t, _ in messages] == [t for t, _ in tapped[topic]], topic
    # the parameter events of the changes (the switch and the pauses of the first graph, the
    # pause of the graph started at the reset) at the same simulated times: a tap is in the
    # recorder before the parameter event of a change (whether the declarations of nodes just
    # started reach the recorder depends on how soon it matches them: those are left out)
    events = {taps: _changes(bag['/parameter_events']) for taps, bag in bags.items()}
    assert len(events[True]) >= 3 and events[True] == events[False], events
    # the data compared moved
    assert len({raw for _, raw in tapped['/msbs/plant/measurement']}) == steps


def test_a_late_reader_sees_the_current_step_while_the_recorder_reads_the_taps(graph, probe):
    from msbs_interfaces.msg import Measurement
    bag = graph.log_dir / 'tapped_bag'
    graph.start('recorder_node', {'output_dir': str(bag), 'scenario': 'tapped_late_reader',
                                  'record_taps': True})
    reader = {'wait_for_reader': '/recorder_node'}
    process = start_graph({'plant_node': reader, 'sensor_node': reader,
                           'controller_node': dict(reader, use_sim_time=True)},
                          log_dir=graph.log_dir / 'graph', domain_id=graph.domain_id)
    graph.adopt('graph', process)
    clocks = probe.collect(Clock, '/clock', QoSProfile(depth=1),
                           keep=lambda m: (m.clock.sec * 10 ** 9 + m.clock.nanosec))
    wait_until(lambda: clocks, 60.0, graph, 'the plant stepping')
    time.sleep(3.0)
    # ros2 topic echo's default: depth 10, the publishers' reliable and volatile policies
    step, before, after = first_sample_against_clock(
        probe, graph, Measurement, '/msbs/sensor/measurement', QoSProfile(depth=10), clocks,
        period_ns=PERIOD_NS)
    # at most 20 steps behind the plant's /clock, and not ahead of it
    assert before - 20 <= step <= after + 1, (step, before, after)
    # a live change: its parameter event is stamped with the /clock of the step before the
    # first truth sample that has the new value, as a per-topic recording stamps it (the
    # process's taps are published before the event)
    assert probe.set_parameters('plant_node', {'dynamic_pressure': 123.0})[0].successful
    end = pause_plant(probe, clocks, graph, ahead=2000, period_ns=PERIOD_NS)
    graph.processes.pop('graph').stop()
    assert graph.processes.pop('recorder_node').stop(timeout=60.0) == 0
    messages = _messages(bag)
    counts = {topic: len(of_topic) for topic, of_topic in messages.items()}
    assert {topic: counts[topic] for topic in STEP_TOPICS} == dict.fromkeys(STEP_TOPICS, end)
    assert counts['/clock'] == end + 1                  # the paused step's /clock as well
    assert not any(topic.startswith('/msbs/record/') for topic in counts)   # unpacked
    store = project_typestore()
    first_new = next(
        stamp for stamp, raw in messages['/msbs/plant/truth']
        if store.deserialize_cdr(raw, 'msbs_interfaces/msg/PlantTruth').dynamic_pressure == 123.0)
    changes = [stamp for stamp, _, names in _changes(messages['/parameter_events'])
               if names == ['dynamic_pressure']]
    assert changes == [first_new - PERIOD_NS], (changes, first_new)

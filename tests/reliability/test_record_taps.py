"""
The one recording path, the loop nodes' record taps: what the bag and a live reader receive.

The expectations are written out here, not read from the code: the per-step topics and their
types, one message per step on each of them in step order, stamps of ``k * 0.5 ms``, bytes
that are a message of the topic's type and nothing else (the independent rosbags serializer
gives them back), and, for a live reader of a per-step topic, the bag's bytes of the same step.
"""

import threading
import time

from fault_tools import next_domain_id, pause_plant, Probe, wait_until
from msbs_bringup.processes import start_graph
from msbs_interfaces.msg import PlantTruth
import pytest
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

pytestmark = pytest.mark.graph

#: Control period of the default parameter set [ns].
PERIOD_NS = 500_000
#: The topics with one message per step, and their types.
STEP_TYPES = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/msbs/plant/truth': 'msbs_interfaces/msg/PlantTruth',
    '/msbs/plant/measurement': 'msbs_interfaces/msg/Measurement',
    '/msbs/sensor/measurement': 'msbs_interfaces/msg/Measurement',
    '/msbs/controller/command': 'msbs_interfaces/msg/VoltageCommand',
    '/msbs/controller/status': 'msbs_interfaces/msg/ControllerStatus',
}
#: The per-step topics whose messages carry a step index and a header stamp.
STAMPED = tuple(topic for topic in STEP_TYPES if topic != '/clock')
#: Simulated seconds of the scenario: 200, 300 and (after the reset) 100 steps.
DURATION = 0.3
STEPS = int(round(DURATION * 1e9 / PERIOD_NS))
#: A live reader's message may lag the plant's /clock by this many steps (``ros2 topic echo``
#: keeps 10).
LIVE_LAG = 20
#: ``ros2 topic echo``'s default QoS for the publishers' policies (reliable, volatile).
ECHO_QOS = QoSProfile(depth=10)

#: 9 steps per record tap divide none of the segments: the pauses at the segment boundaries and
#: the event, the reset and the end of the run all publish taps not yet full.
_PLAN = {
    'defaults': {'seed': 5,
                 'plant': {'mode': 'lockstep', 'variant': 'nonlinear', 'record_batch_steps': 9},
                 'sensor': {'record_batch_steps': 9},
                 'controller': {'record_batch_steps': 9}},
    'scenarios': {'taps': {
        'title': 'the one recording path', 'paper': 'none',
        'plant': {'initial_pitch_deg': 0.57},
        'segments': [
            {'strategy': 'pid', 'duration': 0.1},
            {'strategy': 'geometric', 'duration': 0.15,
             'events': [{'at': 0.05, 'plant': {'dynamic_pressure': 500.0}}]},
            {'strategy': 'geometric', 'duration': 0.05, 'reset': True}]}},
}


def _store():
    from msbs_ros_common.wire import project_typestore
    return project_typestore()


def _bag(path):
    """Return [(topic, msgtype, bag timestamp, bytes)] of a bag, in file order."""
    from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        return [(connection.topic, connection.msgtype, stamp, bytes(raw))
                for connection, stamp, raw in reader.messages()]


def _of_topic(messages, topic):
    return [(stamp, raw) for name, _, stamp, raw in messages if name == topic]


def _stamp_ns(stamp):
    return stamp.sec * 10 ** 9 + stamp.nanosec


@pytest.fixture(scope='module')
def scenario_run(tmp_path_factory):
    """
    Run the seeded scenario once, a live reader of ``/msbs/plant/truth`` beside it.

    Returns the bag's path, its messages (:func:`_bag`), the live reader's ``(bytes, clocks
    taken before)`` and the ``/clock`` values [ns] the reader's node took, in order.
    """
    from msbs_bringup.run_scenarios import run_scenario
    from msbs_bringup.scenario import load_scenarios
    import yaml
    tmp_path = tmp_path_factory.mktemp('taps')
    path = tmp_path / 'scenarios.yaml'
    path.write_text(yaml.safe_dump(_PLAN))
    scenario = load_scenarios(path)['taps']
    domain_id = next_domain_id()
    probe = Probe(domain_id, 'live_reader')
    clocks, live = [], []
    lock = threading.Lock()

    def take_clock(msg):
        with lock:
            clocks.append(_stamp_ns(msg.clock))

    def take_truth(raw):
        with lock:
            live.append((bytes(raw), len(clocks)))
    try:
        # what ``ros2 topic echo /clock`` and ``ros2 topic echo /msbs/plant/truth`` subscribe
        probe.node.create_subscription(Clock, '/clock', take_clock, QoSProfile(depth=1))
        probe.node.create_subscription(PlantTruth, '/msbs/plant/truth', take_truth, ECHO_QOS,
                                       raw=True)
        result = run_scenario(scenario, out_dir=tmp_path / 'bags', domain_id=domain_id)
        with lock:
            received = list(live), list(clocks)
    finally:
        probe.close()
    return result.bag, _bag(result.bag), received[0], received[1]


def test_the_bag_holds_each_per_step_topic_under_its_own_topic_and_type(scenario_run):
    _, messages, _, _ = scenario_run
    types = {}
    for topic, msgtype, _, _ in messages:
        types.setdefault(topic, set()).add(msgtype)
    assert types == {**{topic: {msgtype} for topic, msgtype in STEP_TYPES.items()},
                     '/parameter_events': {'rcl_interfaces/msg/ParameterEvent'}}
    # the bytes are one message of that type and nothing else: the independent serializer
    # gives back the same bytes
    store = _store()
    for topic, msgtype, _, raw in messages:
        if topic in STEP_TYPES:
            again = store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype)
            assert bytes(again) == raw, topic


def test_the_bag_holds_every_step_of_every_per_step_topic_in_order(scenario_run):
    _, messages, _, _ = scenario_run
    store = _store()
    stamps = [stamp for topic, _, stamp, _ in messages]
    assert stamps == sorted(stamps), 'the file is not in time order'
    for topic in STAMPED:
        decoded = [(stamp, store.deserialize_cdr(raw, STEP_TYPES[topic]))
                   for stamp, raw in _of_topic(messages, topic)]
        assert [msg.step for _, msg in decoded] == list(range(STEPS)), topic
        assert [_stamp_ns(msg.header.stamp) for _, msg in decoded] == \
            [step * PERIOD_NS for step in range(STEPS)], topic
        assert [stamp for stamp, _ in decoded] == \
            [step * PERIOD_NS for step in range(STEPS)], topic
    # every step's /clock and that of the end of the run, once each
    clocks = [(stamp, _stamp_ns(store.deserialize_cdr(raw, STEP_TYPES['/clock']).clock))
              for stamp, raw in _of_topic(messages, '/clock')]
    assert clocks == [(step * PERIOD_NS, step * PERIOD_NS) for step in range(STEPS + 1)]
    # the data moved: every step's measurement differs
    assert len({raw for _, raw in _of_topic(messages, '/msbs/sensor/measurement')}) == STEPS


def test_the_parameter_changes_of_the_run_are_in_the_bag_at_their_steps(scenario_run):
    _, messages, _, _ = scenario_run
    store = _store()
    changes = {}
    for stamp, raw in _of_topic(messages, '/parameter_events'):
        event = store.deserialize_cdr(raw, 'rcl_interfaces/msg/ParameterEvent')
        for parameter in event.changed_parameters:
            changes.setdefault((event.node, parameter.name), []).append(stamp)
    # the switch to geometric at 0.1 s and the dynamic pressure at 0.15 s, each set at the
    # pause of its step: stamped with the /clock of that step
    assert changes[('/controller_node', 'strategy')] == [200 * PERIOD_NS]
    assert changes[('/plant_node', 'dynamic_pressure')] == [300 * PERIOD_NS]
    # the pressure acts from step 300 on: the state of step 301 is the first computed with it
    truths = [store.deserialize_cdr(raw, STEP_TYPES['/msbs/plant/truth'])
              for _, raw in _of_topic(messages, '/msbs/plant/truth')]
    assert [t.step for t in truths if t.dynamic_pressure == 500.0][:1] == [301]


def test_the_bag_holds_the_strategy_timeline_of_the_status_messages(scenario_run):
    from msbs_analysis.run import load_run
    run = load_run(scenario_run[0])
    # pid from the start, geometric from the switch at 0.1 s; the controller started again at
    # the reset runs geometric with no switch of its own: no entry
    assert [(e['strategy'], e['step'], e['previous_strategy'], e['switch_count'])
            for e in run.strategy_timeline] == [('pid', 0, '', 0), ('geometric', 200, 'pid', 1)]
    assert [s.strategy for s in run.switches] == ['geometric']


def test_a_live_reader_receives_current_messages_the_same_bytes_as_the_bag(scenario_run):
    _, messages, live, clocks = scenario_run
    store = _store()
    by_step = {store.deserialize_cdr(raw, STEP_TYPES['/msbs/plant/truth']).step: raw
               for _, raw in _of_topic(messages, '/msbs/plant/truth')}
    assert len(live) >= 10, f'the live reader received {len(live)} truth messages'
    current = 0
    for raw, taken in live:
        step = store.deserialize_cdr(raw, STEP_TYPES['/msbs/plant/truth']).step
        # byte for byte the bag's message of that step (wall-clock latency included)
        assert by_step.get(step) == raw, step
        # between the /clock the reader took before the message and the first after it
        if 0 < taken < len(clocks):
            before, after = clocks[taken - 1] // PERIOD_NS, clocks[taken] // PERIOD_NS
            assert before - LIVE_LAG <= step <= after + 1, (step, before, after)
            current += 1
    assert current >= 10, f'{current} live messages had a /clock before and after them'


def test_a_graph_without_parameters_has_every_step_it_ran_in_the_bag(graph, probe):
    # the composed graph with no parameters at all, the recorder with only its output_dir
    store = _store()
    bag = graph.log_dir / 'default_bag'
    graph.start('recorder_node', {'output_dir': str(bag)})
    # the recorder runs (it reads the plant's tap) before the graph starts
    wait_until(lambda: probe.node.get_subscriptions_info_by_topic('/msbs/record/plant_node'),
               60.0, graph, 'the recorder reading the plant\'s tap')
    clocks = probe.collect(Clock, '/clock', QoSProfile(depth=1),
                           keep=lambda m: _stamp_ns(m.clock))
    graph.adopt('graph', start_graph({}, log_dir=graph.log_dir / 'graph',
                                     domain_id=graph.domain_id))
    wait_until(lambda: clocks and clocks[-1] >= 2000 * PERIOD_NS, 120.0, graph,
               'the plant stepping', lambda: str(clocks[-1:]))
    assert graph.processes.pop('graph').stop(timeout=30.0) == 0
    last_seen = clocks[-1] // PERIOD_NS
    assert graph.processes.pop('recorder_node').stop(timeout=60.0) == 0
    messages = _bag(bag)
    truth_steps = [store.deserialize_cdr(raw, STEP_TYPES['/msbs/plant/truth']).step
                   for _, raw in _of_topic(messages, '/msbs/plant/truth')]
    # from the first step to at least the last one a reader saw, none missing or repeated
    assert truth_steps == list(range(len(truth_steps))) and truth_steps[-1] >= last_seen
    for topic in STAMPED:
        steps = [store.deserialize_cdr(raw, STEP_TYPES[topic]).step
                 for _, raw in _of_topic(messages, topic)]
        # the run stops between two callbacks: the last step may end before its command
        assert steps == list(range(len(steps))), topic
        assert len(truth_steps) - 1 <= len(steps) <= len(truth_steps), topic
    clock_steps = [_stamp_ns(store.deserialize_cdr(raw, STEP_TYPES['/clock']).clock)
                   // PERIOD_NS for _, raw in _of_topic(messages, '/clock')]
    assert clock_steps == list(range(len(truth_steps))), clock_steps[:5]


def test_a_live_parameter_change_is_stamped_with_the_clock_of_the_step_before_it_applies(
        graph, probe):
    store = _store()
    bag = graph.log_dir / 'change_bag'
    graph.start('recorder_node', {'output_dir': str(bag), 'scenario': 'live_change'})
    reader = {'wait_for_reader': '/recorder_node'}
    graph.adopt('graph', start_graph(
        {'plant_node': reader, 'sensor_node': reader,
         'controller_node': dict(reader, use_sim_time=True)},
        log_dir=graph.log_dir / 'graph', domain_id=graph.domain_id))
    clocks = probe.collect(Clock, '/clock', QoSProfile(depth=1),
                           keep=lambda m: _stamp_ns(m.clock))
    wait_until(lambda: clocks, 60.0, graph, 'the plant stepping')
    time.sleep(1.0)
    # the change goes to the plant while it steps; its parameter event comes, from the same
    # process, after the tap holding the /clock of the step before the first truth with it
    assert probe.set_parameters('plant_node', {'dynamic_pressure': 123.0})[0].successful
    end = pause_plant(probe, clocks, graph, ahead=2000, period_ns=PERIOD_NS)
    assert graph.processes.pop('graph').stop() == 0
    assert graph.processes.pop('recorder_node').stop(timeout=60.0) == 0
    messages = _bag(bag)
    counts = {topic: len(_of_topic(messages, topic)) for topic in STEP_TYPES}
    assert counts == dict(dict.fromkeys(STAMPED, end), **{'/clock': end + 1})
    first_new = next(
        stamp for stamp, raw in _of_topic(messages, '/msbs/plant/truth')
        if store.deserialize_cdr(raw, STEP_TYPES['/msbs/plant/truth']).dynamic_pressure == 123.0)
    changes = []
    for stamp, raw in _of_topic(messages, '/parameter_events'):
        event = store.deserialize_cdr(raw, 'rcl_interfaces/msg/ParameterEvent')
        if [p.name for p in event.changed_parameters] == ['dynamic_pressure']:
            changes.append(stamp)
    assert changes == [first_new - PERIOD_NS], (changes, first_new)

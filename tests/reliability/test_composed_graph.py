"""
The composed ``graph`` executable: the same nodes, the same run, each node once in the graph.

``ros2 node list`` shows every rcl node of a process; ``get_node_names_and_namespaces`` is what
it calls. The expected names are written out here (the executables' documented node names), not
read back from the code.
"""

from concurrent.futures import ThreadPoolExecutor
import os
import signal
import time

from fault_tools import first_sample_against_clock, pause_plant, wait_until
from msbs_bringup.processes import start_graph, start_node
import numpy as np
from rosgraph_msgs.msg import Clock
from rclpy.qos import QoSProfile

LOOP_NODES = ['/controller_node', '/plant_node', '/sensor_node']


def _names(probe):
    return sorted(f'{ns.rstrip("/")}/{name}'
                  for name, ns in probe.node.get_node_names_and_namespaces()
                  if name != 'reliability_probe')


def _wait_for_names(probe, graph, expected, timeout=60.0):
    seen = []

    def done():
        seen[:] = [_names(probe)]
        return seen[0] == sorted(expected)
    wait_until(done, timeout, graph, f'node names {sorted(expected)}', lambda: str(seen))


def _start_composed(graph, parameters=None, ros_args=()):
    process = start_graph(parameters or {}, ros_args=ros_args, log_dir=graph.log_dir / 'graph',
                          domain_id=graph.domain_id)
    return graph.adopt('graph', process)


def test_the_composed_graph_shows_each_node_once_with_its_own_services(graph, probe):
    _start_composed(graph)
    _wait_for_names(probe, graph, LOOP_NODES)
    # What ``ros2 node info`` lists for each node: its own services and subscriptions. The
    # graph learns a process's endpoints and which node owns each from separate discovery
    # messages, so the view by node is waited for, not read once.
    wanted = {
        'plant_node': ({'/plant_node/set_parameters', '/msbs/plant/reset'},
                       {'/msbs/controller/command'}),
        'sensor_node': ({'/sensor_node/set_parameters'}, set()),
        'controller_node': ({'/controller_node/set_parameters'}, {'/msbs/sensor/measurement'}),
    }
    seen = {}

    def each_node_has_its_own():
        for name in wanted:
            seen[name] = (
                {service for service, _ in
                 probe.node.get_service_names_and_types_by_node(name, '/')},
                {topic for topic, _ in
                 probe.node.get_subscriber_names_and_types_by_node(name, '/')})
        return all(services <= seen[name][0] and topics <= seen[name][1]
                   for name, (services, topics) in wanted.items())
    wait_until(each_node_has_its_own, 30.0, graph, f'services and subscriptions by node {wanted}',
               lambda: str(seen))
    # no node holds another's services
    for name, (services, _) in seen.items():
        others = {f'/{other}/set_parameters' for other in wanted if other != name}
        assert not services & others, (name, services)
    assert '/msbs/plant/reset' not in seen['controller_node'][0] | seen['sensor_node'][0]


def test_the_separate_executables_show_each_node_once(graph, probe):
    for name in ('plant_node', 'sensor_node', 'controller_node'):
        graph.start(name)
    _wait_for_names(probe, graph, LOOP_NODES)


def test_a_remapped_node_name_renames_that_node_alone(graph, probe):
    # start_node passes -r __node:=<name>, as launch does for name=
    process = start_node('msbs_controller_node', 'controller_node', name='rig_controller',
                         log_dir=graph.log_dir, domain_id=graph.domain_id)
    graph.adopt('rig_controller', process)
    _start_composed(graph, ros_args=['-r', 'plant_node:__node:=rig_plant',
                                     '-r', 'controller_node:__node:=rig_controller_2'])
    _wait_for_names(probe, graph, ['/rig_controller', '/rig_controller_2', '/rig_plant',
                                   '/sensor_node'])


def test_params_file_sections_reach_their_node_and_are_set_live(graph, probe):
    _start_composed(graph, {'controller_node': {'strategy': 'pid', 'use_sim_time': True},
                            'sensor_node': {'seed': 7},
                            'plant_node': {'mode': 'lockstep', 'initial_pitch_deg': 0.3}})
    _wait_for_names(probe, graph, LOOP_NODES)
    assert probe.get_parameters('controller_node', ['strategy', 'use_sim_time']) == \
        {'strategy': 'pid', 'use_sim_time': True}
    assert probe.get_parameters('sensor_node', ['seed', 'use_sim_time']) == \
        {'seed': 7, 'use_sim_time': False}
    assert probe.get_parameters('plant_node', ['mode', 'initial_pitch_deg']) == \
        {'mode': 'lockstep', 'initial_pitch_deg': 0.3}
    assert probe.set_parameters('controller_node', {'strategy': 'geometric'})[0].successful
    assert probe.get_parameters('controller_node', ['strategy']) == {'strategy': 'geometric'}


def test_a_node_prefixed_parameter_on_the_command_line_reaches_that_node_alone(graph, probe):
    _start_composed(graph, ros_args=['-p', 'sensor_node:use_sim_time:=true',
                                     '-p', 'controller_node:strategy:=pid'])
    _wait_for_names(probe, graph, LOOP_NODES)
    assert probe.get_parameters('sensor_node', ['use_sim_time']) == {'use_sim_time': True}
    assert probe.get_parameters('plant_node', ['use_sim_time']) == {'use_sim_time': False}
    assert probe.get_parameters('controller_node', ['use_sim_time', 'strategy']) == \
        {'use_sim_time': False, 'strategy': 'pid'}


def test_a_common_parameter_on_the_command_line_reaches_every_node(graph, probe):
    # cpu_affinity: the last CPU this test may use, for every thread of the process
    cpu = max(os.sched_getaffinity(0))
    process = _start_composed(graph, ros_args=[
        '-p', 'realtime_priority:=0', '-p', 'use_sim_time:=true', '-p', f'cpu_affinity:=[{cpu}]'])
    _wait_for_names(probe, graph, LOOP_NODES)
    for node in LOOP_NODES:
        assert probe.get_parameters(node.lstrip('/'), ['use_sim_time', 'cpu_affinity']) == \
            {'use_sim_time': True, 'cpu_affinity': [cpu]}
    threads = [int(tid) for tid in os.listdir(f'/proc/{process.pid}/task')]
    assert len(threads) > 1
    assert {tid: os.sched_getaffinity(tid) for tid in threads} == \
        {tid: {cpu} for tid in threads}


def test_sigint_and_sigterm_stop_the_composed_graph_with_exit_code_0(graph, probe):
    for sig in (signal.SIGINT, signal.SIGTERM):
        process = _start_composed(graph)
        clocks = probe.collect(Clock, '/clock', QoSProfile(depth=10))
        wait_until(lambda: len(clocks) > 100, 60.0, graph, '/clock from the composed graph')
        process.send_signal(sig)
        process.popen.wait(timeout=30.0)
        graph.processes.pop('graph')
        assert process.popen.returncode == 0, process.log()
        assert 'Traceback' not in process.log()
        time.sleep(0.5)


def _series(bag):
    from msbs_analysis.run import load_run
    run = load_run(bag)
    return {name: getattr(run, name) for name in ('truth', 'measurement', 'command')}


def test_a_seeded_scenario_gives_the_same_data_composed_and_in_three_processes(tmp_path):
    from fault_tools import next_domain_id
    from msbs_bringup.run_scenarios import run_scenario
    from msbs_bringup.scenario import load_scenarios
    path = tmp_path / 'scenarios.yaml'
    path.write_text(
        'defaults: {seed: 3, plant: {mode: lockstep, variant: nonlinear}, sensor: {},\n'
        '           controller: {}}\n'
        'scenarios:\n'
        '  identity:\n'
        '    title: composed vs separate\n'
        '    paper: none\n'
        '    plant: {initial_pitch_deg: 0.57}\n'
        '    segments:\n'
        '      - {strategy: pid, duration: 0.2}\n'
        '      - {strategy: geometric, duration: 0.2}\n'
        '      - {strategy: geometric, duration: 0.1, reset: true}\n')
    scenario = load_scenarios(path)['identity']
    # both at once, each in a domain of its own (as make demo runs scenarios)
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(run_scenario, scenario, out_dir=tmp_path / name,
                                     domain_id=next_domain_id(), composed=composed)
                   for name, composed in (('composed', True), ('separate', False))}
    runs = {name: _series(future.result().bag) for name, future in futures.items()}
    steps = int(round(0.5 / 0.0005))
    for topic in ('truth', 'measurement', 'command'):
        composed, separate = runs['composed'][topic], runs['separate'][topic]
        assert len(composed) == len(separate) == steps, topic
        np.testing.assert_array_equal(composed.t, separate.t)
        assert sorted(composed.fields) == sorted(separate.fields)
        for field in composed.fields:
            if field in ('command_latency', 'late_ticks'):
                continue                        # wall-clock figures of the plant
            a, b = np.asarray(composed[field]), np.asarray(separate[field])
            same = np.array_equal(a, b, equal_nan=a.dtype.kind == 'f')   # NaN: no reading
            assert a.dtype == b.dtype and same, f'{topic}.{field}'
    # the run moved: the data compared is not a constant
    assert np.ptp(runs['composed']['truth']['z_cm']) > 1e-6


def _echo_qos(node, topic):
    """Return the QoS ``ros2 topic echo`` picks by default: depth 10, the publishers' policies."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    infos = node.get_publishers_info_by_topic(topic)
    assert infos, f'no publisher on {topic}'
    qos = QoSProfile(depth=10)
    every = len(infos)
    qos.reliability = ReliabilityPolicy.RELIABLE if sum(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos) == every \
        else ReliabilityPolicy.BEST_EFFORT
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL if sum(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos) == every \
        else DurabilityPolicy.VOLATILE
    return qos


def test_a_late_echo_reader_sees_current_truth_while_the_recorder_loses_nothing(graph, probe):
    from msbs_analysis.run import load_run
    from msbs_interfaces.msg import PlantTruth
    period_ns = 500_000
    bag = graph.log_dir / 'late_reader_bag'
    graph.start('recorder_node', {'output_dir': str(bag), 'scenario': 'late_reader'})
    _start_composed(graph, {
        name: {'wait_for_reader': '/recorder_node'} for name in
        ('plant_node', 'sensor_node')} | {'controller_node': {
            'wait_for_reader': '/recorder_node', 'use_sim_time': True}})
    clocks = probe.collect(Clock, '/clock', QoSProfile(depth=1),
                           keep=lambda m: (m.clock.sec * 10 ** 9 + m.clock.nanosec))
    wait_until(lambda: clocks, 60.0, graph, 'the plant stepping')
    time.sleep(5.0)
    step, before, after = first_sample_against_clock(
        probe, graph, PlantTruth, '/msbs/plant/truth', _echo_qos(probe.node, '/msbs/plant/truth'),
        clocks, period_ns=period_ns)
    # at most 20 steps behind the plant's /clock, and not ahead of it
    assert before - 20 <= step <= after + 1, (step, before, after)
    # pause the plant; the recorder has every step of every topic up to the pause
    end = pause_plant(probe, clocks, graph, ahead=2000, period_ns=period_ns)
    graph.processes.pop('graph').stop()
    assert graph.processes.pop('recorder_node').stop(timeout=60.0) == 0
    counts = load_run(bag).counts
    for topic in ('/msbs/plant/truth', '/msbs/plant/measurement', '/msbs/sensor/measurement',
                  '/msbs/controller/command', '/msbs/controller/status'):
        assert counts[topic] == end, (topic, counts)
    assert counts['/clock'] == end + 1                  # the paused step's /clock as well

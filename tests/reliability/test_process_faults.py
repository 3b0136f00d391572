"""
Process faults: SIGKILL the controller (and the sensor) mid-run and start it again.

Lockstep: simulated time pauses while a loop node is missing (``/clock`` stops), and the run
resumes at the plant's current step with no step lost or repeated (truth, live and in the bag).
Real time: the plant's fail-safe (0 V) drops the model onto its stops, contact is reported, and
the restarted controller's commands clear the fail-safe within ``RECOVERY_TIMEOUT``. At 1 kHz with
the loop nodes under SCHED_FIFO (``realtime_priority``) the restarted controller also lifts the
model off its stops and holds it within 1 mm for a second; at 2 kHz, or under normal scheduling,
the graph does not hold the model on this machine (docs/reliability.md, R1). The recorder runs
throughout.
"""

import math
import signal
import time

from msbs_core.params import load_params, override_params, save_params
from msbs_interfaces.msg import Measurement, PlantTruth
from msbs_ros_common.priority import realtime_priority_refusal
from msbs_ros_common.qos import PUBLISHER_QOS
from msbs_ros_common.stamps import stamp_to_ns
import pytest
from rosbags.rosbag2 import Reader
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from fault_tools import IDEAL_SENSOR, pause_plant, wait_until  # noqa: I100

# These tests kill and restart processes of a live graph on a 2-core machine; their timing
# (discovery of a restarted node, recorder lag: docs/reliability.md R1, R3) varies with the load,
# so a failed run is repeated once (pytest-rerunfailures) before it counts. The assertions are
# unchanged; a fault that reproduces fails both runs.
pytestmark = [pytest.mark.graph, pytest.mark.flaky(reruns=1)]

#: Steps run between faults in lockstep.
SEGMENT = 400
#: Wall time the graph is left without the killed node [s].
OUTAGE = 1.5
#: Real time: seconds the restarted controller gets to lift the model off its stops.
RECOVERY_TIMEOUT = 20.0
#: Below this end height the model rests on its lower stops (z_min = -15 mm) [m].
Z_LOW = -0.0145
#: Held: both ends within this of the set point (0) and no contact [m] ...
HOLD_BAND = 1e-3
#: ... over this many consecutive plant steps (1 s at 1 kHz).
HOLD_STEPS = 1000
#: SCHED_FIFO priorities of the loop nodes and of the recorder (below the loop).
LOOP_PRIORITY = 20
RECORDER_PRIORITY = 10
#: The test's probe of the 1 kHz graph: best effort. Under normal scheduling beside the
#: SCHED_FIFO loop it gets the leftover CPU; a reliable probe falls ever further behind (and its
#: writer keeps resending to it), a best-effort one just sees fewer samples.
SAMPLING_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                          history=HistoryPolicy.KEEP_LAST, depth=100)


def _truth_row(msg):
    return (msg.step, msg.z_front, msg.z_rear, msg.contact_front or msg.contact_rear,
            msg.failsafe_active, msg.commands_missed)


def _start_loop(graph, tmp_path, *, mode, strategy='geometric', plant=None, sensor=None,
                controller=None, recorder=None, probe=None, probe_topics=()):
    """
    Start recorder, plant, sensor and controller; return {node name: its parameters}.

    With ``probe``, sensor and controller start only once the plant's publishers of
    ``probe_topics`` have matched the probe: the plant waits for the recorder alone, so a probe
    that matched after the first command would miss the run's first steps.
    """
    reader = {'wait_for_reader': '/recorder_node'}      # no message before the recorder reads
    parameters = {
        'recorder_node': {'output_dir': str(tmp_path / 'bag'), 'scenario': 'faults',
                          **(recorder or {})},
        'plant_node': {'mode': mode, 'republish_period': 0.05, **reader, **(plant or {})},
        'sensor_node': {**IDEAL_SENSOR, **reader, **(sensor or {})},
        'controller_node': {'strategy': strategy, 'use_sim_time': True, **reader,
                            **(controller or {})},
    }
    for name, values in parameters.items():
        if name == 'sensor_node' and probe is not None:
            probe.wait_for_publishers(probe_topics)
        graph.start(name, values)
    return parameters


def _last_steps(rows, steps):
    """Return the truth rows of the last ``steps`` plant steps."""
    return [row for row in rows if row[0] > rows[-1][0] - steps]


def _held(rows):
    """True when the rows' last HOLD_STEPS steps are all off the stops and within HOLD_BAND."""
    if not rows or rows[-1][0] - rows[0][0] < HOLD_STEPS:
        return False
    window = _last_steps(rows, HOLD_STEPS)
    # the probe may miss samples of a busy real-time graph: ask for a tenth of the steps
    return len(window) >= HOLD_STEPS // 10 and all(
        not row[3] and not row[4] and abs(row[1]) < HOLD_BAND and abs(row[2]) < HOLD_BAND
        for row in window)


def _summary(rows, last=HOLD_STEPS):
    """Describe the last ``last`` steps of truth rows (for a timeout message)."""
    if not rows:
        return 'no truth'
    window = _last_steps(rows, last)
    return (f'{len(rows)} rows to step {rows[-1][0]}; last {last} steps: {len(window)} rows, '
            f'contact {sum(r[3] for r in window)}, fail-safe {sum(r[4] for r in window)}, '
            f'max |z| {max(max(abs(r[1]), abs(r[2])) for r in window) * 1e3:.2f} mm')


def _fail_and_rest(graph, truth, victim='controller_node'):
    """Kill ``victim``; wait for the plant's fail-safe and the model on its lower stops."""
    graph.kill(victim, signal.SIGKILL)
    killed_at = len(truth)
    wait_until(lambda: any(row[4] for row in truth[killed_at:]), 15.0, graph, 'fail-safe',
               lambda: _summary(truth[killed_at:]))
    wait_until(lambda: len(truth) > killed_at + 300 and all(
        row[3] and row[1] < Z_LOW and row[2] < Z_LOW for row in truth[-100:]), 20.0, graph,
        'the model to rest on its lower stops', lambda: _summary(truth[killed_at:]))
    assert all(math.isfinite(v) for row in truth for v in row[1:3])


def _assert_recorded_throughout(graph, truth, tmp_path):
    """Every truth step the probe saw is in the bag, and the bag's truth steps are contiguous."""
    assert all(math.isfinite(v) for row in truth for v in row[1:3])
    graph.assert_running()
    seen = {row[0] for row in truth[:len(truth)]}
    time.sleep(3.0)  # the recorder lags under load (R3): let it take what the probe had
    assert graph.processes['recorder_node'].stop(timeout=30.0) == 0
    bag_steps = _bag_steps(tmp_path / 'bag', 'msbs/plant/truth')
    assert bag_steps == list(range(bag_steps[0], bag_steps[-1] + 1)), \
        'the recorder lost or repeated truth steps across the fault'
    assert seen <= set(bag_steps), 'a step the probe saw is missing from the bag'


def _bag_steps(path, topic):
    steps = []
    with Reader(path) as reader:
        from msbs_ros_common.wire import project_typestore
        store = project_typestore()
        connections = [c for c in reader.connections if c.topic == '/' + topic.lstrip('/')]
        assert connections, f'{topic} not in the bag'
        for connection, _, raw in reader.messages(connections=connections):
            steps.append(store.deserialize_cdr(raw, connection.msgtype).step)
    return steps


def test_a_killed_nodes_subscription_is_dropped_within_the_participant_lease(graph, probe):
    # Fast DDS keeps a SIGKILLed reader matched until its participant lease expires, and the
    # reliable writers hold unacknowledged messages for it meanwhile (R4): the project's profile
    # (msbs_ros_common/config/fastdds_profile.xml) sets 5 s instead of Fast DDS's 20 s
    publisher = probe.publisher(Measurement, 'msbs/plant/measurement', PUBLISHER_QOS)
    graph.start('sensor_node', IDEAL_SENSOR)
    probe.wait_for_subscribers(publisher, 1, timeout=30.0)
    graph.kill('sensor_node', signal.SIGKILL)
    killed = time.monotonic()
    wait_until(lambda: publisher.get_subscription_count() == 0, 12.0, graph,
               'the dead sensor to be dropped (lease 5 s)')
    assert time.monotonic() - killed < 12.0


@pytest.mark.parametrize('victim', ['controller_node', 'sensor_node'])
def test_lockstep_pauses_while_a_loop_node_is_dead_and_resumes_with_no_step_lost(
        graph, probe, tmp_path, victim):
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS, keep=_truth_row)
    clock = probe.collect(Clock, '/clock', PUBLISHER_QOS, keep=lambda m: stamp_to_ns(m.clock))
    victim_parameters = _start_loop(graph, tmp_path, mode='lockstep', probe=probe,
                                    probe_topics=('msbs/plant/truth', '/clock'))[victim]

    def last_step():
        return truth[-1][0] if truth else -1

    wait_until(lambda: last_step() >= SEGMENT, 60.0, graph, f'{SEGMENT} steps')
    graph.kill(victim, signal.SIGKILL)
    time.sleep(0.3)  # messages in flight when the process died
    assert clock, f"no /clock received ({len(truth)} truth)"
    paused_clock, paused_step = clock[-1], last_step()
    time.sleep(OUTAGE)
    # simulated time pauses: no /clock, no truth while the loop is broken
    assert clock[-1] == paused_clock and last_step() == paused_step
    graph.start(victim, victim_parameters)
    wait_until(lambda: last_step() >= paused_step + SEGMENT, 60.0, graph,
               f'the run to resume after restarting {victim} (stalled at step {paused_step})')
    # pause the plant, then close the bag
    final_step = pause_plant(probe, clock, graph, ahead=20) - 1     # its truth is withheld
    time.sleep(0.5)
    assert last_step() == final_step
    # the recorder can lag the loop by a second or more on a loaded 2-core machine (R3): let it
    # take the last step's messages before it is stopped
    time.sleep(3.0)
    graph.assert_running()
    assert graph.processes['recorder_node'].stop(timeout=30.0) == 0

    # before the first command the plant re-publishes step 0 (by design); after it, every
    # step exactly once
    steps = [row[0] for row in truth]
    first = steps.index(1)
    assert set(steps[:first]) == {0}
    assert steps[first - 1:] == list(range(final_step + 1)), 'a truth step is lost or repeated'
    assert not any(row[3] for row in truth), 'contact in lockstep: the pause was not a pause'
    assert all(math.isfinite(v) for row in truth for v in row[1:3])
    bag_steps = _bag_steps(tmp_path / 'bag', 'msbs/plant/truth')
    assert bag_steps == list(range(final_step + 1)), 'the bag lost or repeated truth steps'
    command_steps = _bag_steps(tmp_path / 'bag', 'msbs/controller/command')
    # commands of the restarted controller: all there. (Commands of the killed one that the
    # recorder had not yet taken when it died can be lost under load: finding R3.)
    assert set(range(paused_step, final_step + 1)) <= set(command_steps), \
        'a command of the restarted controller is missing from the bag'


def test_realtime_failsafe_drops_the_model_on_its_stops_and_clears_when_the_controller_returns(
        graph, probe, tmp_path):
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS, keep=_truth_row)
    parameters = _start_loop(graph, tmp_path, mode='realtime',
                             plant={'failsafe_timeout': 0.5, 'command_timeout': 0.005})
    controller = parameters['controller_node']

    def closed_loop(rows):
        return len(rows) >= 200 and not any(row[4] for row in rows)

    wait_until(lambda: len(truth) > 1000 and closed_loop(truth[-200:]), 60.0, graph,
               'commands flowing in real time')
    _fail_and_rest(graph, truth)
    graph.start('controller_node', controller)
    restarted_at = len(truth)
    wait_until(lambda: closed_loop(truth[restarted_at:][-200:]), RECOVERY_TIMEOUT, graph,
               'the fail-safe to clear after the restart')
    # under normal scheduling at 2 kHz the graph does not hold the model on this machine: the
    # three loop processes need about 1.5 ms of CPU per step on 2 cores, so sensor and
    # controller answer only every second or third period (docs/reliability.md, finding R1);
    # the closed loop returning is what is asserted here, the hold in the test below
    _assert_recorded_throughout(graph, truth, tmp_path)


# the sensor's restart (the same recovery through the other loop node) with --run-slow
@pytest.mark.parametrize('victim', ['controller_node',
                                    pytest.param('sensor_node', marks=pytest.mark.slow)])
def test_realtime_1khz_with_priority_lifts_and_holds_the_model_again_after_a_restart(
        graph, probe, tmp_path, victim):
    refusal = realtime_priority_refusal(LOOP_PRIORITY)
    if refusal:
        pytest.skip(f'SCHED_FIFO refused on this machine ({refusal}); the real-time hold needs '
                    'it (docs/reliability.md R1)')
    period = 0.001
    params_file = str(save_params(
        override_params(load_params(), {'timing.control_period': period}),
        tmp_path / 'params_1khz.yaml'))
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', SAMPLING_QOS, keep=_truth_row)
    parameters = _start_loop(
        graph, tmp_path, mode='realtime',
        plant={'params_file': params_file, 'failsafe_timeout': 0.5, 'command_timeout': 0.005,
               'realtime_priority': LOOP_PRIORITY},
        sensor={'control_period': period, 'sample_period': period,
                'realtime_priority': LOOP_PRIORITY},
        controller={'params_file': params_file, 'estimator.latency_steps': 2,
                    'realtime_priority': LOOP_PRIORITY},
        recorder={'realtime_priority': RECORDER_PRIORITY})
    wait_until(lambda: _held(truth), 60.0, graph, 'the model held in real time at 1 kHz',
               lambda: _summary(truth))
    # without measurements the controller sends no commands either: the plant's fail-safe
    _fail_and_rest(graph, truth, victim)
    graph.start(victim, parameters[victim])
    restarted_at = len(truth)
    wait_until(lambda: _held(truth[restarted_at:]), RECOVERY_TIMEOUT, graph,
               f'the model lifted and held for 1 s after restarting {victim}',
               lambda: _summary(truth[restarted_at:]))
    _assert_recorded_throughout(graph, truth, tmp_path)

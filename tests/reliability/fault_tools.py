"""
Helpers of the fault-injection suite (docs/reliability.md).

Every ROS process is started from the install tree with :func:`msbs_bringup.processes.start_node`
(own process group, discovery confined to this host, a domain id of this suite's range 121-149)
and stopped by SIGINT to its group, escalating to SIGKILL. The test side talks to the graph
through a :class:`Probe`: an rclpy context of its own with one node spun in a background thread.
"""

import dataclasses
import itertools
import math
import os
from pathlib import Path
import threading
import time

import pytest

try:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rcl_interfaces.srv import GetParameters, SetParameters
except ImportError as exc:  # pragma: no cover - environment without ROS
    raise pytest.skip.Exception(f'rclpy cannot be imported: {exc}', allow_module_level=True)

from msbs_bringup.processes import NodeProcess, start_node, wait_for  # noqa: E402
from msbs_ros_common.environment import apply_ros_defaults  # noqa: E402
from msbs_ros_common.service_call import call_with_resend  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

#: This suite's ROS domain ids (range 121-149), one per graph, starting at one derived from the
#: process id, so two runs of the suite at once start apart.
_DOMAIN_IDS = itertools.islice(itertools.cycle(range(121, 150)), os.getpid() % 29, None)

#: Package and executable of every node, by node name.
EXECUTABLES = {
    'plant_node': ('msbs_plant_node', 'plant_node'),
    'sensor_node': ('msbs_sensor_node', 'sensor_node'),
    'controller_node': ('msbs_controller_node', 'controller_node'),
    'recorder_node': ('msbs_bringup', 'recorder_node'),
}

#: Noise-free sensor (the loop is then deterministic up to scheduling).
IDEAL_SENSOR = {'pixel_size': 0.0, 'position_noise_std': 0.0, 'current_noise_std': 0.0,
                'current_adc_bits': 0}


def next_domain_id() -> int:
    """Return the next domain id of this suite and confine discovery to this host."""
    apply_ros_defaults()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return next(_DOMAIN_IDS)


def _field_names(value):
    """Field names of an rclpy message or of a rosbags message (a dataclass), else None."""
    if hasattr(value, 'get_fields_and_field_types'):
        return list(value.get_fields_and_field_types())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [f.name for f in dataclasses.fields(value)]
    return None


def non_finite_fields(msg, prefix=''):
    """
    Return the dotted names of every non-finite float in a ROS message (nested, arrays).

    Parameters
    ----------
    msg : ROS message instance
        An rclpy message, or a message deserialized from a bag by rosbags.
    prefix : str
        Name prefix of nested fields.

    Returns
    -------
    list of str

    """
    bad = []
    for name in _field_names(msg):
        value = getattr(msg, name)
        if _field_names(value) is not None:
            bad += non_finite_fields(value, f'{prefix}{name}.')
        elif isinstance(value, float):
            if not math.isfinite(value):
                bad.append(prefix + name)
        elif hasattr(value, '__len__') and not isinstance(value, (str, bytes)):
            for index, item in enumerate(value):
                if _field_names(item) is not None:
                    bad += non_finite_fields(item, f'{prefix}{name}[{index}].')
                elif isinstance(item, float) and not math.isfinite(item):
                    bad.append(f'{prefix}{name}[{index}]')
    return bad


class Probe:
    """
    The test's own ROS node in a private context, spun in a background thread.

    Parameters
    ----------
    domain_id : int
        ROS domain of the graph under test.
    name : str
        Node name.

    """

    def __init__(self, domain_id: int, name: str = 'reliability_probe'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._clients = {}
        self._subscriptions = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: B902 - shutdown races end the thread
                if self._stop.is_set():
                    return
                raise

    def collect(self, msg_type, topic, qos, *, keep=None):
        """
        Subscribe ``topic`` and return the list its messages are appended to.

        ``keep`` (callable msg -> value) stores a reduced value instead of the message.
        """
        store = []
        callback = store.append if keep is None else (lambda msg: store.append(keep(msg)))
        self._subscriptions[topic] = self.node.create_subscription(msg_type, topic, callback, qos)
        return store

    def wait_for_publishers(self, topics, timeout=30.0):
        """Wait until each collected topic in ``topics`` is matched by a publisher."""
        for topic in topics:
            subscription = self._subscriptions[topic]
            assert wait_for(lambda: subscription.get_publisher_count() >= 1, timeout), \
                f'{topic}: no publisher matched the probe within {timeout} s'

    def publisher(self, msg_type, topic, qos):
        """Create a publisher on ``topic``."""
        return self.node.create_publisher(msg_type, topic, qos)

    def _client(self, srv_type, name):
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def call(self, srv_type, name, request, timeout=10.0):
        """Call a service and return its response (AssertionError on timeout)."""
        client = self._client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f'service {name} not available'
        response = call_with_resend(client, request, timeout=timeout)
        assert response is not None, f'no answer from {name} in {timeout} s'
        return response

    def set_parameters(self, node_name, values, timeout=10.0):
        """Set parameters of ``node_name`` ({name: value}); return the SetParametersResults."""
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()
                              for name, value in values.items()]
        return self.call(SetParameters, f'/{node_name}/set_parameters', request,
                         timeout).results

    def set_raw_parameters(self, node_name, parameter_msgs, timeout=10.0):
        """Set parameters given as rcl_interfaces/Parameter messages; return the results."""
        request = SetParameters.Request()
        request.parameters = list(parameter_msgs)
        return self.call(SetParameters, f'/{node_name}/set_parameters', request,
                         timeout).results

    def get_parameters(self, node_name, names, timeout=10.0):
        """Return {name: python value} of parameters of ``node_name``."""
        request = GetParameters.Request()
        request.names = list(names)
        response = self.call(GetParameters, f'/{node_name}/get_parameters', request, timeout)
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}

    def wait_for_subscribers(self, publisher, count=1, timeout=30.0):
        """Wait until ``publisher`` is matched by ``count`` subscriptions."""
        assert wait_for(lambda: publisher.get_subscription_count() >= count, timeout), \
            f'{publisher.topic_name}: no subscriber within {timeout} s'

    def close(self):
        """Stop the spin thread, destroy the node, shut the context down."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Graph:
    """
    Node processes of one test (started from the install tree), all stopped at the end.

    Parameters
    ----------
    domain_id : int
        ROS domain id of every process.
    log_dir : pathlib.Path
        Where each process writes ``<name>.log`` (a restart appends ``.<n>``).

    """

    def __init__(self, domain_id: int, log_dir: Path):
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.processes = {}
        self._history = []

    def start(self, name: str, parameters=None, *, ros_args=()) -> NodeProcess:
        """Start the node ``name`` (a key of :data:`EXECUTABLES`) with ``parameters``."""
        package, executable = EXECUTABLES[name]
        run = sum(1 for process in self._history if process.name == name)
        log_dir = self.log_dir if run == 0 else self.log_dir / f'{name}.{run}'
        process = start_node(package, executable, name=name, parameters=parameters,
                             ros_args=ros_args, log_dir=log_dir, domain_id=self.domain_id)
        return self.adopt(name, process)

    def adopt(self, name: str, process: NodeProcess) -> NodeProcess:
        """Make ``process`` (started elsewhere) the graph's ``name``: logged and stopped."""
        self.processes[name] = process
        self._history.append(process)
        return process

    def kill(self, name: str, sig) -> int:
        """Send ``sig`` to the process group of ``name`` and wait for it (bounded)."""
        process = self.processes.pop(name)
        process.send_signal(sig)
        process.popen.wait(timeout=15.0)
        return process.popen.returncode

    def assert_running(self):
        """Fail with the logs if a process of the graph has exited."""
        for name, process in self.processes.items():
            assert process.alive(), f'{name} exited ({process.popen.returncode}):\n' \
                f'{process.log()}'

    def logs(self) -> str:
        """Return the logs of every process started, concatenated."""
        return '\n'.join(f'--- {p.name} (pid {p.pid})\n{p.log()}' for p in self._history)

    def stop_all(self):
        """Stop every process still running (SIGINT to its group, then SIGKILL)."""
        for process in reversed(self._history):
            process.stop(timeout=10.0)


def wait_until(predicate, timeout: float, graph: Graph = None, what='', state=None) -> None:
    """
    Wait for ``predicate()``; on timeout fail with ``what``, ``state()`` and the graph's logs.

    ``state`` (callable returning a str, optional) describes what was seen instead. The
    predicate is looked at again after 0.5 ms, then at doubling intervals up to 20 ms: a
    step's answer (well under a millisecond) is seen when it comes, a long wait costs no CPU.
    """
    deadline = time.monotonic() + timeout
    pause = 0.0005
    while not predicate():
        if graph is not None:
            graph.assert_running()
        if time.monotonic() > deadline:
            logs = graph.logs() if graph is not None else ''
            seen = f' (seen: {state()})' if state is not None else ''
            pytest.fail(f'timed out after {timeout} s waiting for {what}{seen}\n{logs}')
        time.sleep(pause)
        pause = min(2.0 * pause, 0.02)


def first_sample_against_clock(probe: Probe, graph: Graph, msg_type, topic: str, qos,
                               clocks: list, *, period_ns: int) -> tuple:
    """
    Subscribe ``topic`` now; return (its first message's step, /clock steps before and after).

    ``clocks`` is the probe's list of ``/clock`` values [ns] (``Probe.collect``). The probe takes
    its subscriptions' messages in its executor's order, not in the order they arrived: when it
    takes the first sample, ``/clock`` messages published before it may still wait behind it.
    So the plant's ``/clock`` at the sample lies between ``before``, the latest ``/clock`` taken
    before the sample, and ``after``, the first taken after it (with depth 1 the newest that
    arrived; the plant publishes a step's ``/clock`` before its measurement and truth).
    """
    seen = []

    def first(msg):
        if not seen:
            seen.append((msg.step, len(clocks)))
    probe.node.create_subscription(msg_type, topic, first, qos)
    wait_until(lambda: seen, 30.0, graph, f'a first message on {topic}')
    step, taken = seen[0]
    wait_until(lambda: len(clocks) > taken, 30.0, graph, 'a /clock after the first message')
    return step, clocks[taken - 1] // period_ns, clocks[taken] // period_ns


def pause_plant(probe: Probe, clock_ns: list, graph: Graph, *, ahead: int,
                period_ns: int = 500_000) -> int:
    """
    Pause a lockstep plant at least ``ahead`` steps past the latest ``/clock``; return the step.

    ``clock_ns`` is a list the probe appends each ``/clock`` to (in ns). The plant refuses a
    ``max_steps`` it has passed already (a loaded machine can run ahead of the probe by more
    than ``ahead`` steps): the request is then made again twice as far ahead. The paused plant
    repeats the ``/clock`` of ``max_steps`` and goes no further.
    """
    for _ in range(8):
        target = clock_ns[-1] // period_ns + ahead
        result = probe.set_parameters('plant_node', {'max_steps': int(target)})[0]
        if result.successful:
            break
        assert 'not ahead of the plant' in result.reason, result.reason
        ahead *= 2
    else:
        pytest.fail(f'the plant refused every max_steps up to {target}')
    wait_until(lambda: clock_ns[-1] // period_ns >= target, 60.0, graph, f'step {target}')
    republish = probe.get_parameters('plant_node', ['republish_period'])['republish_period']
    time.sleep(2.0 * republish)
    assert clock_ns[-1] // period_ns == target, 'the plant went past max_steps'
    return target

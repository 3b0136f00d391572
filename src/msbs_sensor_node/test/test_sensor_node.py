"""
The installed sensor_node between a scripted publisher and a subscriber in this process.

Needs the workspace environment (``source <install>/setup.bash``); the executable is taken
from ``$MSBS_INSTALL_BASE`` (default the repository's ``install/``). ROS domain ids 21 and 22.
"""

import math
import os
from pathlib import Path
import time

import numpy as np
from numpy.testing import assert_array_equal
import pytest

rclpy = pytest.importorskip('rclpy')

from msbs_bringup.processes import start_node  # noqa: E402
from msbs_core.sensor import params_from_flat, params_to_flat, simulate_sensor  # noqa: E402
from msbs_interfaces.msg import Measurement  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

DT = 0.5e-3
INSTALL_BASE = Path(os.environ.get('MSBS_INSTALL_BASE',
                                   Path(__file__).resolve().parents[3] / 'install'))
EXECUTABLE = INSTALL_BASE / 'msbs_sensor_node' / 'lib' / 'msbs_sensor_node' / 'sensor_node'
PARAMS_FILE = INSTALL_BASE / 'msbs_sensor_node' / 'share' / 'msbs_sensor_node' / 'config' / \
    'sensor.yaml'
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=100)
TIMEOUT = 10.0

# Non-default parameters: every stage of the chain is at work in the node run.
OVERRIDES = {
    'seed': 7,
    'position_noise_std': 5.0e-6,
    'position_bias.front': 1.0e-5,
    'sample_period': 1.0e-3,
    'latency_samples': 2,
    'dropout_probability': 0.1,
    'stuck_at.current_rear.mode': 'hold',
    'stuck_at.current_rear.start_time': 0.05,
}


def _ros_arg(name, value):
    text = repr(float(value)) if isinstance(value, float) else str(value)
    return ['-p', '%s:=%s' % (name, text)]


class Harness:
    """The sensor node process plus a publisher/subscriber node in this process."""

    def __init__(self, domain_id, log_dir, overrides):
        if not EXECUTABLE.exists():
            pytest.fail('sensor_node not installed at %s (set MSBS_INSTALL_BASE)' % EXECUTABLE)
        ros_args = ['--params-file', str(PARAMS_FILE)]
        for name, value in overrides.items():
            ros_args += _ros_arg(name, value)
        self.process = start_node('msbs_sensor_node', 'sensor_node', base=INSTALL_BASE,
                                  log_dir=log_dir, domain_id=domain_id, ros_args=ros_args)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('sensor_node_test_driver', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = []
        self.publisher = self.node.create_publisher(Measurement, 'msbs/plant/measurement', QOS)
        self.node.create_subscription(Measurement, 'msbs/sensor/measurement',
                                      self.received.append, QOS)

    def log(self):
        """Return what the sensor node printed so far."""
        return self.process.log()

    def spin_until(self, condition, timeout=TIMEOUT):
        """Spin until ``condition()`` is true; return it."""
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            if not self.process.alive():
                pytest.fail('sensor_node exited with %s:\n%s'
                            % (self.process.popen.returncode, self.log()))
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def send(self, msg):
        """Publish one clean measurement."""
        self.publisher.publish(msg)

    def call(self, service_type, name, request):
        """Call a service of the sensor node and return its response."""
        client = self.node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=TIMEOUT), name
        future = client.call_async(request)
        assert self.spin_until(future.done), 'no answer from %s' % name
        self.node.destroy_client(client)
        return future.result()

    def set_parameter(self, name, value):
        """Set one parameter of the sensor node; return its SetParametersResult."""
        request = SetParameters.Request(parameters=[Parameter(name=name,
                                                              value=_value(value))])
        return self.call(SetParameters, '/sensor_node/set_parameters', request).results[0]

    def close(self):
        """Stop the node process (SIGINT, then SIGKILL) and shut this process' ROS down."""
        try:
            self.process.stop()
        finally:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.shutdown(context=self.context)


def _value(value):
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


def _clean(step, truth, valid=(True, True, True, True)):
    t = step * DT
    msg = Measurement()
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    msg.step = step
    msg.z_front, msg.z_rear, msg.current_front, msg.current_rear = (float(v) for v in truth)
    (msg.z_front_valid, msg.z_rear_valid, msg.current_front_valid,
     msg.current_rear_valid) = valid
    return msg


def _row(msg):
    return [msg.z_front, msg.z_rear, msg.current_front, msg.current_rear]


def _flags(msg):
    return [msg.z_front_valid, msg.z_rear_valid, msg.current_front_valid,
            msg.current_rear_valid]


def _stamp(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec)


@pytest.fixture
def harness_factory(tmp_path):
    harnesses = []

    def start(domain_id, overrides):
        harness = Harness(domain_id, tmp_path / ('domain_%d' % domain_id), overrides)
        harnesses.append(harness)
        return harness

    yield start
    for harness in harnesses:
        harness.close()


def _scripted_truth(count):
    k = np.arange(count)
    # front end swings out of the field of view, front current out of the ADC range
    return np.column_stack([0.035 * np.sin(2 * np.pi * k / 90), 0.004 * np.cos(k / 9.0),
                            15.0 + 8.0 * np.sin(k / 13.0), -5.0 + np.sin(k / 5.0)])


def _start_lockstep(harness, first):
    """Re-publish step 0 until the node answers (as the plant does at start-up)."""
    sent = 0
    deadline = time.monotonic() + 30.0
    while not harness.received and time.monotonic() < deadline:
        harness.send(first)
        sent += 1
        harness.spin_until(lambda: bool(harness.received), timeout=0.2)
    assert harness.received, 'no output from sensor_node:\n%s' % harness.log()
    return sent


@pytest.mark.graph
def test_node_output_equals_offline_model_message_for_message_and_adds_no_step(
        harness_factory):
    harness = harness_factory(21, OVERRIDES)
    count = 300
    truth = _scripted_truth(count)
    invalid_input_step = 50
    inputs = []
    for k in range(count):
        valid = (True, k != invalid_input_step, True, True)
        inputs.append(_clean(k, truth[k], valid))
    truth[invalid_input_step, 1] = math.nan

    _start_lockstep(harness, inputs[0])
    harness.spin_until(lambda: False, timeout=0.5)  # late answers to earlier step-0 copies
    answered = len(harness.received)
    for repeat in range(1, 3):  # deliberate repeats of step 0 after the node is up
        # one at a time: the loop subscription keeps only the newest message (keep-last 1),
        # so two repeats sent back to back may arrive as one
        harness.send(inputs[0])
        assert harness.spin_until(lambda: len(harness.received) == answered + repeat)
    for k in range(1, count):
        harness.send(inputs[k])
        assert harness.spin_until(lambda: harness.received[-1].step == k), \
            'no output for step %d:\n%s' % (k, harness.log())

    outputs = harness.received
    step_zero = [m for m in outputs if m.step == 0]
    later = [m for m in outputs if m.step != 0]
    # lockstep: exactly one output per input, same step and stamp, no step of its own
    assert [m.step for m in later] == list(range(1, count))
    for msg in outputs:
        assert _stamp(msg) == _stamp(inputs[msg.step])
    # a repeated input re-publishes the same reading (stream and buffer not advanced)
    for msg in step_zero:
        assert_array_equal(_row(msg), _row(step_zero[0]))
        assert _flags(msg) == _flags(step_zero[0])

    unique = [step_zero[0]] + later
    times = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in inputs])
    expected = simulate_sensor(params_from_flat(OVERRIDES), truth, control_period=DT,
                               times=times)
    assert_array_equal(np.array([_row(m) for m in unique]), expected.values)
    assert_array_equal(np.array([_flags(m) for m in unique]), expected.valid)
    # the run went through every stage: latency start-up, dropouts, field of view, hold fault
    assert not expected.valid[:2].any()
    assert (~expected.valid).all(axis=1).sum() >= 10
    assert (~expected.valid[:, 0]).sum() > 50 and expected.valid[:, 0].sum() > 50


@pytest.mark.graph
def test_parameters_are_described_settable_while_running_and_rejected_with_a_reason(
        harness_factory):
    harness = harness_factory(22, {'latency_samples': 0})
    truth = [0.001, -0.002, 10.0, 12.0]
    _start_lockstep(harness, _clean(0, truth))
    assert all(_flags(harness.received[-1]))

    names = sorted(params_to_flat(params_from_flat({})))
    described = harness.call(DescribeParameters, '/sensor_node/describe_parameters',
                             DescribeParameters.Request(names=names)).descriptors
    assert [d.name for d in described] == names
    for descriptor in described:
        assert descriptor.description, descriptor.name
        if descriptor.type in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER):
            assert descriptor.floating_point_range or descriptor.integer_range, descriptor.name

    rejected = {
        'position_noise_std': -1.0e-6,
        'current_noise_std': math.nan,
        'dropout_probability': 1.5,
        'field_of_view.min': 0.5,
        'sample_period': 0.7e-3,
        'stuck_at.z_front.mode': 'sticky',
        'pixel_size': 'seven',
    }
    results = {name: harness.set_parameter(name, value) for name, value in rejected.items()}
    for name, result in results.items():
        assert not result.successful, name
        assert result.reason, name
    reasons = {name: result.reason for name, result in results.items()}
    assert 'field_of_view' in reasons['field_of_view.min']
    assert 'sample_period' in reasons['sample_period']
    assert 'sticky' in reasons['stuck_at.z_front.mode']

    # a dropped measurement is still published, every flag invalid
    assert harness.set_parameter('dropout_probability', 1.0).successful
    harness.send(_clean(1, truth))
    assert harness.spin_until(lambda: harness.received[-1].step == 1)
    assert not any(_flags(harness.received[-1]))
    assert harness.set_parameter('dropout_probability', 0.0).successful
    assert harness.set_parameter('stuck_at.current_rear.value', 2.5).successful
    assert harness.set_parameter('stuck_at.current_rear.mode', 'fixed').successful
    harness.send(_clean(2, truth))
    assert harness.spin_until(lambda: harness.received[-1].step == 2)
    out = harness.received[-1]
    assert all(_flags(out)) and out.current_rear == 2.5
    assert out.z_front == pytest.approx(truth[0], abs=1e-4)

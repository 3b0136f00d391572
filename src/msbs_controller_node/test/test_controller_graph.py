"""
Graph test: plant, sensor and controller in lockstep; live switch pid -> geometric; bogus name.

The executables are taken from the install base in ``MSBS_INSTALL_BASE`` (default the
repository's ``install/``). ``controller_node`` must be installed; ``plant_node`` and
``sensor_node`` are used when installed, otherwise a minimal stand-in inside this test plays
both (the msbs_core plant and sensor model, publishing ``msbs/sensor/measurement`` and stepping
on each command). The test process must run in a sourced environment (msbs_interfaces importable).

Scenario (steady state, so "bumpless" is measurable): the plant starts at rest in equilibrium,
the sensor is noise-free, and the controller's model has a 5 % current-gain error, so at
steady state the integrators hold part of the command. After 0.2 s of pid the strategy is set
to ``geometric`` through ``/controller_node/set_parameters``; the voltage must not jump by 1 %
of v_max. Then ``bogus`` is rejected with a reason naming the valid strategies.
"""

import math
import os
from pathlib import Path
import time

import pytest

try:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
except ImportError as exc:  # pragma: no cover - environment without ROS
    pytest.skip(f'rclpy cannot be imported: {exc}', allow_module_level=True)

from msbs_bringup.processes import start_node  # noqa: E402
from msbs_core.control import STRATEGIES  # noqa: E402
from msbs_interfaces.msg import ControllerStatus, Measurement, VoltageCommand  # noqa: E402

INSTALL_BASE = Path(os.environ.get('MSBS_INSTALL_BASE',
                                   Path(__file__).resolve().parents[3] / 'install'))
DOMAIN_ID = int(os.environ.get('MSBS_TEST_DOMAIN_ID', '33'))
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=100)
V_MAX = 20.0
SWITCH_AFTER_STEP = 400
TOTAL_STEPS = 200000


def _executable(package, name):
    return INSTALL_BASE / package / 'lib' / package / name


class _StandIn:
    """Plant + sensor model in-process: publishes the sensor measurement, steps on commands."""

    def __init__(self, node):
        from msbs_core.params import load_params
        from msbs_core.plant import Plant
        from msbs_core.sensor import SensorModel, SensorParams
        params = load_params()
        self.plant = Plant(params)
        sensor = SensorParams().replace(pixel_size=0.0, position_noise_std=0.0,
                                        current_noise_std=0.0, current_adc_bits=0)
        self.sensor = SensorModel(sensor, control_period=params.timing.control_period)
        self.pub = node.create_publisher(Measurement, 'msbs/sensor/measurement', QOS)
        node.create_subscription(VoltageCommand, 'msbs/controller/command', self._on_command,
                                 QOS)
        self.sample = self.plant.reset()
        self.timer = node.create_timer(0.05, self._publish_first)

    def _publish(self):
        s = self.sample
        r = self.sensor.sample(s.step, s.time, s.z_front, s.z_rear, s.current_front,
                               s.current_rear)
        msg = Measurement()
        total = int(round(s.time * 1e9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(total, 1_000_000_000)
        msg.step = s.step
        msg.z_front, msg.z_rear = r.z_front, r.z_rear
        msg.current_front, msg.current_rear = r.current_front, r.current_rear
        msg.z_front_valid, msg.z_rear_valid = r.z_front_valid, r.z_rear_valid
        msg.current_front_valid, msg.current_rear_valid = (r.current_front_valid,
                                                           r.current_rear_valid)
        self.pub.publish(msg)

    def _publish_first(self):
        if self.sample.step == 0:
            self._publish()

    def _on_command(self, msg):
        if msg.step != self.sample.step or self.sample.step >= TOTAL_STEPS:
            return
        self.sample = self.plant.step((msg.voltage_front, msg.voltage_rear))
        self._publish()


@pytest.fixture
def graph(tmp_path):
    """Start the graph; yield a (node, stand-in) pair; stop every process afterwards."""
    controller = _executable('msbs_controller_node', 'controller_node')
    assert controller.is_file(), (
        f'controller_node not found at {controller}; build and set MSBS_INSTALL_BASE')
    starts = [('msbs_controller_node', 'controller_node',
               ['-p', 'strategy:=pid', '-p', 'model_mismatch.current_gain:=0.95',
                '-p', 'use_sim_time:=true'])]
    plant = _executable('msbs_plant_node', 'plant_node')
    sensor = _executable('msbs_sensor_node', 'sensor_node')
    use_nodes = plant.is_file() and sensor.is_file()
    if use_nodes:
        starts.append(('msbs_plant_node', 'plant_node',
                       ['-p', 'mode:=lockstep', '-p', 'republish_period:=0.05',
                        '-p', f'max_steps:={TOTAL_STEPS}']))
        starts.append(('msbs_sensor_node', 'sensor_node',
                       ['-p', 'pixel_size:=0.0', '-p', 'position_noise_std:=0.0',
                        '-p', 'current_noise_std:=0.0', '-p', 'current_adc_bits:=0']))
    procs = []
    stand_in = None
    rclpy.init(domain_id=DOMAIN_ID)
    node = rclpy.create_node('controller_graph_test')
    try:
        for package, executable, ros_args in starts:
            procs.append(start_node(package, executable, ros_args=ros_args, log_dir=tmp_path,
                                    domain_id=DOMAIN_ID, base=INSTALL_BASE))
        stand_in = None if use_nodes else _StandIn(node)
        yield node, procs, tmp_path
    finally:
        for proc in reversed(procs):
            proc.stop()
        node.destroy_node()
        rclpy.try_shutdown()
        del stand_in


def _set_strategy(node, client, value, timeout=10.0):
    request = SetParameters.Request()
    request.parameters = [Parameter(name='strategy', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value))]
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    assert future.done(), 'SetParameters call timed out'
    return future.result().results[0]


def _spin_until(node, predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    return predicate()


def test_live_switch_pid_to_geometric_is_accepted_logged_and_bumpless(graph):
    node, procs, log_dir = graph
    statuses = {}
    node.create_subscription(ControllerStatus, 'msbs/controller/status',
                             lambda m: statuses.setdefault(m.step, m), QOS)
    client = node.create_client(SetParameters, '/controller_node/set_parameters')
    assert client.wait_for_service(timeout_sec=20.0), 'controller_node did not come up'

    assert _spin_until(node, lambda: len(statuses) > SWITCH_AFTER_STEP, 60.0), \
        f'lockstep did not advance ({len(statuses)} steps)'
    result = _set_strategy(node, client, 'geometric')
    assert result.successful, result.reason

    def switched():
        return any(s.switch_count == 1 for s in statuses.values())

    assert _spin_until(node, switched, 30.0), 'no switch appeared on the status topic'
    k = min(step for step, s in statuses.items() if s.switch_count == 1)
    assert _spin_until(node, lambda: max(statuses) >= k + 20, 30.0)
    after = statuses[k]
    assert (after.strategy, after.previous_strategy) == ('geometric', 'pid')
    assert after.last_switch_stamp.sec + after.last_switch_stamp.nanosec > 0
    before = statuses[k - 1]
    assert before.strategy == 'pid' and before.switch_count == 0
    assert not before.failsafe_active and not after.failsafe_active
    jump = max(abs(after.voltage_front - before.voltage_front),
               abs(after.voltage_rear - before.voltage_rear))
    drift = max(abs(statuses[k - 1].voltage_front - statuses[k - 2].voltage_front),
                abs(statuses[k - 1].voltage_rear - statuses[k - 2].voltage_rear))
    assert jump < 0.01 * V_MAX, f'voltage jump {jump} V at the switch (drift {drift} V)'
    for j in range(k, k + 20):             # and the geometric loop continues smoothly
        assert statuses[j].strategy == 'geometric'
        # within 2 % of V_MAX: the designed geometric gains (kp_z 3178 A/m, through the
        # current loop's 5.8 V/A) turn one 14 um quantization step into ~0.2 V by themselves
        assert abs(statuses[j].voltage_front - statuses[j - 1].voltage_front) < 0.02 * V_MAX
    assert after.error_names == ['e_zc', 'e_theta'] and after.error_units == ['m', 'rad']
    assert len(after.state_estimate) == 6 and all(map(math.isfinite, after.state_estimate))

    rejected = _set_strategy(node, client, 'bogus')
    assert not rejected.successful
    for name in STRATEGIES:
        assert name in rejected.reason
    last = max(statuses)
    assert _spin_until(node, lambda: max(statuses) > last + 10, 30.0)
    assert statuses[max(statuses)].strategy == 'geometric'
    assert statuses[max(statuses)].switch_count == 1
    for proc in procs:
        assert proc.alive(), f'{proc.name} died: {proc.log()}'
    log = procs[0].log()
    assert 'strategy switch pid -> geometric' in log

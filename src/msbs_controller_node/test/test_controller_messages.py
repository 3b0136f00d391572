"""
The controller node's command and status carry what the core's ``Controller.update`` gives.

A controller node in this process (own context, domain 36) is handed serialized measurements
of a closed loop (the core's plant and sensor, with dropouts and a lost channel) through its
subscription callback; what it publishes is read back with ``rclpy.serialization``. A second
``Controller``, fed the same measurements through the public ``update`` and switched at the
same instant, is the reference: every field of every command and status must be its value
(a value that does not apply, NaN in the core, is 0.0 in the message).
"""

import math
import os

import numpy as np
import pytest

try:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message
except ImportError as exc:  # pragma: no cover - environment without ROS
    pytest.skip(f'rclpy cannot be imported: {exc}', allow_module_level=True)

from msbs_controller_node.controller_node import ControllerNode  # noqa: E402
from msbs_core.control.controller import Controller  # noqa: E402
from msbs_core.params import load_params  # noqa: E402
from msbs_core.plant import Plant  # noqa: E402
from msbs_core.sensor import SensorModel, SensorParams  # noqa: E402
from msbs_interfaces.msg import ControllerStatus, Measurement, VoltageCommand  # noqa: E402
from msbs_ros_common.stamps import ns_from_seconds, stamp_from_ns  # noqa: E402

DOMAIN_ID = 36
PARAMS = load_params()
DT_NS = int(round(PARAMS.timing.control_period * 1e9))
STEPS = 160
#: step -> strategy set on the node (and switched on the reference) before that step
SWITCHES = {40: 'geometric', 100: 'feedback_decoupling'}
#: steps whose rear position is lost (valid false)
LOST = range(70, 74)


@pytest.fixture
def controller():
    """Yield a controller node (pid, no sim time) in a context of its own."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = ControllerNode(context=context,
                          parameter_overrides=[Parameter('strategy', value='pid')])
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _measurement(step, reading, lost):
    message = Measurement(step=step, z_front=reading.z_front, z_rear=reading.z_rear,
                          current_front=reading.current_front,
                          current_rear=reading.current_rear,
                          z_front_valid=reading.z_front_valid,
                          z_rear_valid=reading.z_rear_valid and not lost,
                          current_front_valid=reading.current_front_valid,
                          current_rear_valid=reading.current_rear_valid)
    stamp_from_ns(step * DT_NS, message.header.stamp)
    return message


def _applicable(value):
    return float(value) if math.isfinite(value) else 0.0


def test_every_command_and_status_field_is_the_controllers_value(controller):
    sent = {'command': [], 'status': []}
    controller.command_pub.publish = sent['command'].append
    controller.status_pub.publish = sent['status'].append
    reference = Controller(PARAMS, strategy='pid')
    plant = Plant(PARAMS, pitch0=math.radians(0.2))
    sensor = SensorModel(SensorParams(seed=9, dropout_probability=0.05),
                         control_period=PARAMS.timing.control_period)
    sample = plant.sample()
    expected = []
    for k in range(STEPS):
        t = k * DT_NS * 1e-9
        if k in SWITCHES:
            result = controller.set_parameters([Parameter('strategy', value=SWITCHES[k])])
            assert result[0].successful
            reference.switch(SWITCHES[k], (k - 1) * DT_NS * 1e-9)   # the last stamp seen
        reading = sensor.sample(k, t, sample.z_front, sample.z_rear, sample.current_front,
                                sample.current_rear)
        message = _measurement(k, reading, k in LOST)
        controller._on_measurement(serialize_message(message))
        out = reference.update(k, t, (message.z_front, message.z_rear),
                               (message.current_front, message.current_rear),
                               (message.z_front_valid, message.z_rear_valid,
                                message.current_front_valid, message.current_rear_valid))
        expected.append(out)
        sample = plant.step(out.voltage)
    commands = [deserialize_message(data, VoltageCommand) for data in sent['command']]
    statuses = [deserialize_message(data, ControllerStatus) for data in sent['status']]
    assert [c.step for c in commands] == [s.step for s in statuses] == list(range(STEPS))
    for k, (out, command, status) in enumerate(zip(expected, commands, statuses)):
        assert (command.voltage_front, command.voltage_rear) == tuple(out.voltage), k
        assert (command.header.stamp.sec, command.header.stamp.nanosec) == \
            divmod(k * DT_NS, 1_000_000_000), k
        assert status.strategy == out.strategy, k
        assert status.previous_strategy == out.previous_strategy, k
        assert status.switch_count == out.switch_count, k
        stamp = status.last_switch_stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == \
            ns_from_seconds(out.last_switch_time), k
        assert tuple(status.error_names) == out.error_names, k
        assert tuple(status.error_units) == out.error_units, k
        assert list(status.errors) == [_applicable(e) for e in out.errors], k
        assert [status.current_demand_front, status.current_demand_rear] == \
            [_applicable(d) for d in out.current_demand], k
        assert [status.voltage_front, status.voltage_rear] == list(out.voltage), k
        assert [status.voltage_saturated_front, status.voltage_saturated_rear] == \
            list(out.voltage_saturated), k
        assert status.failsafe_active == out.failsafe_active, k
        assert status.measurement_valid == out.measurement_valid, k
        assert status.invalid_measurements == out.invalid_measurements, k
        assert status.stale_measurements == out.stale_measurements, k
        assert np.array_equal(status.state_estimate,
                              [_applicable(x) for x in out.state_estimate]), k
        assert status.z_cm_estimate == _applicable(out.z_cm_estimate), k
        assert status.pitch_estimate == _applicable(out.pitch_estimate), k
    # the run went through what the fields report: both switches, a lost channel, NaN demands
    seen = [s.strategy for s in statuses]
    assert sorted(set(seen), key=seen.index) == ['pid', 'geometric', 'feedback_decoupling']
    assert statuses[-1].switch_count == 2 and statuses[-1].previous_strategy == 'geometric'
    assert not all(s.measurement_valid for s in statuses[70:74])
    assert any(math.isnan(d) for d in expected[-1].current_demand)

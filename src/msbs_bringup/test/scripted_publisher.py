"""
Publish N lockstep steps of every topic the recorder records, as the loop nodes do, then exit.

Usage: ``scripted_publisher.py N`` (run in a sourced environment; a test helper). Step k
carries stamp k * DT and step index k on every stamped message; the controller status switches
from ``pid`` to ``geometric`` at step N // 2. The per-step messages go where the recorder reads
them, the record taps: three nodes named as the loop nodes each append their messages to a
:class:`msbs_ros_common.record_tap.RecordTap` (``msbs/record/<node name>``, ``TAP_STEPS``
steps per RecordBatch, what is left published at the end). N parameter events come from node
``EVENT_NODE`` on ``/parameter_events``. Exit code 0 once all messages are published, 3 if
the recorder was not discovered in time.

"""

import sys
import time

from builtin_interfaces.msg import Time
from msbs_interfaces.msg import ControllerStatus, Measurement, PlantTruth, VoltageCommand
from msbs_ros_common.record_tap import RecordTap
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from msbs_ros_common.environment import apply_ros_defaults  # noqa: I100
import rclpy
from rclpy.qos import qos_profile_parameter_events
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

DT = 0.0005
EVENT_NODE = '/scripted_publisher_events'
#: Steps per RecordBatch: 7 divides no N of the tests, so the last batch is not full.
TAP_STEPS = 7
#: The loop nodes' names and recorded topics, in the order of :func:`_messages`' step.
TAPS = (('plant_node', ('/clock', 'msbs/plant/truth', 'msbs/plant/measurement')),
        ('sensor_node', ('msbs/sensor/measurement',)),
        ('controller_node', ('msbs/controller/command', 'msbs/controller/status')))


def _stamp(k):
    ns = int(round(k * DT * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _messages(k, n):
    stamp = _stamp(k)
    truth = PlantTruth(step=k, variant='linear', z_cm=1e-3 * k, pitch=1e-4,
                       z_front=2e-3, z_rear=-2e-3, current_front=1.5, current_rear=1.4)
    truth.header.stamp = stamp
    clean = Measurement(step=k, z_front=2e-3, z_rear=-2e-3, current_front=1.5,
                        current_rear=1.4, z_front_valid=True, z_rear_valid=True,
                        current_front_valid=True, current_rear_valid=True)
    clean.header.stamp = stamp
    measured = Measurement(step=k, z_front=2.1e-3, z_rear=-1.9e-3, current_front=1.5,
                           current_rear=1.4, z_front_valid=True, z_rear_valid=True,
                           current_front_valid=True, current_rear_valid=True)
    measured.header.stamp = stamp
    command = VoltageCommand(step=k, voltage_front=0.1 * k, voltage_rear=-0.1 * k)
    command.header.stamp = stamp
    switched = k >= n // 2
    status = ControllerStatus(
        step=k, strategy='geometric' if switched else 'pid',
        previous_strategy='pid' if switched else '', switch_count=1 if switched else 0,
        error_names=['e_front', 'e_rear'], errors=[1e-3, -1e-3], error_units=['m', 'm'],
        current_demand_front=float('nan'), current_demand_rear=float('nan'),
        voltage_front=0.1 * k, voltage_rear=-0.1 * k, measurement_valid=True,
        state_estimate=[0.0] * 6)
    status.header.stamp = stamp
    if switched:
        status.last_switch_stamp = _stamp(n // 2)
    event = ParameterEvent(stamp=stamp, node=EVENT_NODE, changed_parameters=[Parameter(
        name='step', value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                          integer_value=k))])
    return (Clock(clock=stamp), truth, clean, measured, command, status, event)


def main():
    """Publish the steps once the recorder reads every tap and the parameter events."""
    n = int(sys.argv[1])
    apply_ros_defaults()
    rclpy.init()
    node = rclpy.create_node('scripted_publisher')
    events = node.create_publisher(ParameterEvent, '/parameter_events',
                                   qos_profile_parameter_events)
    loop_nodes = [rclpy.create_node(name) for name, _ in TAPS]
    taps = [RecordTap(loop_node, topics, steps=TAP_STEPS)
            for loop_node, (_, topics) in zip(loop_nodes, TAPS)]
    # (tap, topic index in the tap) of each message of a step, in the order of _messages
    where = [(tap, index) for tap, (_, topics) in zip(taps, TAPS) for index in range(len(topics))]
    publishers = [tap.publisher for tap in taps] + [events]
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() < 1 for p in publishers):
        if time.monotonic() > deadline:
            print('recorder not discovered', flush=True)
            return 3
        time.sleep(0.05)
    time.sleep(0.5)
    for k in range(n):
        *step, event = _messages(k, n)
        for (tap, index), msg in zip(where, step):
            tap.add(index, serialize_message(msg))
        for tap in taps:
            tap.end_step()
        events.publish(event)
        time.sleep(0.002)
    for tap in taps:
        tap.flush()
    time.sleep(1.0)
    for loop_node in loop_nodes:
        loop_node.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown()
    print(f'published {n} steps', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Node test: ``start_step`` and the ``max_steps`` pause that lets a runner act at an exact step.

With ``start_step`` = 100 and ``max_steps`` = 110 the plant publishes the truth of steps
100..109, integrates to 110 and publishes only its ``/clock``; raising ``max_steps`` through the
SetParameters service (what ``ros2 param set`` calls) releases the withheld step 110. A
``max_steps`` whose truth is published already cannot pause the plant there and is refused.
"""

import os
from pathlib import Path
import time

from msbs_bringup.processes import start_node
import pytest

try:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
except ImportError as exc:  # pragma: no cover - environment without ROS
    pytest.skip(f'rclpy cannot be imported: {exc}', allow_module_level=True)

INSTALL_BASE = Path(os.environ.get('MSBS_INSTALL_BASE',
                                   Path(__file__).resolve().parents[3] / 'install'))
DOMAIN_ID = int(os.environ.get('MSBS_TEST_DOMAIN_ID', '11')) + 2
PERIOD_NS = 500_000
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=100)


def test_plant_pauses_at_max_steps_resumes_when_raised_and_refuses_a_step_already_out(
        tmp_path):
    from msbs_interfaces.msg import PlantTruth, VoltageCommand
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rosgraph_msgs.msg import Clock

    proc = start_node('msbs_plant_node', 'plant_node', name='plant', base=INSTALL_BASE,
                      log_dir=tmp_path, domain_id=DOMAIN_ID,
                      ros_args=['-p', 'republish_period:=0.05', '-p', 'start_step:=100',
                                '-p', 'max_steps:=110'])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('plant_pause_tester', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clocks, truths = [], []
    node.create_subscription(Clock, '/clock', clocks.append, QOS)
    node.create_subscription(PlantTruth, 'msbs/plant/truth', truths.append, QOS)
    pub = node.create_publisher(VoltageCommand, 'msbs/controller/command', QOS)
    answered = set()

    def spin_for(seconds, until=lambda: False):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not until():
            assert proc.alive(), 'plant_node died:\n' + proc.log()
            executor.spin_once(timeout_sec=0.01)
            for t in list(truths):  # answer each published step once, at the bias voltages
                if t.step not in answered:
                    answered.add(t.step)
                    msg = VoltageCommand(step=t.step, voltage_front=t.voltage_front,
                                         voltage_rear=t.voltage_rear)
                    msg.header = t.header
                    pub.publish(msg)
        return until()

    def clock_ns():
        return max((c.clock.sec * 10**9 + c.clock.nanosec for c in clocks), default=-1)

    try:
        assert spin_for(30.0, lambda: clock_ns() == 110 * PERIOD_NS), 'no pause at 110'
        spin_for(0.3)
        assert sorted({t.step for t in truths}) == list(range(100, 110))
        assert clock_ns() == 110 * PERIOD_NS

        client = node.create_client(SetParameters, '/plant/set_parameters')
        assert client.wait_for_service(timeout_sec=10.0)

        def set_max_steps(steps):
            value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=steps)
            future = client.call_async(SetParameters.Request(
                parameters=[Parameter(name='max_steps', value=value)]))
            assert spin_for(10.0, future.done)
            return future.result().results[0]

        assert set_max_steps(115).successful
        assert spin_for(10.0, lambda: clock_ns() == 115 * PERIOD_NS)
        spin_for(0.3)
        assert sorted({t.step for t in truths}) == list(range(100, 115))
        for t in truths:
            assert t.header.stamp.sec * 10**9 + t.header.stamp.nanosec == t.step * PERIOD_NS
        # paused at 115 (its truth withheld): 115 again is the pause itself, 114 is behind
        assert set_max_steps(115).successful
        refused = set_max_steps(114)
        assert not refused.successful and 'step 115 is published already' in refused.reason
        spin_for(0.3)
        assert clock_ns() == 115 * PERIOD_NS and max(t.step for t in truths) == 114
        # running past step 130: 120 is behind
        assert set_max_steps(0).successful
        assert spin_for(10.0, lambda: max(t.step for t in truths) >= 130)
        refused = set_max_steps(120)
        assert not refused.successful and 'not ahead of the plant' in refused.reason
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        proc.stop()

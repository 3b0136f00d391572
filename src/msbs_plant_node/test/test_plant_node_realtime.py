"""
Node test: the installed plant_node in real-time mode (fail-safe, missed commands, parameters).

Same environment rules as test_plant_node_lockstep.py (``MSBS_INSTALL_BASE``).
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
EXECUTABLE = INSTALL_BASE / 'msbs_plant_node' / 'lib' / 'msbs_plant_node' / 'plant_node'
DOMAIN_ID = int(os.environ.get('MSBS_TEST_DOMAIN_ID', '11')) + 1
# Deep enough for the 2 kHz truth stream while the test process is descheduled on a loaded
# machine: the consecutive-step check must see every message the plant published.
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10000)


@pytest.fixture
def realtime_process(tmp_path):
    """Start the installed plant_node in real-time mode; stop it afterwards."""
    assert EXECUTABLE.is_file(), f'plant_node executable not found at {EXECUTABLE}'
    proc = start_node('msbs_plant_node', 'plant_node', base=INSTALL_BASE, log_dir=tmp_path,
                      domain_id=DOMAIN_ID,
                      ros_args=['-p', 'mode:=realtime', '-p', 'failsafe_timeout:=0.2',
                                '-p', 'command_timeout:=0.002'])
    try:
        yield proc
    finally:
        proc.stop()


def test_realtime_failsafe_missed_commands_and_parameter_validation(realtime_process):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from msbs_interfaces.msg import PlantTruth, VoltageCommand
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('plant_realtime_tester', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    truths = []
    node.create_subscription(PlantTruth, 'msbs/plant/truth', truths.append, QOS)
    pub = node.create_publisher(VoltageCommand, 'msbs/controller/command', QOS)
    client = node.create_client(SetParameters, '/plant_node/set_parameters')

    def spin_until(cond, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                return True
            assert realtime_process.alive(), 'plant_node died: ' + realtime_process.log()
            executor.spin_once(timeout_sec=0.01)
        return cond()

    def set_param(name, value):
        p = Parameter(name=name)
        if isinstance(value, str):
            p.value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        else:
            p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        future = client.call_async(SetParameters.Request(parameters=[p]))
        assert spin_until(future.done, 10.0)
        return future.result().results[0]

    try:
        # no command at all: after failsafe_timeout the fail-safe (0 V) applies
        assert spin_until(lambda: any(t.failsafe_active for t in truths), 30.0)
        t = [t for t in truths if t.failsafe_active][-1]
        assert t.voltage_front == 0.0 and t.voltage_rear == 0.0
        # commands at ~50 Hz: fail-safe cleared, ticks without a fresh command counted missed
        start = len(truths)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            pub.publish(VoltageCommand(voltage_front=1.5, voltage_rear=1.5))
            spin_until(lambda: False, 0.02)
        recent = truths[start:]
        assert not recent[-1].failsafe_active
        assert recent[-1].voltage_front == 1.5
        assert recent[-1].commands_missed > recent[0].commands_missed
        # time advances by one period per tick
        steps = [t.step for t in recent]
        assert steps == list(range(steps[0], steps[0] + len(steps)))

        assert spin_until(client.service_is_ready, 10.0)
        bad = set_param('variant', 'quadratic')
        assert not bad.successful and 'variant' in bad.reason
        bad = set_param('initial_z_cm', 0.5)
        assert not bad.successful
        ok = set_param('dynamic_pressure', 2500.0)
        assert ok.successful
        assert spin_until(lambda: truths[-1].dynamic_pressure == 2500.0, 5.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

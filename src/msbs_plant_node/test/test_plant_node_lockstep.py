"""
Node test: the installed plant_node in lockstep with a scripted command publisher.

The executable is taken from the install base in ``MSBS_INSTALL_BASE`` (default
the repository's ``install/``). The test process must run in a sourced environment (msbs_interfaces
importable); it only skips when rclpy itself cannot be imported.
"""

import math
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
DOMAIN_ID = int(os.environ.get('MSBS_TEST_DOMAIN_ID', '11'))
PERIOD_NS = 500_000
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=100)


@pytest.fixture
def plant_process(tmp_path):
    """Start the installed plant_node (lockstep) in its own process group; stop it afterwards."""
    assert EXECUTABLE.is_file(), (
        f'plant_node executable not found at {EXECUTABLE}; build the workspace and set '
        'MSBS_INSTALL_BASE to its install base')
    proc = start_node('msbs_plant_node', 'plant_node', base=INSTALL_BASE, log_dir=tmp_path,
                      domain_id=DOMAIN_ID,
                      ros_args=['-p', 'mode:=lockstep', '-p', 'republish_period:=0.05',
                                '-p', 'max_steps:=1000'])
    try:
        yield proc
    finally:
        proc.stop()


def test_lockstep_advances_one_step_per_command_and_clock_by_the_period(plant_process):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        from msbs_interfaces.msg import Measurement, PlantTruth, VoltageCommand
        from rosgraph_msgs.msg import Clock
    except ImportError as exc:
        pytest.fail(f'msbs_interfaces not importable (source the install setup): {exc}')

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('plant_lockstep_tester', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clocks, truths, meas = [], [], []
    node.create_subscription(Clock, '/clock', clocks.append, QOS)
    node.create_subscription(PlantTruth, 'msbs/plant/truth', truths.append, QOS)
    node.create_subscription(Measurement, 'msbs/plant/measurement', meas.append, QOS)
    pub = node.create_publisher(VoltageCommand, 'msbs/controller/command', QOS)

    def spin_until(cond, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                return True
            assert plant_process.alive(), 'plant_node died: ' + plant_process.log()
            executor.spin_once(timeout_sec=0.02)
        return cond()

    def send(step, u_f, u_b):
        msg = VoltageCommand()
        sec, nsec = divmod(step * PERIOD_NS, 1_000_000_000)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.step = step
        msg.voltage_front = u_f
        msg.voltage_rear = u_b
        pub.publish(msg)

    def latest_step():
        return max((t.step for t in truths), default=-1)

    try:
        assert spin_until(lambda: truths and meas and clocks, 30.0), 'no step 0 published'
        # before the first command: step 0 re-published, time does not advance
        assert spin_until(lambda: len(truths) >= 3, 5.0)
        assert {t.step for t in truths} == {0}
        assert {(c.clock.sec, c.clock.nanosec) for c in clocks} == {(0, 0)}
        bias = (truths[0].voltage_front, truths[0].voltage_rear)

        n_steps = 60
        nan_step = 20
        for k in range(n_steps):
            u = (math.nan, bias[1]) if k == nan_step else bias
            if k == 30:
                send(k + 7, *bias)  # a command for a wrong step must be ignored
                spin_until(lambda: False, 0.2)
                assert latest_step() == k
            send(k, *u)
            assert spin_until(lambda: latest_step() >= k + 1, 10.0), f'no step {k + 1}'
            assert latest_step() == k + 1
        # no command: no advance
        spin_until(lambda: False, 0.3)
        assert latest_step() == n_steps

        steps = sorted({t.step for t in truths})
        assert steps == list(range(n_steps + 1))
        stamps = sorted({(c.clock.sec * 1_000_000_000 + c.clock.nanosec) for c in clocks})
        assert stamps == [k * PERIOD_NS for k in range(n_steps + 1)]
        for t in truths:
            assert t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec \
                == t.step * PERIOD_NS
            assert all(math.isfinite(v) for v in (t.z_cm, t.pitch, t.current_front,
                                                  t.current_rear, t.z_front, t.z_rear))
        for m in meas:
            assert m.z_front_valid and m.z_rear_valid
            assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec \
                == m.step * PERIOD_NS
        by_step = {t.step: t for t in truths}
        # the round trip of each command: measurement of step k published -> command k taken
        assert by_step[0].command_latency == -1.0 and by_step[0].late_ticks == 0
        for k in range(1, n_steps + 1):
            t = by_step[k]
            assert t.command_step == k - 1 and t.late_ticks == 0
            assert 0.0 < t.command_latency < 10.0, (k, t.command_latency)
        assert by_step[nan_step].commands_rejected == 0
        assert by_step[nan_step + 1].commands_rejected == 1
        assert by_step[nan_step + 1].voltage_front == pytest.approx(bias[0])
        assert by_step[n_steps].commands_rejected == 1
        # held at the equilibrium voltages the model stays (nearly) where it started
        assert abs(by_step[n_steps].z_cm - by_step[0].z_cm) < 1e-6

        # reset service: back to step 0 and the initial state
        from std_srvs.srv import Trigger
        client = node.create_client(Trigger, 'msbs/plant/reset')
        assert spin_until(client.service_is_ready, 10.0)
        n_before = len(truths)
        future = client.call_async(Trigger.Request())
        assert spin_until(future.done, 10.0) and future.result().success
        assert spin_until(lambda: len(truths) > n_before, 5.0)
        after = truths[n_before]
        assert after.step == 0 and after.header.stamp.sec == 0
        assert after.header.stamp.nanosec == 0
        assert (after.z_cm, after.pitch, after.current_front) == \
            (truths[0].z_cm, truths[0].pitch, truths[0].current_front)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

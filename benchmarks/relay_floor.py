"""
The DDS floor of the lockstep loop: a bare rclpy relay plant -> sensor -> controller -> plant.

Three processes exchange the graph's own messages with the graph's QoS (reliable, keep-last 100)
and do no work in their callbacks: the "plant" publishes /clock, PlantTruth and Measurement of
step k and, on the VoltageCommand of step k, publishes step k+1; the "sensor" republishes the
Measurement; the "controller" answers with a VoltageCommand and a ControllerStatus. The wall time
per step of this loop is the floor the real graph is compared with (benchmarks/run_all.py).

With ``--lean`` the two relays take their input with ``msbs_ros_common.loop.spin_loop`` (the
nodes' own lean wait loop) instead of ``rclpy.spin``: the floor of the transport the graph
nodes use. With ``--with-tap`` a fourth process subscribes to the six topics of a step with
the recorder's QoS and takes them off its subscriptions every 10 ms as the recorder does,
writing nothing: the floor of a recorded loop, i.e. what the extra reader of every topic costs
the relays. The plant end publishes the measurement of a step first, as the plant node does.

    python benchmarks/relay_floor.py --steps 5000          # prints the figures
    python benchmarks/relay_floor.py --steps 5000 --with-tap
    python benchmarks/relay_floor.py --role sensor          # one relay process (internal)
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import time

ROLES = ('sensor', 'controller')
TAP_TOPICS = (('/clock', 'rosgraph_msgs.msg', 'Clock'),
              ('msbs/plant/truth', 'msbs_interfaces.msg', 'PlantTruth'),
              ('msbs/plant/measurement', 'msbs_interfaces.msg', 'Measurement'),
              ('msbs/sensor/measurement', 'msbs_interfaces.msg', 'Measurement'),
              ('msbs/controller/command', 'msbs_interfaces.msg', 'VoltageCommand'),
              ('msbs/controller/status', 'msbs_interfaces.msg', 'ControllerStatus'))


def _qos(kind='pub'):
    """Return the graph's QoS: the nodes' publisher profile, or the loop's subscription one."""
    from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
    return PUBLISHER_QOS if kind == 'pub' else LOOP_QOS


def run_relay(role, lean=False):
    """Run one relay process (sensor or controller) until SIGINT; ``lean``: spin_loop."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from msbs_interfaces.msg import ControllerStatus, Measurement, VoltageCommand
    rclpy.init()
    node = rclpy.create_node(f'relay_{role}')
    inputs = []

    def subscribe(msg_type, topic, callback, qos):
        if lean:
            from msbs_ros_common.loop import LoopInput
            inputs.append(LoopInput(node, msg_type, topic, callback, qos))
        else:
            node.create_subscription(msg_type, topic, callback, qos)
    if role == 'sensor':
        pub = node.create_publisher(Measurement, 'msbs/sensor/measurement', _qos())
        subscribe(Measurement, 'msbs/plant/measurement', pub.publish, _qos('sub'))
    else:
        cmd_pub = node.create_publisher(VoltageCommand, 'msbs/controller/command', _qos())
        status_pub = node.create_publisher(ControllerStatus, 'msbs/controller/status', _qos())
        status = ControllerStatus(strategy='pid', error_names=['e_front', 'e_rear'],
                                  errors=[0.0, 0.0], error_units=['m', 'm'])

        def answer(msg):
            cmd_pub.publish(VoltageCommand(header=msg.header, step=msg.step))
            status.header = msg.header
            status.step = msg.step
            status_pub.publish(status)
        subscribe(Measurement, 'msbs/sensor/measurement', answer, _qos('sub'))
    try:
        if inputs:
            from msbs_ros_common.loop import spin_loop
            spin_loop(node, inputs)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_tap():
    """Take the six topics off executor-less subscriptions every 10 ms, as the recorder does."""
    import importlib
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from msbs_ros_common.loop import LoopInput
    from msbs_ros_common.qos import RECORDER_QOS
    rclpy.init()
    node = rclpy.create_node('relay_tap')
    taps = []
    for topic, module, name in TAP_TOPICS:
        taps.append(LoopInput(node, getattr(importlib.import_module(module), name), topic,
                              lambda _data: None, RECORDER_QOS, raw=True,
                              host=taps[0].host if taps else None))

    def drain():
        for tap in taps:
            tap.drain()
    node.create_timer(0.01, drain)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for tap in taps:
            tap.destroy()
        node.destroy_node()
        rclpy.try_shutdown()


class _FloorDone(Exception):
    """Ends the lean plant end's spin_loop."""


def _spin_lean(node, command_input, state, total, deadline, publish):
    """Serve the plant end with spin_loop until ``total`` steps or the deadline."""
    from msbs_ros_common.loop import LoopTick, spin_loop

    answer = command_input.callback

    def on_command(msg):
        answer(msg)
        if state['k'] > total:
            raise _FloorDone

    def every_half_second():
        if time.monotonic() > deadline:
            raise _FloorDone
        if state['k'] == 0:
            publish(0)
    command_input.callback = on_command
    try:
        spin_loop(node, [command_input], tick=LoopTick(0.5, every_half_second))
    except _FloorDone:
        pass


def measure_floor(steps: int, *, domain_id: int, warmup: int = 200, dt: float = 0.5e-3,
                  with_tap: bool = False, lean: bool = False):
    """
    Run the relay loop for ``steps`` steps; return wall seconds per step and percentiles.

    The plant end runs in this process; sensor and controller relays in their own processes;
    with ``with_tap``, a bare recording tap (:func:`run_tap`) in a fourth; with ``lean`` the
    relays and this plant end take their input through ``msbs_ros_common.loop``.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from msbs_interfaces.msg import Measurement, PlantTruth, VoltageCommand
    from rosgraph_msgs.msg import Clock
    from msbs_ros_common.stamps import stamp_from_ns
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                            'LOCALHOST'))
    roles = ROLES + (('tap',) if with_tap else ())
    procs = [subprocess.Popen([sys.executable, __file__, '--role', role]
                              + (['--lean'] if lean and role != 'tap' else []), env=env,
                              start_new_session=True) for role in roles]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('relay_plant', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clock_pub = node.create_publisher(Clock, '/clock', _qos())
    truth_pub = node.create_publisher(PlantTruth, 'msbs/plant/truth', _qos())
    meas_pub = node.create_publisher(Measurement, 'msbs/plant/measurement', _qos())
    state = {'k': 0, 'times': []}
    total = warmup + steps

    def publish(k):
        ns = int(round(k * dt * 1e9))
        clock = Clock()
        stamp_from_ns(ns, clock.clock)
        meas = Measurement(step=k)
        meas.header.stamp = clock.clock
        meas_pub.publish(meas)
        clock_pub.publish(clock)
        truth = PlantTruth(step=k, variant='nonlinear')
        truth.header.stamp = clock.clock
        truth_pub.publish(truth)

    def on_command(msg):
        if msg.step != state['k']:
            return
        state['times'].append(time.perf_counter())
        state['k'] += 1
        if state['k'] <= total:
            publish(state['k'])
    command_input = None
    if lean:
        from msbs_ros_common.loop import LoopInput
        command_input = LoopInput(node, VoltageCommand, 'msbs/controller/command', on_command,
                                  _qos('sub'))
    else:
        node.create_subscription(VoltageCommand, 'msbs/controller/command', on_command,
                                 _qos('sub'))
    try:
        deadline = time.monotonic() + 30.0
        while (meas_pub.get_subscription_count() < (2 if with_tap else 1) or
               node.count_publishers('msbs/controller/command') < 1 or
               (command_input is not None and
                command_input.subscription.get_publisher_count() < 1)):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('relay processes did not come up')
        time.sleep(0.5)
        publish(0)
        deadline = time.monotonic() + 60.0 + steps * 0.01
        last_publish = time.monotonic()
        if command_input is not None:
            _spin_lean(node, command_input, state, total, deadline, publish)
        while state['k'] <= total and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if state['k'] == 0 and time.monotonic() - last_publish > 0.5:
                publish(0)
                last_publish = time.monotonic()
    finally:
        for proc in procs:
            try:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(proc.pid, signal.SIGKILL)
        executor.shutdown()
        if command_input is not None:
            command_input.destroy()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    times = state['times'][warmup:]
    if len(times) < 2:
        raise RuntimeError('relay loop made no progress')
    import numpy as np
    periods = np.diff(np.asarray(times))
    return {
        'steps': int(periods.size),
        'wall_per_step_s': float(periods.mean()),
        'p50_s': float(np.percentile(periods, 50)),
        'p99_s': float(np.percentile(periods, 99)),
        'max_s': float(periods.max()),
        'real_time_factor': float(dt / periods.mean()),
    }


def main(argv=None):
    """Print the floor figures (JSON), or run one relay role."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', choices=ROLES + ('tap',))
    parser.add_argument('--lean', action='store_true',
                        help='relays take their input with msbs_ros_common.loop.spin_loop')
    parser.add_argument('--with-tap', action='store_true',
                        help='add a bare recording tap on the six topics')
    parser.add_argument('--steps', type=int, default=4000)
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    if args.role == 'tap':
        run_tap()
        return 0
    if args.role:
        run_relay(args.role, lean=args.lean)
        return 0
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    print(json.dumps(measure_floor(args.steps, domain_id=args.domain_id,
                                   with_tap=args.with_tap, lean=args.lean), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())

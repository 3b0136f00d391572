"""
The floor of the lockstep loop: bare rclpy relays plant -> sensor -> controller -> plant.

The relays exchange the graph's own messages with the graph's QoS and do no work in their
callbacks: the "plant" publishes /clock, PlantTruth and Measurement of step k and, on the
VoltageCommand of step k, publishes step k+1; the "sensor" republishes the Measurement; the
"controller" takes /clock (as the controller node with ``use_sim_time``, the graph's
simulated time) and answers the Measurement with a VoltageCommand and a ControllerStatus.
They publish and take the
way the nodes do: CDR bytes packed with ``msbs_ros_common.cdr`` (``Publisher.publish(bytes)``)
and raw subscriptions (``raw=True``) that read the step from the bytes. The wall time per step
of this loop is the floor the real graph is compared with (benchmarks/run_all.py).

Three arrangements: by default three processes served by ``rclpy.spin``; ``--lean``: the same
three processes served by ``msbs_ros_common.loop.spin_loop`` (the events executor the nodes
use); ``--composed``: the three relay nodes in one process, one thread, one ``spin_loop``: the
floor of the composed ``graph`` executable. With ``--with-tap`` another process subscribes to
the six topics of a step with the recorder's QoS and takes every message as the recorder does
(its events executor), writing nothing: what the extra reader of every topic costs the relays.
The plant end publishes the measurement of a step first, as the plant node does. With
``--composed --batch-steps N`` truth and status travel N steps per message (PlantTruthBatch,
ControllerStatusBatch), as from the nodes with ``batch_steps`` N. With ``--composed --with-tap
--record-batch-steps N`` each relay also appends what it publishes to a record tap
(``msbs_ros_common.record_tap``, N steps per RecordBatch on ``msbs/record/<relay>``) and the tap
process takes the three taps instead of the six topics, as the recorder with ``record_taps``.
:class:`RelayFloor` keeps the loop started between windows of steps (``run_all.py`` measures
its ratio pairs so, alternating with a recorded graph); :func:`measure_floor` runs one window.

    python benchmarks/relay_floor.py --steps 5000          # prints the figures
    python benchmarks/relay_floor.py --steps 5000 --composed --with-tap
    python benchmarks/relay_floor.py --steps 5000 --composed --with-tap --batch-steps 20
    python benchmarks/relay_floor.py --steps 5000 --composed --with-tap --batch-steps 20 \
        --record-batch-steps 20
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
              ('msbs/controller/status', 'msbs_interfaces.msg', 'ControllerStatus'),
              ('msbs/plant/truth_batch', 'msbs_interfaces.msg', 'PlantTruthBatch'),
              ('msbs/controller/status_batch', 'msbs_interfaces.msg', 'ControllerStatusBatch'))
#: The relays' record taps (msbs/record/<node name>), what the tap takes with record taps.
RECORD_TAPS = ('msbs/record/relay_plant', 'msbs/record/relay_sensor',
               'msbs/record/relay_controller')


def _qos(kind='pub'):
    """Return the graph's QoS: the nodes' publisher profile, or the loop's subscription one."""
    from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
    return PUBLISHER_QOS if kind == 'pub' else LOOP_QOS


#: The strings of the relay's status (what the pid controller publishes) and their pack values.
_STATUS_LABELS = ('pid', '', ('e_front', 'e_rear'), 2, ('m', 'm'))


def _status_values():
    from msbs_ros_common.cdr import string_values
    names = (2,) + string_values('e_front') + string_values('e_rear')
    units = (2,) + string_values('m') * 2
    return string_values('pid'), string_values(''), names, units


def _tap(node, topics, record_batch):
    """Return the relay's record tap of ``topics`` (``record_batch`` steps), or None (0)."""
    from msbs_ros_common.record_tap import record_tap
    return record_tap(node, topics, steps=record_batch)


def _relay(role, node, batch=1, record_batch=0):
    """
    Give ``node`` the publishers and the subscription of the sensor or controller relay.

    ``batch`` > 1: the controller relay publishes ``batch`` statuses per ControllerStatusBatch
    instead of one ControllerStatus per step (the controller node's ``batch_steps``).
    ``record_batch`` > 0: what it publishes also goes to its record tap (the nodes'
    ``record_batch_steps``).
    """
    from msbs_interfaces.msg import (
        ControllerStatus, ControllerStatusBatch, Measurement, VoltageCommand)
    from msbs_ros_common.batch import BatchPublisher
    from msbs_ros_common.cdr import COMMAND, ENCAPSULATION, read_measurement, status_layout
    from rosgraph_msgs.msg import Clock
    if role == 'sensor':
        pub = node.create_publisher(Measurement, 'msbs/sensor/measurement', _qos())
        tap = _tap(node, ('msbs/sensor/measurement',), record_batch)

        def relay(data):
            pub.publish(data)
            if tap is not None:
                tap.add(0, data)
                tap.end_step()
        node.create_subscription(Measurement, 'msbs/plant/measurement',
                                 pub.publish if tap is None else relay, _qos('sub'), raw=True)
        return
    cmd_pub = node.create_publisher(VoltageCommand, 'msbs/controller/command', _qos())
    tap = _tap(node, ('msbs/controller/command', 'msbs/controller/status'), record_batch)
    status = BatchPublisher(node, sample_type=ControllerStatus,
                            batch_type=ControllerStatusBatch, topic='msbs/controller/status',
                            batch_topic='msbs/controller/status_batch', batch_steps=batch,
                            layout=status_layout, tap=tap, tap_index=1)
    strategy, previous, names, units = _status_values()

    def answer(data):
        _, sec, nanosec, _, _, step = read_measurement(data)[:6]
        command = COMMAND.pack(ENCAPSULATION, sec, nanosec, 1, b'', step, 0.0, 0.0)
        cmd_pub.publish(command)
        if tap is not None:
            tap.add(0, command)
        status.publish(_STATUS_LABELS, sec, nanosec, 1, b'', step, *strategy, *previous, 0, 0,
                       0, *names, 2, 0.0, 0.0, *units, *[0.0] * 4, *[False] * 4, 0, 0,
                       *[0.0] * 8)
        if tap is not None:
            tap.end_step()
    node.create_subscription(Measurement, 'msbs/sensor/measurement', answer, _qos('sub'),
                             raw=True)
    node.create_subscription(Clock, '/clock', lambda _data: None, _qos('sub'), raw=True)


def _serve(node, lean):
    """Serve ``node`` until SIGINT: ``spin_loop`` (lean) or ``rclpy.spin``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        if lean:
            from msbs_ros_common.loop import spin_loop
            spin_loop([node])
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_relay(role, lean=False):
    """Run one relay process (sensor or controller) until SIGINT; ``lean``: spin_loop."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node(f'relay_{role}')
    _relay(role, node)
    _serve(node, lean)


def run_tap(record_taps=False):
    """
    Take every message of the six topics, raw, with the recorder's QoS and executor.

    ``record_taps``: take the relays' record taps instead, and read each RecordBatch's
    messages as the recorder does (``msbs_ros_common.cdr.read_record_batch``).
    """
    import importlib
    import rclpy
    from msbs_ros_common.cdr import read_record_batch
    from msbs_ros_common.qos import RECORDER_QOS
    rclpy.init()
    node = rclpy.create_node('relay_tap')
    if record_taps:
        from msbs_interfaces.msg import RecordBatch
        for topic in RECORD_TAPS:
            node.create_subscription(RecordBatch, topic, read_record_batch, RECORDER_QOS,
                                     raw=True)
    else:
        for topic, module, name in TAP_TOPICS:
            node.create_subscription(getattr(importlib.import_module(module), name), topic,
                                     lambda _data: None, RECORDER_QOS, raw=True)
    _serve(node, lean=True)


class _FloorDone(Exception):
    """Ends the plant end's spin_loop."""


def _spin_lean(nodes, state, deadline, publish):
    """Serve the plant end (and composed relays) with spin_loop to ``state['total']``."""
    from msbs_ros_common.loop import LoopTick, spin_loop
    first = state['k']

    def every_half_second():
        if time.monotonic() > deadline:
            raise _FloorDone
        if state['k'] == first:
            publish(first)
    try:
        spin_loop(nodes, tick=LoopTick(0.5, every_half_second),
                  should_stop=lambda: state['k'] > state['total'])
    except _FloorDone:
        pass


class RelayFloor:
    """
    The relay loop, started once and run for windows of steps (a context manager).

    The plant end runs in this process; sensor and controller relays in their own processes,
    or with ``composed`` as two more nodes of this process served by the same ``spin_loop``;
    with ``with_tap``, a bare recording tap (:func:`run_tap`) in a process of its own; with
    ``lean`` (implied by ``composed``) the relays and this plant end are served by
    ``msbs_ros_common.loop.spin_loop``. ``batch`` > 1 (with ``composed``): truth and status
    travel ``batch`` steps per message, as with the nodes' ``batch_steps``. ``record_batch`` > 0
    (with ``composed`` and ``with_tap``): the relays' record taps, ``record_batch`` steps per
    RecordBatch, are what the tap takes, as with the nodes' ``record_batch_steps`` and the
    recorder's ``record_taps``.

    Between two :meth:`run` windows the loop rests (no step is published), so that another
    loop can be measured in between while this one stays started (``run_all.py``'s pairs).
    """

    def __init__(self, *, domain_id: int, with_tap: bool = False, lean: bool = False,
                 composed: bool = False, batch: int = 1, record_batch: int = 0,
                 dt: float = 0.5e-3):
        if batch > 1 and not composed:
            raise ValueError('batch > 1 is measured for the composed floor only')
        if record_batch and not (composed and with_tap):
            raise ValueError('record taps are measured for the composed floor with a tap only')
        self.domain_id, self.with_tap, self.dt = int(domain_id), bool(with_tap), float(dt)
        self.lean, self.composed = bool(lean or composed), bool(composed)
        self.batch, self.record_batch = int(batch), int(record_batch)
        self._procs, self._relays = [], []
        self._context = self._node = self._executor = None
        self._state = {'k': 0, 'total': -1, 'times': []}

    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info):
        self.close()

    def start(self) -> None:
        """Start the relay processes and nodes; return once every relay and the tap match."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from msbs_interfaces.msg import Measurement, PlantTruth, PlantTruthBatch, VoltageCommand
        from rosgraph_msgs.msg import Clock
        from msbs_ros_common.batch import BatchPublisher
        from msbs_ros_common.cdr import (
            CLOCK, ENCAPSULATION, MEASUREMENT, read_command, string_values, truth_layout)
        from msbs_ros_common.stamps import NS_PER_S
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get(
                       'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
        roles = (() if self.composed else ROLES) + (('tap',) if self.with_tap else ())
        record_batch, lean, dt = self.record_batch, self.lean, self.dt
        self._procs = [
            subprocess.Popen([sys.executable, __file__, '--role', role]
                             + (['--lean'] if lean and role != 'tap' else [])
                             + (['--record-taps'] if record_batch and role == 'tap' else []),
                             env=env, start_new_session=True) for role in roles]
        context = self._context = rclpy.Context()
        rclpy.init(context=context, domain_id=self.domain_id)
        node = self._node = rclpy.create_node('relay_plant', context=context)
        executor = self._executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        clock_pub = node.create_publisher(Clock, '/clock', _qos())
        tap = _tap(node, ('/clock', 'msbs/plant/measurement', 'msbs/plant/truth'),
                   record_batch)
        truth = BatchPublisher(node, sample_type=PlantTruth, batch_type=PlantTruthBatch,
                               topic='msbs/plant/truth', batch_topic='msbs/plant/truth_batch',
                               batch_steps=self.batch, layout=truth_layout, tap=tap,
                               tap_index=2)
        variant = string_values('nonlinear')
        meas_pub = node.create_publisher(Measurement, 'msbs/plant/measurement', _qos())
        state = self._state

        def publish(k):
            sec, nanosec = divmod(int(round(k * dt * 1e9)), NS_PER_S)
            measurement = MEASUREMENT.pack(ENCAPSULATION, sec, nanosec, 1, b'', k, 0.0, 0.0,
                                           0.0, 0.0, True, True, True, True)
            meas_pub.publish(measurement)
            clock = CLOCK.pack(ENCAPSULATION, sec, nanosec)
            clock_pub.publish(clock)
            if tap is not None:
                tap.add(1, measurement)
                tap.add(0, clock)
            truth.publish(('nonlinear',), sec, nanosec, 1, b'', k, *variant, *[0.0] * 19,
                          *[False] * 6, 0, 0, False, 0, 0.0, 0)
            if tap is not None:
                tap.end_step()
        self._publish = publish

        def on_command(data):
            if read_command(data)[5] != state['k']:
                return
            state['times'].append(time.perf_counter())
            state['k'] += 1
            if state['k'] <= state['total']:
                publish(state['k'])
        command_sub = node.create_subscription(VoltageCommand, 'msbs/controller/command',
                                               on_command, _qos('sub'), raw=True)
        if self.composed:
            for role in ROLES:
                self._relays.append(rclpy.create_node(f'relay_{role}', context=context))
                _relay(role, self._relays[-1], self.batch, record_batch)
        # the tap process reads every topic (or every record tap) before the first step
        waited = [(meas_pub, 2 if self.with_tap and not record_batch else 1)]
        if record_batch:
            waited.append((tap.publisher, 1))
        deadline = time.monotonic() + 30.0
        while (any(pub.get_subscription_count() < count for pub, count in waited) or
               command_sub.get_publisher_count() < 1):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('relay processes did not come up')
        time.sleep(0.5)
        if lean:
            executor.remove_node(node)

    @property
    def next_step(self) -> int:
        """The step the next :meth:`run` publishes first (the one after the last answered)."""
        return self._state['k']

    def run(self, steps: int, *, warmup: int = 200) -> dict:
        """
        Run ``warmup`` + ``steps`` steps from where the loop rests; return the window's figures.

        Returns
        -------
        dict
            ``steps``, ``wall_per_step_s`` (mean period), ``p50_s``, ``p99_s``, ``max_s`` [s]
            and ``real_time_factor`` of the last ``steps`` periods.

        """
        state = self._state
        first = state['k']
        state['total'] = first + int(warmup) + int(steps)
        state['times'] = []
        self._publish(first)
        deadline = time.monotonic() + 60.0 + steps * 0.01
        if self.lean:
            _spin_lean([self._node] + self._relays, state, deadline, self._publish)
        last_publish = time.monotonic()
        while state['k'] <= state['total'] and time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=0.1)
            if state['k'] == first and time.monotonic() - last_publish > 0.5:
                self._publish(first)
                last_publish = time.monotonic()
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
            'real_time_factor': float(self.dt / periods.mean()),
        }

    def close(self) -> None:
        """Stop the relay processes and destroy this process's nodes (idempotent)."""
        import rclpy
        procs, self._procs = self._procs, []
        for proc in procs:
            try:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(proc.pid, signal.SIGKILL)
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None
        for relay in self._relays:
            relay.destroy_node()
        self._relays = []
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None:
            rclpy.try_shutdown(context=self._context)
            self._context = None


def measure_floor(steps: int, *, domain_id: int, warmup: int = 200, dt: float = 0.5e-3,
                  with_tap: bool = False, lean: bool = False, composed: bool = False,
                  batch: int = 1, record_batch: int = 0):
    """
    Run the relay loop (:class:`RelayFloor`) for ``steps`` steps; return its figures.

    Wall seconds per step and percentiles of one :meth:`RelayFloor.run` window after
    ``warmup`` steps, in a loop started for it and stopped after.
    """
    with RelayFloor(domain_id=domain_id, with_tap=with_tap, lean=lean, composed=composed,
                    batch=batch, record_batch=record_batch, dt=dt) as floor:
        return floor.run(steps, warmup=warmup)


def main(argv=None):
    """Print the floor figures (JSON), or run one relay role."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', choices=ROLES + ('tap',))
    parser.add_argument('--lean', action='store_true',
                        help='relays take their input with msbs_ros_common.loop.spin_loop')
    parser.add_argument('--composed', action='store_true',
                        help='the three relays in this process, one thread (as the graph)')
    parser.add_argument('--with-tap', action='store_true',
                        help='add a bare recording tap on the six topics')
    parser.add_argument('--steps', type=int, default=4000)
    parser.add_argument('--batch-steps', type=int, default=1,
                        help='with --composed: truth and status this many steps per message')
    parser.add_argument('--record-batch-steps', type=int, default=0,
                        help='with --composed --with-tap: record taps of this many steps per '
                             'message, what the tap takes')
    parser.add_argument('--record-taps', action='store_true',
                        help='with --role tap: take the record taps (internal)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    if args.role == 'tap':
        run_tap(record_taps=args.record_taps)
        return 0
    if args.role:
        run_relay(args.role, lean=args.lean)
        return 0
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    print(json.dumps(measure_floor(args.steps, domain_id=args.domain_id,
                                   with_tap=args.with_tap, lean=args.lean,
                                   composed=args.composed, batch=args.batch_steps,
                                   record_batch=args.record_batch_steps),
                     indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())

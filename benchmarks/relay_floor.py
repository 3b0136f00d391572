"""
The floor of the lockstep loop: bare rclpy relays plant -> sensor -> controller -> plant.

The relays publish the graph's own messages on the graph's topics with the graph's QoS, as
the loop nodes do, and do no other work in their callbacks: the "plant" publishes the
Measurement, ``/clock`` and PlantTruth of step k (the measurement first, as the plant node
does) and, on the VoltageCommand of step k, publishes step k+1; the "sensor" republishes the
Measurement; the "controller" takes ``/clock`` (as the controller node with
``use_sim_time``, the graph's simulated time) and answers the Measurement with a
VoltageCommand and a ControllerStatus. Every message a relay publishes also goes, as the
same bytes, to the relay's record tap (``msbs_ros_common.record_tap.RecordTap``,
``record_batch_steps`` steps per RecordBatch on ``msbs/record/<relay>``, the nodes' default
20), as every loop node's does. The messages are CDR bytes packed by the wire layer
(``msbs_ros_common.wire``: packers of the message definitions, filled from records made once
and the step's header; ``Publisher.publish(bytes)``) and taken by raw subscriptions
(``raw=True``) read by the wire layer's unpackers. The wall time per step of this loop is the
floor the real graph is compared with (benchmarks/run_all.py).

Three arrangements: by default three processes served by ``rclpy.spin``; ``--lean``: the same
three processes served by ``msbs_ros_common.loop.spin_loop`` (the events executor the nodes
use); ``--composed``: the three relay nodes in one process, one thread, one ``spin_loop``: the
floor of the composed ``graph`` executable. With ``--with-tap`` another process takes the
three record taps with the recorder's QoS and executor and splits each RecordBatch into its
messages as the recorder does (the wire layer's unpacker and
``msbs_bringup.recorder_node.tapped_messages``), writing nothing: what the recorder's reading
costs the relays. :class:`RelayFloor` keeps the loop started between windows of steps
(``run_all.py`` measures its ratio pairs so, alternating with a recorded graph);
:func:`measure_floor` runs one window.

    python benchmarks/relay_floor.py --steps 5000          # prints the figures
    python benchmarks/relay_floor.py --steps 5000 --composed --with-tap
    python benchmarks/relay_floor.py --steps 5000 --composed --with-tap \
        --record-batch-steps 50
    python benchmarks/relay_floor.py --role sensor          # one relay process (internal)
"""

import argparse
from collections import namedtuple
import json
import os
import signal
import subprocess
import sys
import time

from msbs_core.parameter_spec import RECORD_BATCH_STEPS

ROLES = ('sensor', 'controller')
#: The recorded topics of each relay, in the order of their index in its record tap: those of
#: the node it stands for (the plant's and controller's ``TAPPED_TOPICS``, the sensor's
#: ``OUTPUT_TOPIC``).
RELAY_TOPICS = {
    'plant': ('/clock', 'msbs/plant/measurement', 'msbs/plant/truth'),
    'sensor': ('msbs/sensor/measurement',),
    'controller': ('msbs/controller/command', 'msbs/controller/status'),
}
#: The relays' record taps (msbs/record/<node name>), what the tap process takes.
RECORD_TAPS = tuple(f'msbs/record/relay_{relay}' for relay in RELAY_TOPICS)
#: Steps per RecordBatch of the relays' taps (the loop nodes' default ``record_batch_steps``).
DEFAULT_RECORD_BATCH_STEPS = RECORD_BATCH_STEPS.default

_MEASUREMENT = 'msbs_interfaces/msg/Measurement'
#: The header and step of one step's messages (the first source of the packers).
_Step = namedtuple('_Step', 'header step')


def _qos(kind='pub'):
    """Return the graph's QoS: the nodes' publisher profile, or the loop's subscription one."""
    from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
    return PUBLISHER_QOS if kind == 'pub' else LOOP_QOS


def filled(messages, typename: str, **values):
    """
    Return a record of ``typename`` with ``values``, every other field zero, False or empty.

    Nested messages are filled the same way, fixed-size arrays with that many zeros.
    """
    from rosbags.interfaces import Nodetype

    def zero(node, detail):
        if node == Nodetype.NAME:
            return filled(messages, detail)
        if node == Nodetype.BASE:
            primitive = detail[0]
            return '' if primitive == 'string' else False if primitive == 'bool' else \
                0.0 if primitive.startswith('float') else 0
        (inner_node, inner), count = detail
        if node == Nodetype.ARRAY:
            return (zero(inner_node, inner),) * int(count)
        return b'' if inner[0] in ('uint8', 'byte', 'char', 'octet') else ()
    fields = messages.typestore.fielddefs[typename][1]
    record = messages.record(typename)
    return record(**{name: values[name] if name in values else zero(*definition)
                     for name, definition in fields})


def _tap(node, relay, record_batch):
    """Return the record tap of ``relay``'s topics on ``node``, ``record_batch`` steps each."""
    from msbs_ros_common.record_tap import RecordTap
    return RecordTap(node, RELAY_TOPICS[relay], steps=int(record_batch))


def _relay(role, node, record_batch=DEFAULT_RECORD_BATCH_STEPS):
    """
    Give ``node`` the publishers, record tap and subscriptions of the sensor or controller.

    Returns the relay's :class:`~msbs_ros_common.record_tap.RecordTap`.
    """
    from msbs_interfaces.msg import ControllerStatus, Measurement, VoltageCommand
    from msbs_ros_common.wire import installed
    from rosgraph_msgs.msg import Clock
    messages = installed()
    tap = _tap(node, role, record_batch)
    if role == 'sensor':
        pub = node.create_publisher(Measurement, RELAY_TOPICS['sensor'][0], _qos())

        def relay(data):
            pub.publish(data)
            tap.add(0, data)
            tap.end_step()
        node.create_subscription(Measurement, 'msbs/plant/measurement', relay, _qos('sub'),
                                 raw=True)
        return tap
    command_topic, status_topic = RELAY_TOPICS['controller']
    cmd_pub = node.create_publisher(VoltageCommand, command_topic, _qos())
    status_pub = node.create_publisher(ControllerStatus, status_topic, _qos())
    measurement = messages.layout(_MEASUREMENT)
    read_measurement = measurement.unpacker()
    # header and step from the measurement answered, every other field from a record made once
    command_type, status_type = 'msbs_interfaces/msg/VoltageCommand', \
        'msbs_interfaces/msg/ControllerStatus'
    pack_command = messages.layout(command_type).packer(measurement.record,
                                                        messages.record(command_type))
    pack_status = messages.layout(status_type).packer(measurement.record,
                                                      messages.record(status_type))
    command_values = filled(messages, command_type)
    status_values = filled(messages, status_type, strategy='pid',
                           error_names=('e_front', 'e_rear'), errors=(0.0, 0.0),
                           error_units=('m', 'm'), measurement_valid=True)

    def answer(data):
        taken = read_measurement(data)
        command = pack_command(taken, command_values)
        cmd_pub.publish(command)
        tap.add(0, command)
        status = pack_status(taken, status_values)
        status_pub.publish(status)
        tap.add(1, status)
        tap.end_step()
    node.create_subscription(Measurement, 'msbs/sensor/measurement', answer, _qos('sub'),
                             raw=True)
    node.create_subscription(Clock, '/clock', lambda _data: None, _qos('sub'), raw=True)
    return tap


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


def run_relay(role, lean=False, record_batch=DEFAULT_RECORD_BATCH_STEPS):
    """Run one relay process (sensor or controller) until SIGINT; ``lean``: spin_loop."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node(f'relay_{role}')
    _relay(role, node, record_batch)
    _serve(node, lean)


def tap_reader():
    """Return the callback taking one RecordBatch (bytes) as the recorder does, keeping nothing."""
    from msbs_bringup.recorder_node import tapped_messages
    from msbs_ros_common.record_tap import RECORD_BATCH
    from msbs_ros_common.wire import installed
    read_batch = installed().layout(RECORD_BATCH).unpacker()

    def take(data):
        tapped_messages(read_batch(data))
    return take


def run_tap():
    """Take every RecordBatch of the relays' record taps with the recorder's QoS and executor."""
    import rclpy
    from msbs_interfaces.msg import RecordBatch
    from msbs_ros_common.qos import RECORDER_QOS
    rclpy.init()
    node = rclpy.create_node('relay_tap')
    take = tap_reader()
    for topic in RECORD_TAPS:
        node.create_subscription(RecordBatch, topic, take, RECORDER_QOS, raw=True)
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
    with ``with_tap``, a process reading the relays' record taps as the recorder does
    (:func:`run_tap`); with ``lean`` (implied by ``composed``) the relays and this plant end
    are served by ``msbs_ros_common.loop.spin_loop``. ``record_batch``: steps per RecordBatch
    of every relay's record tap (the nodes' ``record_batch_steps``).

    Between two :meth:`run` windows the loop rests (no step is published), so that another
    loop can be measured in between while this one stays started (``run_all.py``'s pairs).
    """

    def __init__(self, *, domain_id: int, with_tap: bool = False, lean: bool = False,
                 composed: bool = False, record_batch: int = DEFAULT_RECORD_BATCH_STEPS,
                 dt: float = 0.5e-3):
        from msbs_core.parameter_spec import RECORD_BATCH_STEPS
        low, high = RECORD_BATCH_STEPS.bounds
        if not low <= int(record_batch) <= high:
            raise ValueError(f'record_batch {record_batch} is outside [{low}, {high}]')
        self.domain_id, self.with_tap, self.dt = int(domain_id), bool(with_tap), float(dt)
        self.lean, self.composed = bool(lean or composed), bool(composed)
        self.record_batch = int(record_batch)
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
        from msbs_interfaces.msg import Measurement, PlantTruth, VoltageCommand
        from msbs_ros_common.stamps import NS_PER_S
        from msbs_ros_common.wire import installed
        from rosgraph_msgs.msg import Clock
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get(
                       'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
        roles = (() if self.composed else ROLES) + (('tap',) if self.with_tap else ())
        record_batch, lean = self.record_batch, self.lean
        self._procs = [
            subprocess.Popen([sys.executable, __file__, '--role', role,
                              '--record-batch-steps', str(record_batch)]
                             + (['--lean'] if lean and role != 'tap' else []),
                             env=env, start_new_session=True) for role in roles]
        context = self._context = rclpy.Context()
        rclpy.init(context=context, domain_id=self.domain_id)
        node = self._node = rclpy.create_node('relay_plant', context=context)
        executor = self._executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        clock_topic, measurement_topic, truth_topic = RELAY_TOPICS['plant']
        clock_pub = node.create_publisher(Clock, clock_topic, _qos())
        tap = _tap(node, 'plant', record_batch)
        meas_pub = node.create_publisher(Measurement, measurement_topic, _qos())
        truth_pub = node.create_publisher(PlantTruth, truth_topic, _qos())
        messages = installed()
        stamp_of, header = messages.record('builtin_interfaces/msg/Time'), \
            messages.record('std_msgs/msg/Header')
        clock_record = messages.record('rosgraph_msgs/msg/Clock')
        pack_clock = messages.layout('rosgraph_msgs/msg/Clock').packer(clock_record)
        # header and step per step, every other field from a record made once
        truth_type = 'msbs_interfaces/msg/PlantTruth'
        pack_measurement = messages.layout(_MEASUREMENT).packer(
            _Step, messages.record(_MEASUREMENT))
        pack_truth = messages.layout(truth_type).packer(_Step, messages.record(truth_type))
        measurement_values = filled(messages, _MEASUREMENT, z_front_valid=True,
                                    z_rear_valid=True, current_front_valid=True,
                                    current_rear_valid=True)
        truth_values = filled(messages, truth_type, variant='nonlinear')
        read_command = messages.layout('msbs_interfaces/msg/VoltageCommand').unpacker()
        period_ns = int(round(self.dt * 1e9))
        state = self._state

        def publish(k):
            stamp = stamp_of(*divmod(k * period_ns, NS_PER_S))
            step = _Step(header(stamp, ''), k)
            measurement = pack_measurement(step, measurement_values)
            meas_pub.publish(measurement)
            tap.add(1, measurement)
            clock = pack_clock(clock_record(stamp))
            clock_pub.publish(clock)
            tap.add(0, clock)
            truth = pack_truth(step, truth_values)
            truth_pub.publish(truth)
            tap.add(2, truth)
            tap.end_step()
        self._publish = publish

        def on_command(data):
            if read_command(data).step != state['k']:
                return
            state['times'].append(time.perf_counter())
            state['k'] += 1
            if state['k'] <= state['total']:
                publish(state['k'])
        command_sub = node.create_subscription(VoltageCommand, 'msbs/controller/command',
                                               on_command, _qos('sub'), raw=True)
        taps = [tap]
        if self.composed:
            for role in ROLES:
                self._relays.append(rclpy.create_node(f'relay_{role}', context=context))
                taps.append(_relay(role, self._relays[-1], record_batch))
        # before the first step: the sensor takes the measurement, the controller answers,
        # and the tap process reads every record tap of this process
        waited = [meas_pub] + ([relay_tap.publisher for relay_tap in taps]
                               if self.with_tap else [])
        deadline = time.monotonic() + 30.0
        while (any(pub.get_subscription_count() < 1 for pub in waited) or
               command_sub.get_publisher_count() < 1):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('relay processes did not come up')
        time.sleep(0.5)
        if lean:
            executor.remove_node(node)

    @property
    def next_step(self) -> int:
        """Return the step the next :meth:`run` publishes first (after the last answered)."""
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
                  record_batch: int = DEFAULT_RECORD_BATCH_STEPS):
    """
    Run the relay loop (:class:`RelayFloor`) for ``steps`` steps; return its figures.

    Wall seconds per step and percentiles of one :meth:`RelayFloor.run` window after
    ``warmup`` steps, in a loop started for it and stopped after.
    """
    with RelayFloor(domain_id=domain_id, with_tap=with_tap, lean=lean, composed=composed,
                    record_batch=record_batch, dt=dt) as floor:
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
                        help="add a process reading the relays' record taps as the recorder")
    parser.add_argument('--steps', type=int, default=4000)
    parser.add_argument('--record-batch-steps', type=int, default=DEFAULT_RECORD_BATCH_STEPS,
                        help="steps per RecordBatch of the relays' record taps (the nodes' "
                             'record_batch_steps, default %(default)s)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    if args.role == 'tap':
        run_tap()
        return 0
    if args.role:
        run_relay(args.role, lean=args.lean, record_batch=args.record_batch_steps)
        return 0
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    print(json.dumps(measure_floor(args.steps, domain_id=args.domain_id,
                                   with_tap=args.with_tap, lean=args.lean,
                                   composed=args.composed,
                                   record_batch=args.record_batch_steps),
                     indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
What one ``publish`` and one take cost in rclpy: a message object against its CDR bytes.

rclpy publishes a serialized message when ``Publisher.publish`` is given ``bytes`` and hands a
subscription callback the CDR bytes with ``create_subscription(..., raw=True)``; the type and
the topic stay the same, so every other reader (``ros2 topic echo``, the recorder) sees no
difference. This script measures, for the messages of one step (Measurement, Clock,
VoltageCommand, PlantTruth, ControllerStatus) and the plant's RecordBatch of
``--record-batch-steps`` steps (its record tap's message, ``msbs_ros_common.record_tap``):

* ``publish`` alone, per call [us]: of the message object and of its bytes, with no reader,
  with a reader in this process (another node of the same context, the loop's QoS, served by
  the events executor between the calls) and with a reader in another process (a tap with
  the recorder's QoS, as the recorder);
* a ring of two nodes in one process on ``msbs_ros_common.loop.spin_loop`` (a ping-pong of
  Measurement, publish + take per hop [us]): objects in and out, bytes in and out.

Fast DDS settings are set in the environment of the measuring process (``--variant``):
``default`` (the project's profile), ``async`` (``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS``),
``no-intraprocess`` (intra-process delivery off: the in-process reader gets its data through
the transport), ``udp`` (no shared-memory transport, UDPv4 only). Each variant runs in a
process of its own.

    python benchmarks/publish_cost.py                   # every variant, prints a table
    python benchmarks/publish_cost.py --variant default --calls 20000 --json out.json
"""

import argparse
import json
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
VARIANTS = ('default', 'async', 'no-intraprocess', 'udp')

_LIBRARY = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  {library}
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="bench_participant" is_default_profile="true">
    <rtps>
      {transport}
    </rtps>
  </participant>
</profiles>
"""


def _variant_environment(variant: str, workdir: Path) -> dict:
    """Return the environment of the measuring process for ``variant``."""
    from msbs_ros_common.environment import apply_ros_defaults
    env = apply_ros_defaults(dict(os.environ))
    if variant == 'async':
        env['RMW_FASTRTPS_PUBLICATION_MODE'] = 'ASYNCHRONOUS'
    elif variant in ('no-intraprocess', 'udp'):
        library = ('<library_settings><intraprocess_delivery>OFF</intraprocess_delivery>'
                   '</library_settings>') if variant == 'no-intraprocess' else ''
        transport = ('<userTransports><transport_id>udp_only</transport_id></userTransports>'
                     '<useBuiltinTransports>false</useBuiltinTransports>'
                     ) if variant == 'udp' else ''
        path = workdir / f'{variant}.xml'
        path.write_text(_LIBRARY.format(library=library, transport=transport))
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
        env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    return env


def _plant_tap(steps: int):
    """Return a RecordBatch of ``steps`` steps of the plant's record tap (its three topics)."""
    from array import array
    from msbs_interfaces.msg import Measurement, PlantTruth, RecordBatch
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    index, ends, data = bytearray(), array('I'), bytearray()
    for k in range(steps):
        measurement = Measurement(step=k, z_front=1e-3, z_front_valid=True)
        measurement.header.stamp.nanosec = k * 500_000
        clock = Clock()
        clock.clock.nanosec = k * 500_000
        truth = PlantTruth(header=measurement.header, step=k, variant='nonlinear', z_cm=1e-3)
        # the plant node's order: the measurement first (topic indices of its TAPPED_TOPICS)
        for position, message in ((1, measurement), (0, clock), (2, truth)):
            index.append(position)
            data += serialize_message(message)
            ends.append(len(data))
    return RecordBatch(topic_names=['/clock', '/msbs/plant/measurement', '/msbs/plant/truth'],
                       topic_index=bytes(index), ends=ends, data=bytes(data))


def _messages(record_batch_steps: int):
    """Return name -> (type, topic, message) of the messages measured."""
    from msbs_interfaces.msg import (
        ControllerStatus, Measurement, PlantTruth, RecordBatch, VoltageCommand)
    from rosgraph_msgs.msg import Clock
    meas = Measurement(step=12345, z_front=1e-3, z_rear=-1e-3, current_front=1.5,
                       current_rear=1.4, z_front_valid=True, z_rear_valid=True,
                       current_front_valid=True, current_rear_valid=True)
    truth = PlantTruth(step=12345, variant='nonlinear', z_cm=1e-3)
    status = ControllerStatus(step=12345, strategy='geometric', error_names=['e_zc', 'e_theta'],
                              errors=[1e-4, 2e-4], error_units=['m', 'rad'])
    return {
        'Measurement': (Measurement, 'bench/measurement', meas),
        'Clock': (Clock, 'bench/clock', Clock()),
        'VoltageCommand': (VoltageCommand, 'bench/command', VoltageCommand(step=3)),
        'PlantTruth': (PlantTruth, 'bench/truth', truth),
        'ControllerStatus': (ControllerStatus, 'bench/status', status),
        f'RecordBatch[{record_batch_steps} steps]': (RecordBatch, 'bench/record',
                                                     _plant_tap(record_batch_steps)),
    }


def _time_publish(publisher, payload, calls: int, between=None) -> float:
    """
    Return the median wall time of ``publisher.publish(payload)`` [us] (``between`` excluded).

    The median, not the mean: on a shared machine a few calls preempted by other processes
    would dominate a mean of a few microseconds each.
    """
    times = []
    clock = time.perf_counter
    for _ in range(calls):
        start = clock()
        publisher.publish(payload)
        times.append(clock() - start)
        if between is not None:
            between()
    return statistics.median(times) * 1e6


def run_tap(types: str) -> None:
    """Take every message of the bench topics raw with the recorder's QoS (another process)."""
    import rclpy
    from msbs_ros_common.loop import spin_loop
    from msbs_ros_common.qos import RECORDER_QOS
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    node = rclpy.create_node('publish_cost_tap')
    for msg_type, topic, _ in _messages(int(types)).values():
        node.create_subscription(msg_type, topic, lambda _data: None, RECORDER_QOS, raw=True)
    try:
        spin_loop([node])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _ring(node_a, node_b, executor_nodes, *, raw: bool, hops: int) -> float:
    """Return the mean publish + take per hop [us] of a Measurement ping-pong of two nodes."""
    from msbs_interfaces.msg import Measurement
    from msbs_ros_common.loop import spin_loop
    from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
    from rclpy.serialization import serialize_message
    pub_a = node_a.create_publisher(Measurement, 'bench/ring_ab', PUBLISHER_QOS)
    pub_b = node_b.create_publisher(Measurement, 'bench/ring_ba', PUBLISHER_QOS)
    message = Measurement(step=1, z_front=1e-3)
    payload = serialize_message(message) if raw else message
    state = {'hops': 0, 'start': None, 'end': None}

    def answer_b(msg):
        pub_b.publish(payload)

    def answer_a(msg):
        state['hops'] += 2
        if state['hops'] == 200:
            state['start'] = time.perf_counter()
        if state['hops'] >= hops + 200:
            state['end'] = time.perf_counter()
            return
        pub_a.publish(payload)
    sub_b = node_b.create_subscription(Measurement, 'bench/ring_ab', answer_b, LOOP_QOS,
                                       raw=raw)
    sub_a = node_a.create_subscription(Measurement, 'bench/ring_ba', answer_a, LOOP_QOS,
                                       raw=raw)
    deadline = time.monotonic() + 10.0
    while (pub_a.get_subscription_count() < 1 or pub_b.get_subscription_count() < 1) \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    pub_a.publish(payload)
    spin_loop(executor_nodes, should_stop=lambda: state['end'] is not None
              or time.monotonic() > deadline + 60.0)
    for node, entity in ((node_a, sub_a), (node_b, sub_b)):
        node.destroy_subscription(entity)
    node_a.destroy_publisher(pub_a)
    node_b.destroy_publisher(pub_b)
    if state['end'] is None:
        raise RuntimeError('ring made no progress')
    return (state['end'] - state['start']) / hops * 1e6


def measure(calls: int, record_batch_steps: int, domain_id: int) -> dict:
    """Measure publish costs and the ring in this process's Fast DDS settings."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import serialize_message
    from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    writer = rclpy.create_node('publish_cost_writer', context=context)
    reader = rclpy.create_node('publish_cost_reader', context=context)
    out = {'publish_us': {}, 'ring_us_per_hop': {}}
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    try:
        messages = _messages(record_batch_steps)
        publishers = {name: writer.create_publisher(t, topic, PUBLISHER_QOS)
                      for name, (t, topic, _) in messages.items()}
        payloads = {name: (m, serialize_message(m)) for name, (_, _, m) in messages.items()}

        def publish_all(case, between=None):
            for name, pub in publishers.items():
                obj, data = payloads[name]
                n = calls if 'RecordBatch' not in name else \
                    max(calls // record_batch_steps, 200)
                out['publish_us'].setdefault(name, {})[case] = {
                    'object': _time_publish(pub, obj, n, between),
                    'bytes': _time_publish(pub, data, n, between)}
        publish_all('no reader')

        executor = EventsExecutor(context=context)
        executor.add_node(reader)
        subs = [reader.create_subscription(t, topic, lambda _m: None, LOOP_QOS, raw=raw)
                for raw in (False,) for (t, topic, _) in messages.values()]
        deadline = time.monotonic() + 10.0
        while any(p.get_subscription_count() < 1 for p in publishers.values()) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        publish_all('in-process reader (object take)',
                    between=lambda: executor.spin_once(timeout_sec=0))
        for sub in subs:
            reader.destroy_subscription(sub)
        subs = [reader.create_subscription(t, topic, lambda _m: None, LOOP_QOS, raw=True)
                for (t, topic, _) in messages.values()]
        time.sleep(0.3)
        publish_all('in-process reader (raw take)',
                    between=lambda: executor.spin_once(timeout_sec=0))
        for sub in subs:
            reader.destroy_subscription(sub)
        executor.remove_node(reader)
        executor.shutdown(timeout_sec=0)

        tap = subprocess.Popen([sys.executable, __file__, '--role', 'tap',
                                '--record-batch-steps', str(record_batch_steps)], env=env,
                               start_new_session=True)
        try:
            deadline = time.monotonic() + 30.0
            while any(p.get_subscription_count() < 1 for p in publishers.values()):
                if time.monotonic() > deadline:
                    raise RuntimeError('tap did not come up')
                time.sleep(0.05)
            time.sleep(0.5)
            publish_all('reader in another process (raw)',
                        between=lambda: time.sleep(0.0002))
        finally:
            os.killpg(tap.pid, signal.SIGINT)
            tap.wait(timeout=10)
        for raw in (False, True):
            out['ring_us_per_hop']['bytes' if raw else 'object'] = _ring(
                writer, reader, [writer, reader], raw=raw, hops=calls)
    finally:
        writer.destroy_node()
        reader.destroy_node()
        rclpy.try_shutdown(context=context)
    return out


def format_table(results: dict) -> str:
    """Return the Markdown table of ``results`` (variant -> :func:`measure` output)."""
    lines = ['| variant | message | case | object [us] | bytes [us] |', '|---|---|---|---|---|']
    for variant, res in results.items():
        for name, cases in res['publish_us'].items():
            for case, cost in cases.items():
                lines.append(f'| {variant} | {name} | {case} | {cost["object"]:.1f} | '
                             f'{cost["bytes"]:.1f} |')
        ring = res['ring_us_per_hop']
        lines.append(f'| {variant} | Measurement ring, publish + take per hop | in-process | '
                     f'{ring["object"]:.1f} | {ring["bytes"]:.1f} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Run the variants (each in a process of its own) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--variant', choices=VARIANTS, action='append')
    parser.add_argument('--role', choices=('tap', 'measure'))
    parser.add_argument('--calls', type=int, default=5000)
    parser.add_argument('--record-batch-steps', type=int, default=20,
                        help='steps of the RecordBatch measured (the nodes\' '
                             'record_batch_steps, default %(default)s)')
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--json', type=Path)
    args = parser.parse_args(argv)
    if args.role == 'tap':
        run_tap(str(args.record_batch_steps))
        return 0
    if args.role == 'measure':
        print(json.dumps(measure(args.calls, args.record_batch_steps, args.domain_id)))
        return 0
    from msbs_bringup.domain import choose_domain, requested_domain
    domain = choose_domain(requested_domain(args.domain_id))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in args.variant or VARIANTS:
            env = _variant_environment(variant, Path(tmp))
            proc = subprocess.run(
                [sys.executable, __file__, '--role', 'measure', '--calls', str(args.calls),
                 '--record-batch-steps', str(args.record_batch_steps), '--domain-id',
                 str(domain)],
                env=env, capture_output=True, text=True, timeout=600, start_new_session=True)
            if proc.returncode:
                raise RuntimeError(f'{variant}: {proc.stderr[-2000:]}')
            results[variant] = json.loads(proc.stdout.strip().splitlines()[-1])
            print(f'[publish_cost] {variant} done', file=sys.stderr, flush=True)
    print(format_table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())

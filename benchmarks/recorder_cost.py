"""
What the recorder spends per message it writes, from the record taps to the bag (no DDS).

Run from the repository root in the workspace shell, on a bag the project recorded (default:
the newest bag under ``results/bags``, which ``make demo`` writes):

    source scripts/env.sh && python benchmarks/recorder_cost.py [--bag DIR] [--steps 20000]

The per-step messages of the bag's first ``--steps`` steps are packed into the RecordBatches
the loop nodes' record taps publish (``msbs_ros_common.record_tap``: 20 steps per batch, one
batch per node and 20 steps, in the order plant, sensor, controller). Printed, per message
written, the best of ``--repeats``:

* the recorder's path: a ``RecorderNode`` (constructed in this process, not spun) given each
  batch through its tap subscription's callback, then closing its bag: reading the batch, the
  repeat filter, the stamps, the strategy timeline, the reorder window and the bag;
* ``BagRecorder.add_many`` alone, on the same messages (topic, stamp, bytes) per batch: the
  reorder window and the bag;
* rosbags' ``Writer.write`` alone, one call per message in time order: the bag.

The recorder's process also takes each batch from DDS (not measured here).
"""

import argparse
import collections
import contextlib
import io
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

from msbs_core.parameter_spec import RECORD_BATCH_STEPS

#: Steps per RecordBatch (the loop nodes' default ``record_batch_steps``).
BATCH_STEPS = RECORD_BATCH_STEPS.default


def _absolute(name: str) -> str:
    """Return ``name`` as a node in the root namespace resolves it."""
    return name if name.startswith('/') else '/' + name


def node_topics() -> dict:
    """Return node name -> the per-step topics of its record tap (the nodes' own lists)."""
    from msbs_controller_node.controller_node import TAPPED_TOPICS as CONTROLLER_TOPICS
    from msbs_plant_node.plant_node import TAPPED_TOPICS as PLANT_TOPICS
    from msbs_sensor_node.sensor_node import OUTPUT_TOPIC
    return {node: tuple(_absolute(topic) for topic in topics)
            for node, topics in (('plant_node', PLANT_TOPICS),
                                 ('sensor_node', (OUTPUT_TOPIC,)),
                                 ('controller_node', CONTROLLER_TOPICS))}


def newest_bag(root: Path) -> Path:
    """Return the newest bag directory (holding ``metadata.yaml``) under ``root``."""
    bags = [path.parent for path in root.glob('**/metadata.yaml')]
    if not bags:
        raise SystemExit(f'no bag under {root}: run make demo first, or pass --bag')
    return max(bags, key=lambda path: path.stat().st_mtime)


def read_steps(bag: Path, steps: int) -> dict:
    """Return topic -> list of CDR bytes of the bag's per-step topics, ``steps`` each at most."""
    from rosbags.rosbag2 import Reader
    wanted = {topic for topics in node_topics().values() for topic in topics}
    messages = collections.defaultdict(list)
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, _, data in reader.messages(connections=connections):
            if len(messages[connection.topic]) < steps:
                messages[connection.topic].append(bytes(data))
    missing = wanted - set(messages)
    if missing:
        raise SystemExit(f'{bag}: no messages on {sorted(missing)}')
    return messages


def record_batches(messages: dict) -> list:
    """Return the RecordBatches (CDR) of the loop nodes' taps over the steps all topics have."""
    from array import array
    from msbs_ros_common.record_tap import RECORD_BATCH
    from msbs_ros_common.wire import installed
    layout = installed().layout(RECORD_BATCH)
    record, pack = layout.record, layout.packer(layout.record)
    steps = min(len(values) for values in messages.values())
    steps -= steps % BATCH_STEPS
    taps = tuple(node_topics().values())
    batches = []
    for first in range(0, steps, BATCH_STEPS):
        for topics in taps:
            index, ends, data = bytearray(), array('I'), bytearray()
            for step in range(first, first + BATCH_STEPS):
                for position, topic in enumerate(topics):
                    index.append(position)
                    data += messages[topic][step]
                    ends.append(len(data))
            batches.append(pack(record(topic_names=topics, topic_index=bytes(index),
                                       ends=ends, data=bytes(data))))
    return batches


def recorder_path(batches, out: Path) -> float:
    """Return the wall time [s] of a RecorderNode taking ``batches`` and closing its bag."""
    import rclpy
    from msbs_bringup.bag_io import TAP_TOPICS
    from msbs_bringup.recorder_node import RecorderNode
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-p', f'output_dir:={out}'])
    try:
        node = RecorderNode(context=context)
        taps = {node.resolve_topic_name(name) for name in TAP_TOPICS}
        take = next(s.callback for s in node.subscriptions if s.topic_name in taps)
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):     # the bag's closing lines
            for batch in batches:
                take(batch)
            node.close_bag()
        elapsed = time.perf_counter() - start
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return elapsed


def entries_of(batches) -> list:
    """Return, per batch, its messages as (topic, stamp [ns], bytes) in order."""
    from msbs_bringup.recorder_node import tapped_messages
    from msbs_ros_common.record_tap import RECORD_BATCH
    from msbs_ros_common.wire import installed
    messages = installed()
    read_batch = messages.layout(RECORD_BATCH).unpacker()
    stamp_of = {topic: messages.layout(spec.msgtype).stamp_reader()
                for topic, spec in resolved_topics().items() if spec.stamp != 'receive'}
    out = []
    for data in batches:
        batch = read_batch(data)
        names = batch.topic_names
        out.append([(names[index], stamp_of[names[index]](raw), bytes(raw))
                    for index, raw in tapped_messages(batch)])
    return out


def resolved_topics() -> dict:
    """Return the recorded topics by the names a node in the root namespace resolves."""
    from msbs_bringup.bag_io import TOPICS
    return {_absolute(spec.name): spec for spec in TOPICS}


def bag_recorder_path(entries, out: Path) -> float:
    """Return the wall time [s] of BagRecorder.add_many per batch and its close."""
    from msbs_bringup.bag_io import BagRecorder
    from msbs_ros_common.wire import installed
    bag = BagRecorder(out, installed().typestore, resolved_topics())
    start = time.perf_counter()
    for batch in entries:
        bag.add_many(batch)
    bag.close()
    return time.perf_counter() - start


def writer_path(entries, out: Path) -> float:
    """Return the wall time [s] of rosbags' Writer.write per message, in time order."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from msbs_bringup.bag_io import BAG_VERSION
    from msbs_ros_common.wire import installed
    store = installed().typestore
    ordered = sorted((stamp, seq, topic, data) for seq, (topic, stamp, data)
                     in enumerate(entry for batch in entries for entry in batch))
    writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    specs = resolved_topics()
    connections = {topic: writer.add_connection(topic, specs[topic].msgtype, typestore=store)
                   for topic in {entry[2] for entry in ordered}}
    start = time.perf_counter()
    for stamp, _, topic, data in ordered:
        writer.write(connections[topic], stamp, data)
    writer.close()
    return time.perf_counter() - start


def main(argv=None) -> int:
    """Print the recorder's cost per message written, and of its two inner parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--bag', type=Path, default=None,
                        help='a bag of the project (default: newest under results/bags)')
    parser.add_argument('--steps', type=int, default=20000)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    from msbs_bringup.domain import choose_domain, requested_domain
    from msbs_ros_common.environment import apply_ros_defaults
    apply_ros_defaults(os.environ, choose_domain(requested_domain(args.domain_id)))
    bag = args.bag or newest_bag(Path('results') / 'bags')
    batches = record_batches(read_steps(bag, args.steps))
    entries = entries_of(batches)
    count = sum(len(batch) for batch in entries)
    print(f'{bag}: {count} messages in {len(batches)} record batches')
    paths = (('recorder, record taps to bag (RecorderNode)', recorder_path, batches),
             ('BagRecorder.add_many (reorder window and bag)', bag_recorder_path, entries),
             ('rosbags Writer.write (bag)', writer_path, entries))
    scratch = Path(tempfile.mkdtemp(prefix='recorder_cost_'))
    try:
        for label, path, data in paths:
            best = float('inf')
            for repeat in range(args.repeats):
                out = scratch / f'{path.__name__}_{repeat}'
                best = min(best, path(data, out))
                shutil.rmtree(out, ignore_errors=True)
            print(f'{label:50s} {best / count * 1e6:6.2f} us per message')
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

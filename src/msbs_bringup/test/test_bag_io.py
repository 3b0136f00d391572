"""
Tests of the bag writer helpers: definitions and hashes, time ordering, QoS, flush, timeline.

ROS-free except the offered-QoS test, which compares the bag with the rclpy profiles. The
messages are packed by the wire layer (``msbs_ros_common.wire``) from the package's
definitions.
"""

import json
from pathlib import Path
import sys

from msbs_ros_common.wire import MessageSet, project_typestore
import pytest
from rosbags.rosbag2 import Reader

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from msbs_bringup.bag_io import (  # noqa: E402
    BagIoError,
    BagRecorder,
    flush_open_chunk,
    TOPICS,
)
from msbs_bringup.timeline import StrategyTimeline  # noqa: E402
from ros_env import install_base  # noqa: E402

MSG_DIR = HERE.parent.parent / 'msbs_interfaces' / 'msg'
MEASUREMENT = 'msbs_interfaces/msg/Measurement'


@pytest.fixture(scope='module')
def messages():
    return MessageSet(MSG_DIR)


@pytest.fixture(scope='module')
def store(messages):
    return messages.typestore


def _measurement(messages, sec, nanosec, step):
    layout = messages.layout(MEASUREMENT)
    header, time = messages.record('std_msgs/msg/Header'), messages.record(
        'builtin_interfaces/msg/Time')
    values = {name: 0.0 for name in layout.fields}
    values.update(header=header(stamp=time(sec=sec, nanosec=nanosec), frame_id=''), step=step)
    return layout.pack(layout.record(**values))


def _step(store, data):
    return store.deserialize_cdr(data, MEASUREMENT).step


def test_type_hashes_equal_those_rosidl_generated(messages):
    base = install_base() / 'msbs_interfaces' / 'share' / 'msbs_interfaces' / 'msg'
    if not base.is_dir():
        pytest.skip(f'{base} not built')
    store = project_typestore(MSG_DIR)            # what the recorder registers
    assert messages.project_types()
    for typename in messages.project_types():
        generated = json.loads((base / f'{typename.rsplit("/", 1)[-1]}.json').read_text())
        assert generated['type_hashes'][0]['hash_string'] == store.hash_rihs01(typename)


def test_the_bag_declares_each_topic_with_the_definition_and_hash_of_its_typestore(
        tmp_path, messages, store):
    topics = {'/' + s.name.lstrip('/'): s for s in TOPICS}
    bag = BagRecorder(tmp_path / 'bag', store, topics)
    bag.close()
    with Reader(tmp_path / 'bag') as reader:
        declared = {c.topic: (c.msgtype, c.msgdef.data, c.digest) for c in reader.connections}
    assert sorted(declared) == sorted(topics)
    assert messages.layout(MEASUREMENT).definition == declared[
        '/msbs/sensor/measurement'][1]                # the definition the wire layer reads
    for name, spec in topics.items():
        msgtype, definition, digest = declared[name]
        assert msgtype == spec.msgtype
        assert definition == store.generate_msgdef(spec.msgtype, ros_version=2)[0]
        assert digest == store.hash_rihs01(spec.msgtype)


def test_messages_delivered_out_of_order_are_written_in_time_order(tmp_path, messages, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=2_000_000)
    order = [0, 2, 1, 3, 5, 4, 6]
    for k in order:
        bag.add(topic, k * 1_000_000, _measurement(messages, 0, k * 1_000_000, k))
    bag.set_custom_data('scenario', 'ordering')
    bag.close()
    with Reader(tmp_path / 'bag') as reader:
        stamps = [t for _, t, _ in reader.messages()]
        steps = [_step(store, d) for _, _, d in reader.messages()]
        assert reader.storage.metadata.custom['scenario'] == 'ordering'
    assert stamps == sorted(stamps)
    assert steps == sorted(order)
    assert bag.late_messages == 0


def test_message_later_than_the_window_is_kept_and_counted(tmp_path, messages, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0)
    for k in (0, 5, 1):
        bag.add(topic, k, _measurement(messages, 0, k, k))
    bag.close()
    assert bag.late_messages == 1
    assert bag.counts() == {topic: 3}


def test_messages_queued_together_are_the_same_messages_in_time_order(
        tmp_path, messages, store):
    # the recorder queues the messages of a record tap together: the same messages and
    # counts as one add per message, and the window is looked at once, after the whole batch
    # is queued, so a message of the batch that one add at a time finds beyond the window
    # is still written in time order
    topics = {'/' + s.name: s for s in TOPICS if s.name.startswith('msbs/')}
    arrival = [('/msbs/plant/measurement', k) for k in (0, 1, 2)] + \
        [('/msbs/sensor/measurement', k) for k in (0, 1, 2)] + \
        [('/msbs/plant/measurement', 9), ('/msbs/sensor/measurement', 4),
         ('/msbs/sensor/measurement', 3)]
    messages = [(topic, k * 1_000_000, _measurement(messages, 0, k * 1_000_000, k))
                for topic, k in arrival]
    written = {}
    for name, batches in (('single', [[m] for m in messages]),
                          ('together', [messages[:6], messages[6:]])):
        bag = BagRecorder(tmp_path / name, store, topics, reorder_window_ns=2_000_000)
        for batch in batches:
            bag.add_many(batch)
        bag.close()
        with Reader(tmp_path / name) as reader:
            written[name] = ([(c.topic, t) for c, t, _ in reader.messages()],
                             bag.counts(), bag.late_messages)
    single, together = written['single'], written['together']
    # one by one, step 9 of the plant moves the window past step 3 of the sensor
    assert single[2] == 1 and together[2] == 0
    assert [t for _, t in together[0]] == sorted(t for _, t in together[0])
    assert sorted(together[0]) == sorted(single[0]) == sorted(
        (topic, k * 1_000_000) for topic, k in arrival)
    counts = {topic: count for topic, count in together[1].items() if count}
    assert together[1] == single[1]
    assert counts == {'/msbs/plant/measurement': 4, '/msbs/sensor/measurement': 5}


def test_a_topic_not_recorded_is_refused_after_the_messages_before_it(
        tmp_path, messages, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0)
    with pytest.raises(BagIoError, match='not recorded'):
        bag.add_many([(topic, 0, _measurement(messages, 0, 0, 0)),
                      ('/elsewhere', 1, b'\x00\x01\x00\x00')])
    bag.add(topic, 1_000_000, _measurement(messages, 0, 1_000_000, 1))
    bag.close()
    assert bag.counts() == {topic: 2}
    with Reader(tmp_path / 'bag') as reader:
        assert [t for _, t, _ in reader.messages()] == [0, 1_000_000]


def test_timeline_records_initial_strategy_and_each_switch():
    timeline = StrategyTimeline()
    changes = [timeline.update(stamp_ns=k, step=k, strategy=s, previous_strategy=p,
                               switch_count=c)
               for k, (s, p, c) in enumerate([('pid', '', 0), ('pid', '', 0),
                                              ('geometric', 'pid', 1),
                                              ('geometric', 'pid', 1),
                                              ('geometric', 'geometric', 2)])]
    assert changes == [True, False, True, False, True]
    assert [(e.step, e.strategy, e.previous_strategy) for e in timeline.entries] == [
        (0, 'pid', ''), (2, 'geometric', 'pid'), (4, 'geometric', 'geometric')]


def test_offered_qos_in_the_bag_is_what_the_publishers_offer(tmp_path, store):
    from msbs_ros_common.qos import PUBLISHER_QOS
    from rclpy.qos import DurabilityPolicy, qos_profile_parameter_events
    topics = {'/' + s.name.lstrip('/'): s for s in TOPICS}
    bag = BagRecorder(tmp_path / 'bag', store, topics)
    bag.close()
    with Reader(tmp_path / 'bag') as reader:
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    for name, spec in topics.items():
        [qos] = offered[name]
        profile = PUBLISHER_QOS if spec.qos == 'graph' else qos_profile_parameter_events
        assert (qos.history.name, qos.depth, qos.reliability.name, qos.durability.name) == (
            profile.history.name, profile.depth, profile.reliability.name,
            profile.durability.name), name
    # the graph's publishers are volatile (a late reader starts at the current step,
    # docs/qos.md): `ros2 bag play` must offer that too
    [clock_qos] = offered['/clock']
    assert PUBLISHER_QOS.durability == DurabilityPolicy.VOLATILE
    assert clock_qos.durability.name == 'VOLATILE'


def test_flushed_messages_are_on_disk_before_the_bag_is_closed(tmp_path, messages, store):
    # fences bag_io.flush_open_chunk, the one use of rosbags' MCAP writer internals
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0,
                      sync_interval_ns=0)
    for k in range(20):
        bag.add(topic, k * 1_000_000, _measurement(messages, 0, k * 1_000_000, k))
    assert flush_open_chunk(bag._writer)
    assert not flush_open_chunk(bag._writer)                  # nothing left to write
    steps = []
    with open(next((tmp_path / 'bag').glob('*.mcap')), 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    steps.append(_step(store, record.data))
        except Exception:                                     # the unfinished end of the file
            pass
    assert steps == list(range(20))
    bag.close()

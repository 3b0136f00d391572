"""
Tests of the bag writer helpers: typestore, stamps, time ordering, QoS, flush, timeline.

ROS-free except the offered-QoS test, which compares the bag with the rclpy profiles.
"""

import json
from pathlib import Path
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from msbs_bringup.bag_io import (  # noqa: E402
    BagIoError,
    BagRecorder,
    flush_open_chunk,
    project_typestore,
    stamp_ns_from_cdr,
    status_labels_from_cdr,
    TOPICS,
)
from msbs_bringup.timeline import StrategyTimeline  # noqa: E402
from ros_env import install_base  # noqa: E402

MSG_DIR = HERE.parent.parent / 'msbs_interfaces' / 'msg'


@pytest.fixture(scope='module')
def store():
    return project_typestore(str(MSG_DIR))


def _measurement(store, sec, nanosec, step):
    cls = store.types['msbs_interfaces/msg/Measurement']
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
        frame_id='')
    msg = cls(header=header, step=step, z_front=1e-3, z_rear=-1e-3, current_front=1.0,
              current_rear=1.1, z_front_valid=True, z_rear_valid=True,
              current_front_valid=True, current_rear_valid=True)
    return store.serialize_cdr(msg, 'msbs_interfaces/msg/Measurement')


def test_stamp_is_read_from_the_cdr_header_of_a_measurement(store):
    data = _measurement(store, 12, 345_678_901, 3)
    assert stamp_ns_from_cdr(data) == 12_345_678_901


def test_stamp_of_a_big_endian_buffer_is_read_big_endian(store):
    little = bytearray(_measurement(store, 2, 7, 1))
    big = bytes([0, 0, 0, 0]) + (2).to_bytes(4, 'big') + (7).to_bytes(4, 'big') + little[12:]
    assert stamp_ns_from_cdr(big) == 2_000_000_007


def test_too_short_buffer_is_rejected():
    with pytest.raises(BagIoError):
        stamp_ns_from_cdr(b'\x00\x01\x00\x00\x01')


def _status(store, *, frame_id, strategy, previous, switch_count, little_endian=True):
    t = store.types
    time = t['builtin_interfaces/msg/Time']
    msg = t['msbs_interfaces/msg/ControllerStatus'](
        header=t['std_msgs/msg/Header'](stamp=time(sec=7, nanosec=500_000), frame_id=frame_id),
        step=15001, strategy=strategy, previous_strategy=previous,
        last_switch_stamp=time(sec=3, nanosec=250), switch_count=switch_count,
        error_names=['e_zc', 'e_theta'], errors=np.array([1e-4, -2e-3]),
        error_units=['m', 'rad'], current_demand_front=1.5, current_demand_rear=1.4,
        voltage_front=3.0, voltage_rear=-2.0, voltage_saturated_front=False,
        voltage_saturated_rear=True, failsafe_active=False, measurement_valid=True,
        invalid_measurements=2, stale_measurements=1, state_estimate=np.arange(6.0),
        z_cm_estimate=1e-4, pitch_estimate=-1e-3)
    return store.serialize_cdr(msg, 'msbs_interfaces/msg/ControllerStatus',
                               little_endian=little_endian)


@pytest.mark.parametrize('little_endian', (True, False))
def test_status_labels_are_read_from_the_cdr_bytes_at_any_padding(store, little_endian):
    # strings of every length modulo 8 move the fields after them through every padding
    for n in range(9):
        frame_id, strategy, previous = 'f' * n, 'geometric'[:n] or 'pid', 'p' * ((n * 3) % 8)
        data = _status(store, frame_id=frame_id, strategy=strategy, previous=previous,
                       switch_count=n + 40, little_endian=little_endian)
        labels = status_labels_from_cdr(data)
        assert labels == (7_000_500_000, 15001, strategy, previous, n + 40), (n, labels)


def test_a_truncated_status_is_a_named_error(store):
    data = _status(store, frame_id='', strategy='pid', previous='', switch_count=0)
    with pytest.raises(BagIoError):
        status_labels_from_cdr(data[:24])


def test_missing_message_directory_is_a_named_error(tmp_path):
    with pytest.raises(BagIoError, match='not found'):
        project_typestore(str(tmp_path))


def test_type_hashes_equal_those_rosidl_generated():
    base = install_base() / 'msbs_interfaces' / 'share' / 'msbs_interfaces' / 'msg'
    if not base.is_dir():
        pytest.skip(f'{base} not built')
    store = project_typestore(str(MSG_DIR))
    for name in ('Measurement', 'VoltageCommand', 'PlantTruth', 'ControllerStatus'):
        generated = json.loads((base / f'{name}.json').read_text())
        assert (generated['type_hashes'][0]['hash_string']
                == store.hash_rihs01(f'msbs_interfaces/msg/{name}'))


def test_messages_delivered_out_of_order_are_written_in_time_order(tmp_path, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=2_000_000)
    order = [0, 2, 1, 3, 5, 4, 6]
    for k in order:
        bag.add(topic, k * 1_000_000, _measurement(store, 0, k * 1_000_000, k))
    bag.set_custom_data('scenario', 'ordering')
    bag.close()
    with Reader(tmp_path / 'bag') as reader:
        stamps = [t for _, t, _ in reader.messages()]
        steps = [store.deserialize_cdr(d, c.msgtype).step for c, _, d in reader.messages()]
        assert reader.storage.metadata.custom['scenario'] == 'ordering'
    assert stamps == sorted(stamps)
    assert steps == sorted(order)
    assert bag.late_messages == 0


def test_message_later_than_the_window_is_kept_and_counted(tmp_path, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0)
    for k in (0, 5, 1):
        bag.add(topic, k, _measurement(store, 0, k, k))
    bag.close()
    assert bag.late_messages == 1
    assert bag.counts() == {topic: 3}


def test_messages_queued_together_are_the_same_messages_in_time_order(tmp_path, store):
    # the recorder queues the messages of a record tap together: the same messages and
    # counts as one add per message, and the window is looked at once, after the whole batch
    # is queued, so a message of the batch that one add at a time finds beyond the window
    # is still written in time order
    topics = {'/' + s.name: s for s in TOPICS if s.name.startswith('msbs/')}
    arrival = [('/msbs/plant/measurement', k) for k in (0, 1, 2)] + \
        [('/msbs/sensor/measurement', k) for k in (0, 1, 2)] + \
        [('/msbs/plant/measurement', 9), ('/msbs/sensor/measurement', 4),
         ('/msbs/sensor/measurement', 3)]
    messages = [(topic, k * 1_000_000, _measurement(store, 0, k * 1_000_000, k))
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


def test_a_topic_not_recorded_is_refused_after_the_messages_before_it(tmp_path, store):
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0)
    with pytest.raises(BagIoError, match='not recorded'):
        bag.add_many([(topic, 0, _measurement(store, 0, 0, 0)),
                      ('/elsewhere', 1, b'\x00\x01\x00\x00')])
    bag.add(topic, 1_000_000, _measurement(store, 0, 1_000_000, 1))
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


def test_flushed_messages_are_on_disk_before_the_bag_is_closed(tmp_path, store):
    # fences bag_io.flush_open_chunk, the one use of rosbags' MCAP writer internals
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    topic = '/msbs/sensor/measurement'
    spec = next(s for s in TOPICS if s.name == 'msbs/sensor/measurement')
    bag = BagRecorder(tmp_path / 'bag', store, {topic: spec}, reorder_window_ns=0,
                      sync_interval_ns=0)
    for k in range(20):
        bag.add(topic, k * 1_000_000, _measurement(store, 0, k * 1_000_000, k))
    assert flush_open_chunk(bag._writer)
    assert not flush_open_chunk(bag._writer)                  # nothing left to write
    steps = []
    with open(next((tmp_path / 'bag').glob('*.mcap')), 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    steps.append(store.deserialize_cdr(
                        record.data, 'msbs_interfaces/msg/Measurement').step)
        except Exception:                                     # the unfinished end of the file
            pass
    assert steps == list(range(20))
    bag.close()

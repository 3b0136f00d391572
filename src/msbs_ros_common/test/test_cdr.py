"""The hand-packed CDR of the loop's messages against rclpy's serialization, field for field."""

import functools
import math
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from msbs_interfaces.msg import (
    ControllerStatus, ControllerStatusBatch, Measurement, PlantTruth, PlantTruthBatch,
    VoltageCommand)
from msbs_ros_common import cdr
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

#: PlantTruth's doubles and flags in .msg order, without the counters that follow them.
_TRUTH_TYPES = PlantTruth.get_fields_and_field_types()
TRUTH_FLOATS = tuple(n for n, t in _TRUTH_TYPES.items()
                     if t == 'double' and n != 'command_latency')
TRUTH_FLAGS = tuple(n for n, t in _TRUTH_TYPES.items()
                    if t == 'boolean' and n != 'failsafe_active')


def _fields(msg):
    """Return every field of a message as plain Python values (nested, arrays as lists)."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {name: _fields(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or hasattr(msg, 'tolist'):
        return [_fields(value) for value in (msg.tolist() if hasattr(msg, 'tolist') else msg)]
    return msg


@functools.lru_cache(maxsize=None)
def _typestore():
    """Return a rosbags Jazzy typestore with the installed msbs_interfaces messages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(get_package_share_directory('msbs_interfaces')) / 'msg'
    for path in msg_dir.glob('*.msg'):
        store.register(get_types_from_msg(path.read_text(), f'msbs_interfaces/msg/{path.stem}'))
    return store


def _same_as_rclpy(data: bytes, expected):
    """
    Assert that rclpy decodes ``data`` to ``expected``, field for field, and rosbags too.

    rosbags checks the size exactly and writes zero padding, so its serialization of what it
    decoded is ``data`` byte for byte (rclpy's own bytes have uninitialised padding and, for
    some sequences, spare bytes at the end).
    """
    decoded = deserialize_message(data, type(expected))
    assert _fields(decoded) == _fields(expected)
    assert data[:4] == serialize_message(expected)[:4] == cdr.ENCAPSULATION
    msgtype = type(expected).__module__.split('.')[0] + '/msg/' + type(expected).__name__
    store = _typestore()
    assert store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype) == data


def _truth(step, variant):
    values = {name: 0.001 * (i + 1) * (step + 1) for i, name in enumerate(TRUTH_FLOATS)}
    flags = {name: bool((i + step) % 2) for i, name in enumerate(TRUTH_FLAGS)}
    msg = PlantTruth(step=step, variant=variant, commands_missed=3 + step,
                     commands_rejected=2, failsafe_active=step % 2 == 0, command_step=step + 1,
                     command_latency=1.5e-4, late_ticks=7, **values, **flags)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000 * step
    return msg


def _truth_values(msg):
    stamp = msg.header.stamp
    return ((msg.variant,), stamp.sec, stamp.nanosec, 1, b'', msg.step,
            *cdr.string_values(msg.variant), *(getattr(msg, n) for n in TRUTH_FLOATS),
            *(getattr(msg, n) for n in TRUTH_FLAGS), msg.commands_missed, msg.commands_rejected,
            msg.failsafe_active, msg.command_step, msg.command_latency, msg.late_ticks)


def _status(step, strategy, names, units, previous=''):
    msg = ControllerStatus(
        step=step, strategy=strategy, previous_strategy=previous, switch_count=step % 3,
        error_names=list(names), errors=[0.25 * (k + 1) for k in range(len(names))],
        error_units=list(units), current_demand_front=1.25, current_demand_rear=-0.5,
        voltage_front=3.0, voltage_rear=-4.5, voltage_saturated_front=True,
        voltage_saturated_rear=False, failsafe_active=False, measurement_valid=True,
        invalid_measurements=4, stale_measurements=5,
        state_estimate=[0.1 * k for k in range(6)], z_cm_estimate=1e-3, pitch_estimate=-2e-3)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 1000 + step
    msg.last_switch_stamp.sec, msg.last_switch_stamp.nanosec = 2, 999
    return msg


def _status_values(msg):
    def sequence(values):
        return (len(values),) + tuple(v for s in values for v in cdr.string_values(s))
    return ((msg.strategy, msg.previous_strategy, tuple(msg.error_names), len(msg.errors),
             tuple(msg.error_units)),
            msg.header.stamp.sec, msg.header.stamp.nanosec, 1, b'', msg.step,
            *cdr.string_values(msg.strategy), *cdr.string_values(msg.previous_strategy),
            msg.last_switch_stamp.sec, msg.last_switch_stamp.nanosec, msg.switch_count,
            *sequence(msg.error_names), len(msg.errors), *msg.errors,
            *sequence(msg.error_units), msg.current_demand_front, msg.current_demand_rear,
            msg.voltage_front, msg.voltage_rear, msg.voltage_saturated_front,
            msg.voltage_saturated_rear, msg.failsafe_active, msg.measurement_valid,
            msg.invalid_measurements, msg.stale_measurements, *msg.state_estimate,
            msg.z_cm_estimate, msg.pitch_estimate)


def test_packed_measurement_is_the_message_rclpy_serializes():
    expected = Measurement(step=2**40 + 3, z_front=1.5e-3, z_rear=-2.5e-4, current_front=1.75,
                           current_rear=math.nan, z_front_valid=True, z_rear_valid=False,
                           current_front_valid=True, current_rear_valid=False)
    expected.header.stamp.sec, expected.header.stamp.nanosec = 7, 999_999_999
    data = cdr.MEASUREMENT.pack(cdr.ENCAPSULATION, 7, 999_999_999, 1, b'', 2**40 + 3, 1.5e-3,
                                -2.5e-4, 1.75, math.nan, True, False, True, False)
    decoded = deserialize_message(data, Measurement)
    assert math.isnan(decoded.current_rear)
    decoded.current_rear = expected.current_rear = 0.0
    assert _fields(decoded) == _fields(expected)
    assert len(data) == len(serialize_message(expected))       # rclpy's is exact here


def test_reading_a_measurement_gives_its_fields_in_layout_order():
    msg = Measurement(step=41, z_front=1.0, z_rear=2.0, current_front=3.0, current_rear=4.0,
                      z_front_valid=True, z_rear_valid=True, current_front_valid=False,
                      current_rear_valid=True)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 5, 6
    fields = cdr.read_measurement(serialize_message(msg))
    assert fields[1:3] == (5, 6)
    assert fields[5:] == (41, 1.0, 2.0, 3.0, 4.0, True, True, False, True)


def test_a_measurement_with_a_frame_id_is_read_with_the_layout_of_its_length():
    msg = Measurement(header=Header(frame_id='rig_ccd_front'), step=9, z_front=0.5,
                      z_rear_valid=True)
    msg.header.stamp.sec = 11
    fields = cdr.read_measurement(serialize_message(msg))
    assert fields[1] == 11
    assert fields[3] == len('rig_ccd_front') + 1
    assert fields[4].rstrip(b'\0') == b'rig_ccd_front'
    assert fields[5:8] == (9, 0.5, 0.0)
    assert fields[11] is True
    # and packed again with that frame_id it is the same message
    data = cdr.measurement_layout('rig_ccd_front').pack(*fields)
    assert _fields(deserialize_message(data, Measurement)) == _fields(msg)


def test_packed_command_and_clock_are_the_messages_rclpy_serializes():
    command = VoltageCommand(step=77, voltage_front=-12.5, voltage_rear=3.25)
    command.header.stamp.sec, command.header.stamp.nanosec = 1, 500_000
    _same_as_rclpy(cdr.COMMAND.pack(cdr.ENCAPSULATION, 1, 500_000, 1, b'', 77, -12.5, 3.25),
                   command)
    assert cdr.read_command(serialize_message(command))[5:] == (77, -12.5, 3.25)
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 2**31 - 1, 123
    _same_as_rclpy(cdr.CLOCK.pack(cdr.ENCAPSULATION, 2**31 - 1, 123), clock)
    assert cdr.read_clock(serialize_message(clock)) == (2**31 - 1, 123)


@pytest.mark.parametrize('variant', ['nonlinear', 'linear'])
def test_one_packed_truth_is_the_per_step_message_rclpy_serializes(variant):
    packed = cdr.SampleBatch(cdr.truth_layout, single=True)
    expected = _truth(5, variant)
    packed.add(*_truth_values(expected))
    _same_as_rclpy(packed.payload(), expected)


def test_a_truth_batch_of_both_variants_is_the_batch_rclpy_serializes():
    # 'nonlinear' and 'linear' differ in length: each sample starts at another alignment
    samples = [_truth(k, 'nonlinear' if k < 3 else 'linear') for k in range(5)]
    packed = cdr.SampleBatch(cdr.truth_layout)
    for sample in samples:
        packed.add(*_truth_values(sample))
    assert packed.count == 5
    _same_as_rclpy(packed.payload(), PlantTruthBatch(samples=samples))
    packed.clear()
    packed.add(*_truth_values(samples[4]))
    _same_as_rclpy(packed.payload(), PlantTruthBatch(samples=samples[4:]))


def test_a_status_batch_across_strategy_switches_is_the_batch_rclpy_serializes():
    samples = [_status(0, 'pid', ['e_front', 'e_rear'], ['m', 'm']),
               _status(1, 'geometric', ['e_zc', 'e_theta'], ['m', 'rad'], previous='pid'),
               _status(2, 'feedback_decoupling', ['e'], ['m'], previous='geometric'),
               _status(3, 'pid', [], [], previous='feedback_decoupling')]
    packed = cdr.SampleBatch(cdr.status_layout)
    for sample in samples:
        packed.add(*_status_values(sample))
    _same_as_rclpy(packed.payload(), ControllerStatusBatch(samples=samples))
    single = cdr.SampleBatch(cdr.status_layout, single=True)
    single.add(*_status_values(samples[1]))
    _same_as_rclpy(single.payload(), samples[1])


def test_a_sample_as_a_message_between_batched_ones_is_what_rclpy_serializes():
    # taken between samples of a batch, at every alignment the batch's samples start at
    truths = [_truth(k, 'nonlinear' if k % 2 else 'linear') for k in range(4)]
    statuses = [_status(0, 'pid', ['e_front', 'e_rear'], ['m', 'm']),
                _status(1, 'geometric', ['e_zc', 'e_theta'], ['m', 'rad'], previous='pid'),
                _status(2, 'feedback_decoupling', ['e'], ['m'], previous='geometric')]
    for layout, samples, values_of, batch_type in (
            (cdr.truth_layout, truths, _truth_values, PlantTruthBatch),
            (cdr.status_layout, statuses, _status_values, ControllerStatusBatch)):
        packed = cdr.SampleBatch(layout)
        for sample in samples:
            packed.add(*values_of(sample))
            _same_as_rclpy(packed.message(*values_of(sample)), sample)
        _same_as_rclpy(packed.payload(), batch_type(samples=samples))


def _record_batch(topics, messages):
    names = cdr.record_batch_names(topics)
    index = bytes(i for i, _ in messages)
    data = b''.join(raw for _, raw in messages)
    ends, end = [], 0
    for _, raw in messages:
        end += len(raw)
        ends.append(end)
    return cdr.pack_record_batch(names, index, ends, data)


@pytest.mark.parametrize('topics', [('/clock', '/msbs/plant/measurement', '/msbs/plant/truth'),
                                    ('/a',), ('/msbs/controller/command', '/xy')])
def test_a_packed_record_batch_is_the_message_rclpy_decodes(topics):
    from msbs_interfaces.msg import RecordBatch
    clock = serialize_message(Clock())
    measurement = serialize_message(Measurement(step=7, z_front=1e-3))
    messages = [(0, clock), (len(topics) - 1, measurement), (0, b'\x00\x01\x00\x00\x05')]
    data = _record_batch(topics, messages)
    expected = RecordBatch(topic_names=list(topics), topic_index=[i for i, _ in messages],
                           data=b''.join(raw for _, raw in messages))
    expected.ends = [len(clock), len(clock) + len(measurement),
                     len(clock) + len(measurement) + 5]
    _same_as_rclpy(data, expected)


def test_a_record_batch_reads_back_its_topics_and_messages_byte_for_byte():
    from msbs_interfaces.msg import RecordBatch
    raw = [serialize_message(VoltageCommand(step=k, voltage_front=0.5 * k)) for k in range(5)]
    msg = RecordBatch(topic_names=['/msbs/controller/command', '/other'],
                      topic_index=[0, 1, 0, 0, 1], data=b''.join(raw))
    msg.ends = [sum(len(r) for r in raw[:k + 1]) for k in range(5)]
    names, messages = cdr.read_record_batch(serialize_message(msg))     # rclpy's bytes
    assert names == ('/msbs/controller/command', '/other')
    assert [(i, bytes(m)) for i, m in messages] == list(zip([0, 1, 0, 0, 1], raw))


def test_an_empty_record_batch_reads_as_no_messages():
    names, messages = cdr.read_record_batch(_record_batch(('/clock',), []))
    assert names == ('/clock',) and messages == []


def test_a_truncated_record_batch_is_refused():
    data = _record_batch(('/clock',), [(0, serialize_message(Clock()))])
    with pytest.raises(cdr.RecordBatchError):
        cdr.read_record_batch(data[:-3])
    with pytest.raises(cdr.RecordBatchError):
        cdr.read_record_batch(data[:10])

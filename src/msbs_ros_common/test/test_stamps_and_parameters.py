"""The graph's stamp conversion and the descriptors generated from the core's parameter specs."""

from builtin_interfaces.msg import Time
from msbs_core.parameter_spec import ParameterSpec
from msbs_ros_common.parameters import descriptor, rejection
from msbs_ros_common.stamps import (
    stamp_from_ns, stamp_from_seconds, stamp_to_ns, stamp_to_seconds)
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter


def test_nanoseconds_round_trip_exactly_through_a_time_message():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 3 * 10**15 + 7):
        stamp = stamp_from_ns(ns)
        assert isinstance(stamp, Time)
        assert stamp.nanosec < 1_000_000_000
        assert stamp_to_ns(stamp) == ns
    assert (stamp_from_ns(2_500_000_001).sec, stamp_from_ns(2_500_000_001).nanosec) == \
        (2, 500_000_001)


def test_seconds_are_sec_plus_nanosec_times_1e_minus_9_and_round_to_the_nanosecond():
    stamp = Time(sec=12, nanosec=345_678_901)
    assert stamp_to_seconds(stamp) == 12 + 345_678_901 * 1e-9
    back = stamp_from_seconds(1.0000000006)
    assert (back.sec, back.nanosec) == (1, 1)
    assert stamp_to_ns(stamp_from_seconds(-3.0)) == 0
    filled = Time()
    assert stamp_from_seconds(0.25, filled) is filled and filled.nanosec == 250_000_000


def test_descriptor_carries_type_range_read_only_and_choices_of_the_spec():
    double = descriptor(ParameterSpec('a', 0.5, 'a [m]', (-1.0, 2.0), read_only=True))
    assert double.type == ParameterType.PARAMETER_DOUBLE and double.read_only
    assert [(r.from_value, r.to_value, r.step) for r in double.floating_point_range] == \
        [(-1.0, 2.0, 0.0)]
    assert not double.integer_range and double.description == 'a [m]'
    integer = descriptor(ParameterSpec('n', 1, 'n', (0, 7)))
    assert integer.type == ParameterType.PARAMETER_INTEGER and not integer.read_only
    assert [(r.from_value, r.to_value, r.step) for r in integer.integer_range] == [(0, 7, 1)]
    text = descriptor(ParameterSpec('s', 'x', 's', choices=('x', 'y')))
    assert text.type == ParameterType.PARAMETER_STRING
    assert text.additional_constraints == 'one of: x, y'
    assert not text.floating_point_range and not text.integer_range


def test_rejection_refuses_the_first_invalid_value_with_its_name():
    table = {'a': ParameterSpec('a', 0.5, '', (0.0, 1.0))}
    assert rejection(table, [Parameter('a', value=0.75), Parameter('other', value=5.0)]) is None
    refused = rejection(table, [Parameter('a', value=1.5)])
    assert not refused.successful and refused.reason.startswith('a: ')

"""Bulk CDR decoding gives exactly what rosbags' per-message deserializer gives, for every type."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_bag as syn  # noqa: E402

from msbs_analysis.cdr_bulk import decode_columns, UnsupportedLayout  # noqa: E402
from msbs_analysis.run import _series  # noqa: E402
from msbs_core.control import STRATEGIES  # noqa: E402

STORE = syn.typestore()
RNG = np.random.default_rng(7)


def _header(k, frame=''):
    Header = STORE.types['std_msgs/msg/Header']
    Time = STORE.types['builtin_interfaces/msg/Time']
    return Header(stamp=Time(sec=k // 2000, nanosec=(k % 2000) * 500_000), frame_id=frame)


def _status(k):
    Time = STORE.types['builtin_interfaces/msg/Time']
    cls = STORE.types['msbs_interfaces/msg/ControllerStatus']
    n_err = int(RNG.integers(0, 4))
    return cls(
        header=_header(k, frame='f' * int(RNG.integers(0, 3))), step=k,
        strategy=STRATEGIES[int(RNG.integers(3))],
        previous_strategy=STRATEGIES[int(RNG.integers(3))],
        last_switch_stamp=Time(sec=int(RNG.integers(0, 9)), nanosec=int(RNG.integers(1e9))),
        switch_count=int(RNG.integers(0, 5)),
        error_names=[f'e{i}' * (i + 1) for i in range(n_err)],
        errors=RNG.normal(size=n_err), error_units=['m'] * n_err,
        current_demand_front=RNG.normal(), current_demand_rear=RNG.normal(),
        voltage_front=RNG.normal(), voltage_rear=RNG.normal(),
        voltage_saturated_front=bool(RNG.integers(2)), voltage_saturated_rear=False,
        failsafe_active=bool(RNG.integers(2)), measurement_valid=True,
        invalid_measurements=int(RNG.integers(100)), stale_measurements=3,
        state_estimate=RNG.normal(size=6), z_cm_estimate=RNG.normal(),
        pitch_estimate=RNG.normal())


def _measurement(k):
    cls = STORE.types['msbs_interfaces/msg/Measurement']
    return cls(header=_header(k), step=k, z_front=RNG.normal(), z_rear=RNG.normal(),
               current_front=RNG.normal(), current_rear=RNG.normal(),
               z_front_valid=bool(RNG.integers(2)), z_rear_valid=True,
               current_front_valid=False, current_rear_valid=bool(RNG.integers(2)))


def _truth(k):
    cls = STORE.types['msbs_interfaces/msg/PlantTruth']
    fields = STORE.fielddefs['msbs_interfaces/msg/PlantTruth'][1]
    values = {}
    for name, (_, detail) in fields:
        if name == 'header':
            values[name] = _header(k)
        elif detail == ('bool', 0):
            values[name] = bool(RNG.integers(2))
        elif detail == ('string', 0):
            values[name] = ['nonlinear', 'linear'][int(RNG.integers(2))]
        elif detail in (('uint32', 0), ('uint64', 0)):
            values[name] = int(RNG.integers(0, 2**31))
        else:
            values[name] = float(RNG.normal())
    return cls(**values)


def _command(k):
    cls = STORE.types['msbs_interfaces/msg/VoltageCommand']
    return cls(header=_header(k), step=k, voltage_front=RNG.normal(), voltage_rear=RNG.normal())


def _clock(k):
    cls = STORE.types['rosgraph_msgs/msg/Clock']
    return cls(clock=_header(k).stamp)


def _assert_same_columns(expected, columns):
    assert sorted(expected.fields) == sorted(columns)
    for name, want in expected.fields.items():
        got = columns[name]
        assert got.shape == want.shape, name
        if want.dtype == object:
            assert got.dtype == object, name
            assert [list(v) if isinstance(v, (list, np.ndarray)) else v for v in got] == \
                [list(v) if isinstance(v, (list, np.ndarray)) else v for v in want], name
        else:
            assert got.dtype == want.dtype, name
            np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('typename, make', [
    ('msbs_interfaces/msg/ControllerStatus', _status),
    ('msbs_interfaces/msg/Measurement', _measurement),
    ('msbs_interfaces/msg/PlantTruth', _truth),
    ('msbs_interfaces/msg/VoltageCommand', _command),
])
def test_bulk_decoding_equals_rosbags_field_by_field(typename, make, little_endian):
    messages = [make(k) for k in range(400)]
    raws = [bytes(STORE.serialize_cdr(m, typename, little_endian=little_endian))
            for m in messages]
    columns = decode_columns(raws, typename, STORE.fielddefs)
    expected = _series([STORE.deserialize_cdr(r, typename) for r in raws])
    np.testing.assert_array_equal(np.sort(columns.stamps), expected.t)
    order = np.argsort(columns.stamps, kind='stable')
    _assert_same_columns(expected, {k: v[order] for k, v in columns.items()})


def test_status_with_many_layouts_keeps_the_message_order():
    raws = [bytes(STORE.serialize_cdr(_status(k), 'msbs_interfaces/msg/ControllerStatus'))
            for k in range(300)]
    columns = decode_columns(raws, 'msbs_interfaces/msg/ControllerStatus', STORE.fielddefs)
    np.testing.assert_array_equal(columns['step'], np.arange(300, dtype=float))
    assert len({len(r) for r in raws}) > 3       # several layouts were exercised


def test_a_header_less_type_decodes_its_time_field():
    raws = [bytes(STORE.serialize_cdr(_clock(k), 'rosgraph_msgs/msg/Clock')) for k in range(5)]
    columns = decode_columns(raws, 'rosgraph_msgs/msg/Clock', STORE.fielddefs)
    np.testing.assert_allclose(columns['clock'], np.arange(5) * 0.0005, rtol=0, atol=1e-12)


def test_nested_message_sequences_are_unsupported():
    event = STORE.types['rcl_interfaces/msg/ParameterEvent'](
        stamp=_header(0).stamp, node='/n', new_parameters=[], changed_parameters=[],
        deleted_parameters=[])
    raw = bytes(STORE.serialize_cdr(event, 'rcl_interfaces/msg/ParameterEvent'))
    with pytest.raises(UnsupportedLayout):
        decode_columns([raw], 'rcl_interfaces/msg/ParameterEvent', STORE.fielddefs)


def test_a_truncated_message_is_unsupported():
    raw = bytes(STORE.serialize_cdr(_status(1), 'msbs_interfaces/msg/ControllerStatus'))
    with pytest.raises(UnsupportedLayout):
        decode_columns([raw[:40]], 'msbs_interfaces/msg/ControllerStatus', STORE.fielddefs)


def test_no_messages_give_no_columns():
    columns = decode_columns([], 'msbs_interfaces/msg/VoltageCommand', STORE.fielddefs)
    assert columns.stamps.size == 0 and not columns

"""
A bag whose messages do not fit their definitions is refused naming the topic, type and offset.

Bags a broken recording could leave: one whose PlantTruth connection declares a definition
with a field inserted in the middle (``float64 coil_temperature_front``) while its messages
were packed with the package's definition (a recorder and nodes of different builds), the
same the other way round, and one with a single truncated message. ``load_run`` must raise
:class:`BagReadError` for each, never return values read shifted.
"""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parents[1] / 'msbs_ros_common' / 'test')]
import synthetic_bag as syn  # noqa: E402
from wire_values import edited_definitions, field_lines, samples  # noqa: E402

from msbs_analysis.run import BagReadError, load_run  # noqa: E402
from msbs_ros_common.wire import MessageSet  # noqa: E402

TRUTH = 'msbs_interfaces/msg/PlantTruth'
TOPIC = '/msbs/plant/truth'
STEPS = 50
NEW_LINE = 'float64 coil_temperature_front'


def _stamped(messages, typename, count):
    """Return ``count`` random records of ``typename`` with header stamps k ms, step k."""
    time = messages.record('builtin_interfaces/msg/Time')
    out = []
    for k, record in enumerate(samples(messages, typename, count)):
        header = record.header._replace(stamp=time(sec=0, nanosec=k * 1_000_000))
        out.append(record._replace(header=header, step=k))
    return out


def _messages(messages, truth_bytes):
    """Return the bag's messages: a clock and a PlantTruth per step (``truth_bytes``)."""
    clock = messages.layout('rosgraph_msgs/msg/Clock')
    time = messages.record('builtin_interfaces/msg/Time')
    out = []
    for k, truth in enumerate(truth_bytes):
        stamp = k * 1_000_000
        out.append(('/clock', stamp, clock.pack(clock.record(time(0, stamp)))))
        out.append((TOPIC, stamp, truth))
    return out


@pytest.fixture(scope='module')
def original():
    """Return the MessageSet of the package's definitions."""
    return MessageSet(syn.MSG_DIR)


def _topics():
    return {'/clock': 'rosgraph_msgs/msg/Clock', TOPIC: TRUTH}


def _assert_names_the_message(error, offset_limit):
    text = str(error)
    assert TOPIC in text and TRUTH in text, text
    offset = re.search(r'at byte (\d+)', text)
    assert offset and int(offset.group(1)) <= offset_limit, text


@pytest.fixture
def inserted(tmp_path):
    """Return the MessageSet of the definitions with :data:`NEW_LINE` in PlantTruth."""
    text = (syn.MSG_DIR / 'PlantTruth.msg').read_text(encoding='utf-8')
    edited_definitions(syn.MSG_DIR, tmp_path / 'msg',
                       {'PlantTruth': (len(field_lines(text)) // 2, NEW_LINE)})
    messages = MessageSet(tmp_path / 'msg')
    assert 'coil_temperature_front' in messages.layout(TRUTH).fields
    return messages


@pytest.mark.parametrize('declared_has_the_field', [True, False])
def test_a_bag_whose_truth_definition_is_not_that_of_its_messages_is_a_read_error(
        tmp_path, original, inserted, declared_has_the_field):
    # declared with the field, packed without: a recorder built after the nodes; the other
    # way round: nodes built after the recorder
    declared, packer = (inserted, original) if declared_has_the_field else (original, inserted)
    layout = packer.layout(TRUTH)
    packed = [layout.pack(r) for r in _stamped(packer, TRUTH, STEPS)]
    bag = syn.write_bag(tmp_path / 'mismatched', declared.typestore, _topics(),
                        _messages(original, packed))
    with pytest.raises(BagReadError) as caught:
        load_run(bag)
    _assert_names_the_message(caught.value, max(len(raw) for raw in packed))
    # the same messages under the definition they were packed with load
    good = syn.write_bag(tmp_path / 'matching', packer.typestore, _topics(),
                         _messages(original, packed))
    run = load_run(good)
    np.testing.assert_array_equal(run.truth['step'], np.arange(STEPS))


def test_a_bag_with_one_truncated_truth_message_is_a_read_error(tmp_path, original):
    layout = original.layout(TRUTH)
    packed = [layout.pack(r) for r in _stamped(original, TRUTH, STEPS)]
    packed[STEPS // 2] = packed[STEPS // 2][:-8]           # its last 8 bytes cut
    bag = syn.write_bag(tmp_path / 'truncated', original.typestore, _topics(),
                        _messages(original, packed))
    with pytest.raises(BagReadError) as caught:
        load_run(bag)
    _assert_names_the_message(caught.value, len(packed[STEPS // 2]))

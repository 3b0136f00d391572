"""
Every layout follows the definitions it is built from: a field added to or removed from a copy.

The copies are of the package's own ``.msg`` files (``src/msbs_interfaces/msg``), edited as a
developer would: a line ``float64 coil_temperature_front`` between two fields in the middle of
ControllerStatus and of PlantTruth, or a field line removed. Nothing else changes. The
independent expectation is rosbags' serializer with the edited definitions.
"""

from pathlib import Path
import sys

from msbs_ros_common.wire import (DefinitionError, find_msg_dir, installed, LayoutMismatch,
                                  MessageSet, project_typestore, WireFormatError)
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_wire_columns import assert_same_columns, expected_columns  # noqa: E402
from wire_values import (  # noqa: E402
    edited_definitions, field_lines, plain, samples, to_rosbags, TOPIC)

MSG_DIR = Path(__file__).resolve().parents[2] / 'msbs_interfaces' / 'msg'
#: The two messages edited, and the line inserted in each.
EDITED = ('ControllerStatus', 'PlantTruth')
NEW_FIELD = 'coil_temperature_front'
NEW_LINE = f'float64 {NEW_FIELD}'


def _middle(name):
    return len(field_lines((MSG_DIR / f'{name}.msg').read_text(encoding='utf-8'))) // 2


@pytest.fixture(scope='module')
def original():
    """Return the MessageSet of the package's definitions."""
    return MessageSet(MSG_DIR)


@pytest.fixture(scope='module')
def inserted(tmp_path_factory):
    """Return the MessageSet of the definitions with :data:`NEW_LINE` in the edited ones."""
    target = tmp_path_factory.mktemp('inserted') / 'msg'
    changed = edited_definitions(MSG_DIR, target, {n: (_middle(n), NEW_LINE) for n in EDITED})
    assert changed == {name: NEW_FIELD for name in EDITED}
    return MessageSet(target)


@pytest.fixture(scope='module')
def removed(tmp_path_factory):
    """Return the MessageSet and the removed fields of the definitions without a middle field."""
    target = tmp_path_factory.mktemp('removed') / 'msg'
    changed = edited_definitions(MSG_DIR, target, {n: (_middle(n), None) for n in EDITED})
    return MessageSet(target), changed


def _typename(name):
    return f'msbs_interfaces/msg/{name}'


def _rosbags_bytes(messages, typename, record):
    return bytes(messages.typestore.serialize_cdr(
        to_rosbags(messages.typestore, typename, record), typename))


def test_the_package_definitions_are_the_installed_ones(original):
    assert original.project_types() == installed().project_types()
    for typename in original.project_types():
        assert original.layout(typename).definition == installed().layout(typename).definition


@pytest.mark.parametrize('name', EDITED)
def test_a_field_inserted_in_the_middle_is_in_the_record_at_its_place(original, inserted, name):
    fields = original.layout(_typename(name)).fields
    new = inserted.layout(_typename(name)).fields
    at = new.index(NEW_FIELD)
    assert new[:at] + new[at + 1:] == fields
    assert 0 < at < len(fields)                           # between two existing fields
    assert inserted.typestore.fielddefs[_typename(name)][1][at][1][1] == ('float64', 0)


@pytest.mark.parametrize('name', EDITED)
def test_a_message_with_an_inserted_field_round_trips_through_pack_unpack_and_columns(
        inserted, name):
    typename = _typename(name)
    layout = inserted.layout(typename)
    records = samples(inserted, typename, 80)
    assert len({getattr(r, NEW_FIELD) for r in records}) == len(records)
    raws = [layout.pack(record) for record in records]
    assert raws == [_rosbags_bytes(inserted, typename, record) for record in records]
    assert [layout.unpack(raw) for raw in raws] == records
    assert [plain(inserted.typestore.deserialize_cdr(raw, typename)) for raw in raws] == \
        [plain(record) for record in records]
    lengths = np.array([len(raw) for raw in raws])
    offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    columns = layout.columns(b''.join(raws), offsets, lengths)
    assert_same_columns(columns, *expected_columns(inserted, typename, records))
    np.testing.assert_array_equal(columns[NEW_FIELD], [getattr(r, NEW_FIELD) for r in records])


@pytest.mark.parametrize('name', EDITED)
def test_a_packer_from_a_source_without_the_inserted_field_names_it(original, inserted, name):
    typename = _typename(name)
    with pytest.raises(LayoutMismatch, match=NEW_FIELD):
        inserted.layout(typename).packer(original.record(typename))
    # with a second source that has it, the original record packs the new message
    extra = inserted.record(typename)
    pack = inserted.layout(typename).packer(original.record(typename), extra)
    for record in samples(inserted, typename, 10):
        source = original.record(typename)(*(getattr(record, f) for f in original.record(
            typename)._fields))
        assert pack(source, record) == inserted.layout(typename).pack(record)


@pytest.mark.parametrize('name', EDITED)
def test_a_removed_field_leaves_the_source_field_unused(original, removed, name):
    messages, changed = removed
    typename = _typename(name)
    gone = changed[name]
    layout = messages.layout(typename)
    assert gone in original.layout(typename).fields and gone not in layout.fields
    pack = layout.packer(original.record(typename))       # extra source fields are ignored
    for record in samples(original, typename, 40):
        data = pack(record)
        kept = layout.record(*(getattr(record, f) for f in layout.fields))
        assert data == _rosbags_bytes(messages, typename, kept)
        assert layout.unpack(data) == kept


@pytest.mark.parametrize('name', EDITED)
def test_bytes_laid_out_with_an_inserted_field_are_a_wire_format_error(original, inserted,
                                                                       name):
    typename = _typename(name)
    layout = original.layout(typename)
    packed = [inserted.layout(typename).pack(record)
              for record in samples(inserted, typename, 40)]
    for data in packed:
        with pytest.raises(WireFormatError) as caught:
            layout.unpack(data, topic=TOPIC)
        error = caught.value
        assert (error.msgtype, error.topic) == (typename, TOPIC)
        assert 0 <= error.offset <= len(data)
        assert typename in str(error) and TOPIC in str(error) \
            and f'at byte {error.offset}' in str(error)
    # among messages of the right layout, in one buffer: the columns refuse them too
    good = [original.layout(typename).pack(r) for r in samples(original, typename, 5)]
    for data in packed[:5]:
        raws = good + [data] + good
        lengths = np.array([len(raw) for raw in raws])
        offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
        with pytest.raises(WireFormatError) as caught:
            layout.columns(b''.join(raws), offsets, lengths, topic=TOPIC)
        error = caught.value
        assert (error.msgtype, error.topic) == (typename, TOPIC)
        assert f'at byte {error.offset}' in str(error) and f'byte {offsets[5]}' in str(error)


# ---------------------------------------------------------------------------- definitions

def test_a_directory_without_definitions_is_a_definition_error(tmp_path):
    with pytest.raises(DefinitionError, match='no message definitions'):
        MessageSet(tmp_path)
    with pytest.raises(DefinitionError):
        find_msg_dir(tmp_path / 'missing')


def test_a_definition_that_does_not_parse_is_a_definition_error_naming_the_file(tmp_path):
    (tmp_path / 'Good.msg').write_text('float64 value\n', encoding='utf-8')
    (tmp_path / 'Broken.msg').write_text('float64[ value\n', encoding='utf-8')
    with pytest.raises(DefinitionError, match='Broken.msg'):
        project_typestore(tmp_path)


def test_an_installed_package_reads_the_definitions_its_ament_index_lists(tmp_path):
    # an install tree: share/msbs_interfaces/msg with a file its index does not list
    share = tmp_path / 'share'
    msg_dir = share / 'msbs_interfaces' / 'msg'
    msg_dir.mkdir(parents=True)
    for name in ('Listed', 'LeftBehind'):
        (msg_dir / f'{name}.msg').write_text('uint32 value\n', encoding='utf-8')
    index = share / 'ament_index' / 'resource_index' / 'rosidl_interfaces'
    index.mkdir(parents=True)
    (index / 'msbs_interfaces').write_text('msg/Listed.idl\nmsg/Listed.msg\n', encoding='utf-8')
    assert MessageSet(msg_dir).project_types() == ['msbs_interfaces/msg/Listed']
    assert MessageSet(MSG_DIR).project_types() == sorted(
        f'msbs_interfaces/msg/{path.stem}' for path in MSG_DIR.glob('*.msg'))


def test_the_installed_definitions_are_found_through_the_ament_index():
    path = find_msg_dir()
    assert path.name == 'msg' and path.parent.name == 'msbs_interfaces'
    assert installed() is installed()                      # read once per process

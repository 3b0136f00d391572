"""load_run gives the same Run through the MCAP scan, rosbags' reader and per-message decoding."""

import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parents[1] / 'msbs_ros_common' / 'test')]
import synthetic_bag as syn  # noqa: E402
from wire_values import samples, TYPES  # noqa: E402

from msbs_analysis import run as run_module  # noqa: E402
from msbs_analysis.mcap_scan import McapScanError, scan_mcap  # noqa: E402
from msbs_ros_common.wire import MessageLayout, MessageSet, UnsupportedLayout  # noqa: E402


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return syn.write_synthetic_bag(tmp_path_factory.mktemp('paths') / 'synthetic')


def _no_scan(path, wanted):
    raise McapScanError('disabled by the test')


def _no_columns(*args, **kwargs):
    raise UnsupportedLayout('disabled by the test')


def _assert_same_series(sa, sb, attr):
    np.testing.assert_array_equal(sa.t, sb.t)
    assert sorted(sa.fields) == sorted(sb.fields), attr
    for name in sa.fields:
        x, y = sa[name], sb[name]
        assert x.dtype == y.dtype and x.shape == y.shape, (attr, name)
        if x.dtype == object:
            assert [list(v) if isinstance(v, (list, np.ndarray)) else v for v in x] == \
                [list(v) if isinstance(v, (list, np.ndarray)) else v for v in y], (attr, name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=f'{attr}.{name}')


def _assert_same_run(a, b):
    assert a.counts == b.counts
    assert a.switches == b.switches
    assert a.parameter_changes == b.parameter_changes
    np.testing.assert_array_equal(a.clock, b.clock)
    for attr in run_module.TOPIC_SUFFIXES:
        sa, sb = getattr(a, attr), getattr(b, attr)
        assert (sa is None) == (sb is None), attr
        if sa is not None:
            _assert_same_series(sa, sb, attr)


def test_scan_reader_and_per_message_paths_agree(bag, monkeypatch):
    scanned = run_module.load_run(bag)
    with monkeypatch.context() as patch:
        patch.setattr(run_module, '_scanned', _no_scan)       # rosbags reads and deserializes
        through_rosbags = run_module.load_run(bag)
    with monkeypatch.context() as patch:
        patch.setattr(MessageLayout, 'columns', _no_columns)  # scanned, deserialized one by one
        per_message = run_module.load_run(bag)
    _assert_same_run(scanned, through_rosbags)
    _assert_same_run(scanned, per_message)
    assert scanned.metadata == through_rosbags.metadata
    assert len(scanned.status) > 0 and len(scanned.clock) > 0


@pytest.mark.parametrize('typename', [t for t in TYPES if t.startswith('msbs_interfaces/')])
@pytest.mark.parametrize('little_endian', [True, False])
def test_columns_and_rosbags_decoding_give_the_same_series_of_every_message(
        typename, little_endian):
    messages = MessageSet(syn.MSG_DIR)
    store = messages.typestore
    layout = messages.layout(typename)
    raws = [layout.pack(record) for record in samples(messages, typename, 300)]
    if not little_endian:
        raws = [bytes(store.serialize_cdr(store.deserialize_cdr(raw, typename), typename,
                                          little_endian=False)) for raw in raws]
    lengths = np.array([len(raw) for raw in raws])
    offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    topic = run_module._Messages('/t', typename, b''.join(raws), offsets, lengths,
                                 np.arange(len(raws)))
    columns = run_module._series_of(topic, messages)
    per_message = run_module._series([store.deserialize_cdr(raw, typename) for raw in raws])
    _assert_same_series(columns, per_message, typename)


def test_scan_finds_every_message_of_every_channel(bag):
    scan = scan_mcap(next(Path(bag).glob('*.mcap')))
    counts = {ch.topic: ch.offsets.size for ch in scan.channels.values()}
    run = run_module.load_run(bag)
    assert counts == {topic: n for topic, n in run.counts.items()}
    for ch in scan.channels.values():
        assert np.all(np.diff(ch.offsets) > 0)
        assert np.all(ch.lengths >= 4)


def test_a_truncated_file_cannot_be_scanned(tmp_path, bag):
    data = next(Path(bag).glob('*.mcap')).read_bytes()
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(data[:len(data) // 2])
    with pytest.raises(McapScanError):
        scan_mcap(broken)

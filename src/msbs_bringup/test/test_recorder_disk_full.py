"""
A full disk while recording: the recording ends, the bag up to then is readable.

The full file systems are size-limited tmpfs mounts (``mount -t tmpfs -o size=...``, as root);
a test skips, saying why, where the mount is refused. The ROS-free tests drive
:class:`msbs_bringup.bag_io.BagRecorder` alone: a disk that fills while messages are written,
one that fills before the close, a bag without a reserve, a disk without room for the reserve,
and the reserve's growth. The ``graph`` tests start the installed recorder_node (and the
composed graph) with the bag on a small file system: the recorder's one error or fatal line,
its exit status, the bag, and the graph stepping on without it.
"""

import errno
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader
from mcap.exceptions import EndOfFile
import pytest
from rosbags.highlevel import AnyReader
import yaml

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE)]

from msbs_bringup import bag_io  # noqa: E402
from msbs_bringup.bag_io import (  # noqa: E402
    BagRecorder,
    BagWriteError,
    RESERVE_BYTES,
    RESERVE_NAME,
    RESERVE_PER_CHUNK,
    TOPICS,
)
from msbs_ros_common.wire import MessageSet  # noqa: E402

MSG_DIR = HERE.parent.parent / 'msbs_interfaces' / 'msg'
#: ROS domain of the graph test.
DOMAIN_ID = 91
#: Step of the synthetic recordings [ns] (2 kHz, the graph's default control period).
STEP_NS = 500_000
#: Reorder window of the synthetic recordings [ns]: 20 steps.
WINDOW_NS = 20 * STEP_NS
CLOCK = '/clock'
SENSOR = '/msbs/sensor/measurement'
#: The graph's per-step topics (every one is in a record tap).
STEP_TOPICS = ('/clock', '/msbs/plant/truth', '/msbs/plant/measurement',
               '/msbs/sensor/measurement', '/msbs/controller/command',
               '/msbs/controller/status')


@pytest.fixture
def small_fs(tmp_path):
    """Return ``mount(size) -> directory``: a tmpfs of that size, unmounted afterwards."""
    mounted = []

    def mount(size):
        where = tmp_path / f'fs{len(mounted)}'
        where.mkdir()
        try:
            result = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs',
                                     str(where)], capture_output=True, text=True, timeout=30.0)
        except FileNotFoundError:
            pytest.skip('no mount command: a size-limited file system cannot be made')
        if result.returncode:
            pytest.skip(f'mounting a size-limited tmpfs was refused (root or CAP_SYS_ADMIN '
                        f'needed): {result.stderr.strip()}')
        mounted.append(where)
        return where

    try:
        yield mount
    finally:
        for where in reversed(mounted):
            if subprocess.run(['umount', str(where)], capture_output=True).returncode:
                subprocess.run(['umount', '-l', str(where)], capture_output=True)


@pytest.fixture(scope='module')
def messages():
    return MessageSet(str(MSG_DIR))


def _topics():
    return {'/' + spec.name.lstrip('/'): spec for spec in TOPICS}


def _offered_qos():
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    zero = QosTime(0, 0)
    qos = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, zero,
              zero, QosLiveliness.AUTOMATIC, zero, False)
    return {'graph': qos, 'parameter_events': qos}


def _step(messages, step):
    """Return the (topic, stamp, bytes) of /clock and the sensor measurement of one step."""
    ns = step * STEP_NS
    time_of = messages.record('builtin_interfaces/msg/Time')
    stamp = time_of(ns // 1_000_000_000, ns % 1_000_000_000)
    clock = messages.layout('rosgraph_msgs/msg/Clock')
    measurement = messages.layout('msbs_interfaces/msg/Measurement')
    header = messages.record('std_msgs/msg/Header')(stamp, '')
    return [(CLOCK, ns, clock.pack(clock.record(stamp))),
            (SENSOR, ns, measurement.pack(measurement.record(
                header, step, 1e-3, -1e-3, 1.0, 1.1, True, True, True, True)))]


def _recorder(path, **kwargs):
    return BagRecorder(path, MessageSet(str(MSG_DIR)).typestore, _topics(),
                       reorder_window_ns=WINDOW_NS, offered_qos=_offered_qos(), **kwargs)


def _fill(directory):
    """Take every free byte of the file system of ``directory`` with a file."""
    fd = os.open(directory / 'filler', os.O_WRONLY | os.O_CREAT, 0o644)
    block = b'\xa5' * 65536
    try:
        for size in (65536, 1):
            while True:
                try:
                    os.write(fd, block[:size])
                except OSError as error:
                    assert error.errno == errno.ENOSPC, error
                    break
    finally:
        os.close(fd)


def _read_bag(path):
    """Return {topic: [stamp]} of a bag opened with rosbags, its counts and custom data."""
    stamps = {}
    with AnyReader([path]) as reader:
        last = -1
        for connection, stamp, _ in reader.messages():
            assert stamp >= last, (connection.topic, stamp, last)
            last = stamp
            stamps.setdefault(connection.topic, []).append(stamp)
        counts = {c.topic: c.msgcount for c in reader.connections}
    metadata = yaml.safe_load((path / 'metadata.yaml').read_text())
    return stamps, counts, metadata['rosbag2_bagfile_information']['custom_data']


def _stream_stamps(mcap_file, *, complete=True):
    """
    Return {channel id: [log time]} of every message, read record by record from the start.

    ``complete``: the file ends with its footer; else it ends after its last complete record
    (no summary, no footer).
    """
    stamps = {}
    with open(mcap_file, 'rb') as stream:
        records = StreamReader(stream).records
        if complete:
            messages = [r for r in records if isinstance(r, Message)]
        else:
            messages = []
            with pytest.raises(EndOfFile):
                for record in records:
                    if isinstance(record, Message):
                        messages.append(record)
    for message in messages:
        stamps.setdefault(message.channel_id, []).append(message.log_time)
    return stamps


def _steps(stamps, topic):
    return [stamp // STEP_NS for stamp in stamps.get(topic, [])]


@pytest.mark.parametrize('sync_interval_ns', [100_000_000, 0], ids=['synced', 'chunks_of_1MiB'])
def test_a_disk_that_fills_while_recording_ends_the_bag_readable_up_to_the_failure(
        small_fs, messages, sync_interval_ns):
    # synced: the failing write is a chunk the recorder closes every 0.1 s; chunks_of_1MiB: one
    # that rosbags' writer closes itself at 1 MiB, within a step's messages
    fs = small_fs('6m')
    bag = _recorder(fs / 'bag', sync_interval_ns=sync_interval_ns)
    assert (fs / 'bag' / RESERVE_NAME).stat().st_size == RESERVE_BYTES
    step = 0
    with pytest.raises(BagWriteError) as raised:
        while step < 10**6:
            bag.add_many(_step(messages, step))
            step += 1
    failure = raised.value
    assert failure is bag.failure
    assert failure.cause.errno == errno.ENOSPC
    assert failure.stage == 'messages'
    # nothing more is stored, nor raised
    bag.add_many(_step(messages, step + 1))
    bag.close()
    report = bag.failure_report()
    assert str(fs / 'bag') in report and 'No space left on device (ENOSPC)' in report
    assert 'closed and readable' in report
    assert sorted(p.name for p in (fs / 'bag').iterdir()) == ['bag.mcap', 'metadata.yaml']

    stamps, counts, custom = _read_bag(fs / 'bag')
    # the file itself is sound from its first record to its footer
    assert list(_stream_stamps(fs / 'bag' / 'bag.mcap').values()) == \
        [stamps[CLOCK], stamps[SENSOR]]
    clock, sensor = _steps(stamps, CLOCK), _steps(stamps, SENSOR)
    # every step from 0 on, both topics alike, up to the steps the reorder window still held
    assert clock == list(range(len(clock)))
    assert sensor == clock[:len(sensor)] and len(clock) - len(sensor) in (0, 1)
    window_steps = WINDOW_NS // STEP_NS
    assert step - window_steps - 1 <= len(clock) <= step - window_steps + 1, (step, len(clock))
    assert (counts[CLOCK], counts[SENSOR]) == (len(clock), len(sensor))
    offered = 2 * (step + 2)                # the failing step and the one after included
    assert bag.lost_messages == offered - len(clock) - len(sensor)
    assert int(custom['messages_not_written']) == bag.lost_messages
    assert 'No space left on device' in custom['write_error']


def test_a_disk_that_fills_before_the_close_gets_every_message_into_the_closed_bag(
        small_fs, messages):
    fs = small_fs('6m')
    bag = _recorder(fs / 'bag')
    steps = 3000
    for step in range(steps):
        bag.add_many(_step(messages, step))
    _fill(fs)                               # another writer takes the rest of the disk
    with pytest.raises(BagWriteError) as raised:
        bag.close()
    assert raised.value.cause.errno == errno.ENOSPC and raised.value.stage == 'close'
    assert 'closed and readable' in bag.failure_report()
    stamps, _, _ = _read_bag(fs / 'bag')
    assert _steps(stamps, CLOCK) == _steps(stamps, SENSOR) == list(range(steps))
    assert list(_stream_stamps(fs / 'bag' / 'bag.mcap').values()) == \
        [stamps[CLOCK], stamps[SENSOR]]
    assert bag.lost_messages == 0
    assert not (fs / 'bag' / RESERVE_NAME).exists()


def test_without_a_reserve_every_complete_chunk_is_left_to_an_mcap_stream_reader(
        small_fs, messages):
    fs = small_fs('4m')
    bag = _recorder(fs / 'bag', reserve_bytes=0)
    step = 0
    for step in range(1000):                # 0.5 s: 5 chunks synced to disk
        bag.add_many(_step(messages, step))
    _fill(fs)
    with pytest.raises(BagWriteError):
        for step in range(1000, 10**6):
            bag.add_many(_step(messages, step))
    bag.close()
    report = bag.failure_report()
    assert 'could not be closed' in report and 'MCAP stream reader' in report, report
    assert not (fs / 'bag' / 'metadata.yaml').exists()
    clock, sensor = ([stamp // STEP_NS for stamp in stamps] for stamps in _stream_stamps(
        fs / 'bag' / 'bag.mcap', complete=False).values())
    assert clock == list(range(len(clock)))
    assert sensor == clock[:len(sensor)]
    assert len(clock) >= 800                    # the four chunks synced before the fill
    assert f'holds {len(clock) + len(sensor)} messages' in report, report
    assert len(clock) + len(sensor) + bag.lost_messages == 2 * (step + 1)


def test_a_disk_without_room_for_the_reserve_refuses_to_open_the_bag_and_leaves_nothing(
        small_fs):
    fs = small_fs('2m')
    with pytest.raises(BagWriteError) as raised:
        _recorder(fs / 'bag')
    assert raised.value.cause.errno == errno.ENOSPC and raised.value.stage == 'open'
    assert str(fs / 'bag') in str(raised.value)
    assert not (fs / 'bag').exists()


def test_the_reserve_grows_with_the_summary_entries_of_the_chunks(
        tmp_path, messages, monkeypatch):
    step_bytes = 8192
    monkeypatch.setattr(bag_io, 'RESERVE_STEP', step_bytes)
    base = 65536
    bag = _recorder(tmp_path / 'bag', reserve_bytes=base, sync_interval_ns=STEP_NS)
    for step in range(400):                 # a chunk per step
        bag.add_many(_step(messages, step))
    with open(tmp_path / 'bag' / 'bag.mcap', 'rb') as stream:
        chunks = 0
        with pytest.raises(EndOfFile):
            for record in StreamReader(stream, emit_chunks=True).records:
                chunks += isinstance(record, Chunk)
    size = (tmp_path / 'bag' / RESERVE_NAME).stat().st_size
    assert chunks > 2 * step_bytes // RESERVE_PER_CHUNK          # it has grown twice or more
    summary = RESERVE_PER_CHUNK * chunks
    assert base + summary - step_bytes <= size < base + summary, (size, chunks)
    bag.close()
    assert not (tmp_path / 'bag' / RESERVE_NAME).exists()


@pytest.mark.graph
def test_a_recorder_on_a_full_disk_logs_one_error_exits_and_the_graph_steps_on(
        small_fs, tmp_path):
    from msbs_analysis.run import load_run
    from msbs_bringup.processes import start_graph, start_node
    from msbs_bringup.run_scenarios import ScenarioRunner
    from ros_env import install_base, sourced_env
    base = install_base()
    env = sourced_env(base)
    fs = small_fs('5m')                     # the reserve and about 2 MiB of messages
    bag = fs / 'bag'
    processes = []
    runner = None
    try:
        recorder = start_node('msbs_bringup', 'recorder_node', base=base, env=env,
                              log_dir=tmp_path, domain_id=DOMAIN_ID,
                              ros_args=['-p', f'output_dir:={bag}', '-p', 'scenario:=disk_full'])
        processes.append(recorder)
        reader = {'wait_for_reader': '/recorder_node'}
        graph = start_graph({'plant_node': {'max_steps': 0, **reader}, 'sensor_node': reader,
                             'controller_node': {**reader, 'use_sim_time': True}},
                            base=base, env=env, log_dir=tmp_path, domain_id=DOMAIN_ID)
        processes.append(graph)
        runner = ScenarioRunner(DOMAIN_ID, from_tap=False)
        started = time.monotonic()
        try:
            recorder.popen.wait(timeout=90.0)
        except subprocess.TimeoutExpired:
            pytest.fail(f'the recorder did not stop on the full disk:\n{recorder.log()[-3000:]}')
        stopped_after = time.monotonic() - started
        log = recorder.log()
        assert recorder.popen.returncode == 1, log[-3000:]
        errors = [line for line in log.splitlines()
                  if '[ERROR]' in line or '[FATAL]' in line or '[WARN]' in line]
        assert len(errors) == 1 and '[ERROR]' in errors[0], log[-3000:]
        assert str(bag) in errors[0] and 'No space left on device' in errors[0], errors
        assert 'Traceback' not in log and 'Error occurred' not in log, log[-3000:]

        stamps, counts, custom = _read_bag(bag)
        assert 'No space left on device' in custom['write_error']
        clock = stamps['/clock']
        period = clock[1] - clock[0]
        assert clock == [clock[0] + k * period for k in range(len(clock))]
        for topic in STEP_TOPICS:
            # from the first step on, without a gap, up to a step near the last /clock
            kept = stamps[topic]
            assert kept == clock[:len(kept)], topic
            assert len(kept) >= len(clock) - 200, (topic, len(kept), len(clock))
            assert counts[topic] == len(kept), topic
        assert len(clock) > 500, len(clock)
        assert sorted(map(len, _stream_stamps(bag / 'bag.mcap').values())) == \
            sorted(map(len, stamps.values()))
        assert load_run(bag).counts['/clock'] == len(clock)

        # the graph steps on without the recorder: past the end of the bag, and on from a
        # /clock seen after the recorder exited, a second later
        assert graph.alive(), graph.log()[-3000:]
        runner.wait_clock(clock[-1] + 100 * period, timeout=20.0, processes=[graph])
        after_exit = runner.clock_ns
        time.sleep(1.0)
        assert graph.alive(), graph.log()[-3000:]
        runner.wait_clock(after_exit + 100 * period, timeout=20.0, processes=[graph])
        print(f'recorder stopped {stopped_after:.1f} s after start, {len(clock)} steps in the '
              f'bag; error: {errors[0]}')
    finally:
        if runner is not None:
            runner.close()
        for process in reversed(processes):
            process.stop(timeout=15.0, sig=signal.SIGINT)


@pytest.mark.graph
def test_a_recorder_whose_disk_has_no_room_for_the_reserve_stops_at_start_with_one_line(
        small_fs, tmp_path):
    from msbs_bringup.processes import start_node
    from ros_env import install_base, sourced_env
    base = install_base()
    fs = small_fs('2m')
    recorder = start_node('msbs_bringup', 'recorder_node', base=base, env=sourced_env(base),
                          log_dir=tmp_path, domain_id=DOMAIN_ID,
                          ros_args=['-p', f'output_dir:={fs / "bag"}'])
    try:
        recorder.popen.wait(timeout=60.0)
    finally:
        recorder.stop(timeout=15.0, sig=signal.SIGINT)
    log = recorder.log()
    assert recorder.popen.returncode == 1, log
    problems = [line for line in log.splitlines()
                if '[ERROR]' in line or '[FATAL]' in line or '[WARN]' in line]
    assert len(problems) == 1 and '[FATAL]' in problems[0], log
    assert str(fs / 'bag') in problems[0] and 'No space left on device' in problems[0], log
    assert 'Traceback' not in log, log
    assert not (fs / 'bag').exists()

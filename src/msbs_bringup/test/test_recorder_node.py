"""
The installed recorder_node records every tapped message losslessly and closes the bag on signals.

The messages reach it as the loop nodes send them, in RecordBatch messages on the record taps
(``scripted_publisher.py``); the bag holds each under its own topic.
"""

import json
from pathlib import Path
import signal
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from msbs_bringup.processes import start_command, start_node  # noqa: E402
from msbs_ros_common.wire import project_typestore  # noqa: E402
from ros_env import install_base, sourced_env  # noqa: E402

N_STEPS = 120
GRAPH_TOPICS = ['/clock', '/msbs/plant/truth', '/msbs/plant/measurement',
                '/msbs/sensor/measurement', '/msbs/controller/command',
                '/msbs/controller/status']
MSG_DIR = HERE.parent.parent / 'msbs_interfaces' / 'msg'


def _record(tmp_path, stop_signal, *, extra=()):
    base = install_base()
    env = sourced_env(base)
    params = tmp_path / 'run_params.yaml'
    params.write_text('plant:\n  ros__parameters:\n    seed: 7\n')
    bag = tmp_path / 'bag'
    recorder = start_node(
        'msbs_bringup', 'recorder_node', base=base, env=env, log_dir=tmp_path,
        ros_args=['-p', 'scenario:=recorder_test', '-p', 'seed:=7',
                  '-p', f'params_file:={params}', '-p', f'output_dir:={bag}',
                  '-p', 'git_commit:=abc123', *extra])
    publisher = start_command([sys.executable, HERE / 'scripted_publisher.py', str(N_STEPS)],
                              name='scripted_publisher', env=env, log_dir=tmp_path)
    try:
        publisher.popen.wait(timeout=60.0)
    finally:
        publisher.stop(sig=signal.SIGKILL)
    if stop_signal is None:
        try:
            recorder.popen.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            recorder.stop(sig=signal.SIGKILL)
    else:
        recorder.stop(timeout=20.0, sig=stop_signal)
    assert publisher.popen.returncode == 0, publisher.log()
    return bag, recorder.log(), recorder.popen.returncode


def _check_bag(bag, rec_out, *, events_at_least=N_STEPS):
    store = project_typestore(str(MSG_DIR))
    with Reader(bag) as reader:
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        for name in GRAPH_TOPICS:
            assert counts[name] == N_STEPS, (name, counts, rec_out)
        # each message under its own topic: no tap topic in the bag
        assert set(counts) == {*GRAPH_TOPICS, '/parameter_events'}, counts
        events = 0
        last = -1
        for conn, stamp, data in reader.messages():
            msg = store.deserialize_cdr(data, conn.msgtype)
            assert stamp >= last
            last = stamp
            if conn.topic == '/parameter_events' and msg.node == '/scripted_publisher_events':
                events += 1
        assert events_at_least <= events <= N_STEPS
        custom = reader.storage.metadata.custom
    assert custom['scenario'] == 'recorder_test'
    assert custom['seed'] == '7'
    assert custom['git_commit'] == 'abc123'
    assert custom['params_copy'] == 'params.yaml'
    assert (bag / 'params.yaml').read_text() == 'plant:\n  ros__parameters:\n    seed: 7\n'
    timeline = json.loads(custom['strategy_timeline'])
    assert [(e['strategy'], e['step']) for e in timeline] == [
        ('pid', 0), ('geometric', N_STEPS // 2)]
    assert timeline[1]['previous_strategy'] == 'pid'

    mcap_files = list(bag.glob('*.mcap'))
    assert len(mcap_files) == 1
    mcap_counts = {}
    with mcap_files[0].open('rb') as stream:
        mcap_reader = make_reader(stream)
        for schema, channel, message in mcap_reader.iter_messages():
            assert schema.encoding == 'ros2msg'
            assert channel.message_encoding == 'cdr'
            store.deserialize_cdr(message.data, schema.name)
            mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
        metadata = {m.name: m.metadata for m in mcap_reader.iter_metadata()}
    assert mcap_counts == counts
    assert 'rosbag2' in metadata
    for name in GRAPH_TOPICS:
        assert f'recorder: {name}: {N_STEPS} messages' in rec_out


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM],
                         ids=['sigint', 'sigterm'])
def test_recorder_writes_every_message_and_closes_the_bag_on_signal(tmp_path, stop_signal):
    bag, rec_out, _ = _record(tmp_path, stop_signal)
    _check_bag(bag, rec_out)


def test_recorder_stops_by_itself_after_the_configured_steps(tmp_path):
    bag, rec_out, returncode = _record(
        tmp_path, None, extra=('-p', f'stop_after_steps:={N_STEPS}'))
    assert returncode == 0, rec_out
    # the parameter event of the last step may come after the recorder stopped
    _check_bag(bag, rec_out, events_at_least=N_STEPS - 1)

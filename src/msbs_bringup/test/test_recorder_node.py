"""The installed recorder_node records every topic losslessly and closes the bag on signals."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from msbs_bringup.bag_io import project_typestore  # noqa: E402
from ros_env import install_base, sourced_env  # noqa: E402

N_STEPS = 120
GRAPH_TOPICS = ['/clock', '/msbs/plant/truth', '/msbs/plant/measurement',
                '/msbs/sensor/measurement', '/msbs/controller/command',
                '/msbs/controller/status']
MSG_DIR = HERE.parent.parent / 'msbs_interfaces' / 'msg'


def _stop(proc, sig, timeout=20.0):
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.communicate(timeout=5.0)


def _record(tmp_path, stop_signal, *, extra=()):
    base = install_base()
    env = sourced_env(base)
    exe = base / 'msbs_bringup' / 'lib' / 'msbs_bringup' / 'recorder_node'
    assert exe.is_file(), f'{exe} not installed (set MSBS_INSTALL_BASE)'
    params = tmp_path / 'run_params.yaml'
    params.write_text('plant:\n  ros__parameters:\n    seed: 7\n')
    bag = tmp_path / 'bag'
    recorder = subprocess.Popen(
        [str(exe), '--ros-args', '-p', 'scenario:=recorder_test', '-p', 'seed:=7',
         '-p', f'params_file:={params}', '-p', f'output_dir:={bag}',
         '-p', 'git_commit:=abc123', *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    publisher = subprocess.Popen(
        [sys.executable, str(HERE / 'scripted_publisher.py'), str(N_STEPS)], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        pub_out, _ = publisher.communicate(timeout=60.0)
    finally:
        if publisher.poll() is None:
            _stop(publisher, signal.SIGKILL)
    if stop_signal is None:
        try:
            rec_out, _ = recorder.communicate(timeout=20.0)
        except subprocess.TimeoutExpired:
            rec_out, _ = _stop(recorder, signal.SIGKILL)
    else:
        rec_out, _ = _stop(recorder, stop_signal)
    assert publisher.returncode == 0, pub_out
    return bag, rec_out, recorder.returncode


def _check_bag(bag, rec_out, *, events_at_least=N_STEPS):
    store = project_typestore(str(MSG_DIR))
    with Reader(bag) as reader:
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        for name in GRAPH_TOPICS:
            assert counts[name] == N_STEPS, (name, counts, rec_out)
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

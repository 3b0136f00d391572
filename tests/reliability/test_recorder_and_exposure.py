"""
Recorder signals (SIGINT, SIGTERM: complete bag; SIGKILL: what is recoverable) and exposure.

Exposure: every way the project starts ROS confines discovery to this host by default and takes
a configurable domain id (msbs_ros_common.environment, processes.ros_environment, scripts/env.sh,
every node main through run_node, every test/benchmark file that starts ROS).
"""

import ast
import os
from pathlib import Path
import signal
import subprocess
import time
import xml.etree.ElementTree as ElementTree

from mcap.stream_reader import StreamReader
from msbs_bringup.processes import ros_environment
from msbs_interfaces.msg import Measurement, PlantTruth, VoltageCommand
from msbs_ros_common.environment import (
    apply_ros_defaults, describe_ros_environment, fastdds_profile_path)
from msbs_ros_common.record_tap import DEFAULT_RECORD_BATCH_STEPS, RecordTap
import pytest
import rclpy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock

REPO = Path(__file__).resolve().parents[2]
STEPS = 1500
TOPICS = [(Clock, '/clock'), (PlantTruth, 'msbs/plant/truth'),
          (Measurement, 'msbs/plant/measurement'), (VoltageCommand, 'msbs/controller/command')]


def _publish_steps(probe, steps):
    """
    Send ``steps`` steps of :data:`TOPICS` to the recorder as a loop node does: on its tap.

    A node named as the plant in the probe's context appends each message to its record tap
    (``msbs/record/plant_node``, one of the recorder's default ``tap_topics``).
    """
    node = rclpy.create_node('plant_node', context=probe.context)
    tap = RecordTap(node, [name for _, name in TOPICS], steps=DEFAULT_RECORD_BATCH_STEPS)
    probe.wait_for_subscribers(tap.publisher)
    time.sleep(0.3)
    for k in range(steps):
        sec, nsec = divmod(k * 500_000, 10**9)
        for index, (msg_type, _) in enumerate(TOPICS):
            msg = msg_type()
            if msg_type is Clock:
                msg.clock.sec, msg.clock.nanosec = sec, nsec
            else:
                msg.step = k
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            tap.add(index, serialize_message(msg))
        tap.end_step()
        if k % 50 == 0:
            time.sleep(0.005)
    tap.flush()


@pytest.mark.graph
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_stopped_by_a_signal_writes_a_complete_readable_bag(graph, probe, tmp_path,
                                                                     sig):
    bag = tmp_path / 'bag'
    recorder = graph.start('recorder_node', {'output_dir': str(bag)})
    _publish_steps(probe, STEPS)
    time.sleep(1.5)
    recorder.send_signal(sig)
    recorder.popen.wait(timeout=60.0)
    assert recorder.popen.returncode == 0, recorder.log()
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        read = sum(1 for _ in reader.messages())
    for _, name in TOPICS:
        assert counts['/' + name.lstrip('/')] == STEPS, counts
    assert read == sum(counts.values())


@pytest.mark.graph
def test_recorder_killed_leaves_an_mcap_the_stream_reader_recovers(graph, probe, tmp_path):
    bag = tmp_path / 'bag'
    graph.start('recorder_node', {'output_dir': str(bag)})
    _publish_steps(probe, STEPS)
    time.sleep(1.5)
    graph.kill('recorder_node', signal.SIGKILL)
    files = list(bag.glob('*.mcap'))
    assert files and not (bag / 'metadata.yaml').exists()
    with pytest.raises(Exception):
        with Reader(bag) as reader:
            list(reader.messages())
    recovered = 0
    with open(files[0], 'rb') as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                recovered += type(record).__name__ == 'Message'
        except Exception:  # noqa: B902 - the truncated tail ends the stream
            pass
    total = STEPS * len(TOPICS)
    print(f'SIGKILL: {recovered} of {total} messages recoverable from {files[0].stat().st_size}'
          f' bytes')
    (tmp_path / 'recovered.txt').write_text(f'{recovered} {total}\n')
    # The recorder syncs a chunk every 0.1 s of simulated time (bag_io.BagRecorder): at most the
    # last 0.1 s + the 0.05 s reorder window (300 steps on each topic) is lost.
    assert total - 300 * len(TOPICS) <= recovered <= total


def test_environment_defaults_confine_discovery_and_keep_the_callers_domain():
    assert apply_ros_defaults({}) == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(fastdds_profile_path())}
    assert 'ROS_DOMAIN_ID' not in apply_ros_defaults({'MSBS_ROS_DOMAIN_ID': '7'})
    kept = apply_ros_defaults({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '3'})
    assert kept['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET' and kept['ROS_DOMAIN_ID'] == '3'
    assert apply_ros_defaults({'ROS_DOMAIN_ID': '3'}, domain_id=9)['ROS_DOMAIN_ID'] == '9'
    env = ros_environment(base={})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and 'ROS_DOMAIN_ID' not in env
    assert ros_environment(5, base={})['ROS_DOMAIN_ID'] == '5'


@pytest.mark.parametrize('given, expected', [
    ({}, 'ROS domain 0 (ROS_DOMAIN_ID unset), discovery LOCALHOST (this host only; export '
         'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to open it to the network)'),
    ({'ROS_DOMAIN_ID': '7', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
     'ROS domain 7 (ROS_DOMAIN_ID), discovery SUBNET (set by the environment)'),
])
def test_the_start_up_line_names_the_domain_and_the_discovery_range(given, expected):
    assert describe_ros_environment(given) == expected
    assert '\n' not in expected


def test_fastdds_profile_shortens_the_lease_and_the_heartbeat_and_yields_to_the_callers_profile():
    root = ElementTree.parse(fastdds_profile_path()).getroot()
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    participant = root.find('f:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    lease = participant.find('f:rtps/f:builtin/f:discovery_config/f:leaseDuration', ns)
    announce = participant.find('f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement', ns)
    # lease 5 s, announced every second: a process that joins waits for the running ones'
    # announcement (benchmarks/discovery_delay.py), and a missed one does not drop a peer
    assert (lease.findtext('f:sec', namespaces=ns), announce.findtext('f:sec', namespaces=ns)) \
        == ('5', '1')
    writer = root.find('f:data_writer', ns)
    assert writer.get('is_default_profile') == 'true'
    heartbeat = writer.find('f:times/f:heartbeatPeriod', ns)
    assert (heartbeat.findtext('f:sec', namespaces=ns),
            heartbeat.findtext('f:nanosec', namespaces=ns)) == ('0', '100000000')
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env = apply_ros_defaults({name: '/etc/site_profile.xml'})
        assert env[name] == '/etc/site_profile.xml'
        assert set(env) == {name, 'ROS_AUTOMATIC_DISCOVERY_RANGE'}


@pytest.mark.parametrize('given, expected', [
    ({}, ('LOCALHOST', '<unset>')),
    ({'MSBS_ROS_DOMAIN_ID': '17'}, ('LOCALHOST', '<unset>')),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '5'}, ('SUBNET', '5')),
])
def test_env_sh_in_a_clean_shell_sets_localhost_and_leaves_the_domain_to_the_caller(
        given, expected):
    command = ('source scripts/env.sh && '
               'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE ${ROS_DOMAIN_ID-<unset>}"')
    out = subprocess.run(['env', '-i', f'HOME={os.environ.get("HOME", "/tmp")}',
                          *[f'{k}={v}' for k, v in given.items()], 'bash', '--noprofile',
                          '--norc', '-c', command], cwd=REPO, capture_output=True, text=True,
                         timeout=60.0, check=True)
    assert tuple(out.stdout.split()[-2:]) == expected


def test_env_sh_sourced_twice_after_a_ros_setup_keeps_that_install_and_repeats_nothing(
        tmp_path):
    ros = tmp_path / 'ros'
    (ros / 'bin').mkdir(parents=True)
    setup = ros / 'setup.bash'
    setup.write_text(f'export AMENT_PREFIX_PATH={ros}\nexport CMAKE_PREFIX_PATH={ros}\n'
                     f'export PATH={ros}/bin:$PATH\n')
    show = 'echo "$AMENT_PREFIX_PATH|$CMAKE_PREFIX_PATH|$PATH|$PYTHONPATH"'
    command = (f'source {setup} && source scripts/env.sh && {show} && '
               f'source scripts/env.sh && {show}')
    out = subprocess.run(['env', '-i', f'HOME={os.environ.get("HOME", "/tmp")}',
                          'PATH=/usr/bin:/bin', 'bash', '--noprofile', '--norc', '-c', command],
                         cwd=REPO, capture_output=True, text=True, timeout=60.0, check=True)
    once, twice = out.stdout.splitlines()[-2:]
    assert once == twice
    ament, cmake, path, _ = once.split('|')
    venv = str(REPO / '.venv')
    for value in (ament, cmake):
        entries = [entry for entry in value.split(':') if entry]
        assert str(ros) in entries and venv in entries, value
        assert len(entries) == len(set(entries)), value
        assert entries.index(venv) < entries.index(str(ros)), value
    entries = path.split(':')
    assert entries.count(venv + '/bin') == 1 and f'{ros}/bin' in entries


def _node_mains():
    return sorted(p for p in REPO.glob('src/*/*/*_node.py') if p.parent.name != 'test')


def test_every_node_main_goes_through_run_node():
    mains = _node_mains()
    assert len(mains) >= 4
    for path in mains:
        tree = ast.parse(path.read_text())
        main = [f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == 'main']
        assert main, path
        calls = {n.func.id for n in ast.walk(main[0])
                 if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        assert 'run_node' in calls, f'{path}: main() does not use run_node'
        assert 'rclpy.init' not in path.read_text(), f'{path} calls rclpy.init itself'
    run_node = (REPO / 'src/msbs_ros_common/msbs_ros_common/node_main.py').read_text()
    assert run_node.index('apply_ros_defaults()') < run_node.index('rclpy.init(')
    assert 'signal_handler_options=SignalHandlerOptions.NO' in run_node


def test_every_node_console_script_takes_the_stop_signals_before_importing_the_node():
    for path in _node_mains():
        package, module = path.parent.name, path.stem
        setup = (path.parents[1] / 'setup.py').read_text()
        assert f"'{module} = {package}.entry:main'" in setup, path
        entry = (path.parent / 'entry.py').read_text()
        assert f"deferred_main('{package}.{module}')" in entry, path
        assert 'import rclpy' not in entry


def test_every_test_and_benchmark_that_starts_ros_sets_localhost_and_a_domain_id():
    starters = ('rclpy.init', 'start_node(', 'start_command(', 'subprocess.Popen',
                'create_node(')
    # start_node / start_command run their process in processes.ros_environment; the
    # ros_domain_id fixture (tests/conftest.py) confines discovery to the host
    confined = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'apply_ros_defaults', 'ros_environment',
                'start_node(', 'start_command(', 'sourced_env', 'next_domain_id',
                'ros_domain_id')
    domain = ('domain_id', 'ROS_DOMAIN_ID', 'TEST_DOMAIN_ID', 'apply_ros_defaults',
              'ros_environment', 'next_domain_id', 'sourced_env')
    files = [p for base in ('tests', 'benchmarks', 'src')
             for p in sorted((REPO / base).rglob('*.py'))
             if base != 'src' or '/test/' in str(p)]
    offenders = []
    for path in files:
        text = path.read_text()
        if not any(s in text for s in starters) or path.name.startswith('test_flake8'):
            continue
        if not (any(s in text for s in confined) and any(s in text for s in domain)):
            offenders.append(str(path.relative_to(REPO)))
    assert not offenders, f'start ROS without LOCALHOST / domain id: {offenders}'


def test_readme_says_how_to_open_the_graph_to_other_machines():
    readme = (REPO / 'README.md').read_text()
    section = readme[readme.index('## Network exposure'):]
    for needed in ('ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST', 'ROS_DOMAIN_ID',
                   'MSBS_ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET', '--domain-id'):
        assert needed in section

"""
A field added to PlantTruth.msg reaches the bag with only the message and the plant edited;
a field removed from ControllerStatus.msg needs the message edited alone.

In a copy of the source tree a user inserts ``float64 coil_temperature_front`` between two
existing fields of ``PlantTruth.msg``, gives the plant node's ``TruthStatus`` a field of that
name set from the sample, removes ``z_cm_estimate`` from ``ControllerStatus.msg``, runs
``make setup`` (``scripts/setup.sh``) and runs a short lockstep scenario through the graph and
the recorder, then ``msbs_analyse`` over the bag. The bag is
read with rosbags' ``AnyReader``, which deserializes with the definitions stored in the bag,
independently of the project's wire layer.
"""

import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
MSG = Path('src/msbs_interfaces/msg/PlantTruth.msg')
PLANT_NODE = Path('src/msbs_plant_node/msbs_plant_node/plant_node.py')
STATUS_MSG = Path('src/msbs_interfaces/msg/ControllerStatus.msg')
TRUTH = 'msbs_interfaces/msg/PlantTruth'
STATUS = 'msbs_interfaces/msg/ControllerStatus'
FIELD = 'coil_temperature_front'
#: The field removed from ControllerStatus (the controller still computes it).
REMOVED = 'z_cm_estimate'
#: The value the edited plant publishes: a function of the same sample's front current [K].
OFFSET = 293.15
DOMAIN_ID = 97
SCENARIO = 'e2e_coil_temperature'
SCENARIO_YAML = f"""\
defaults:
  seed: 1
  plant:
    mode: lockstep
    variant: nonlinear
scenarios:
  {SCENARIO}:
    title: "PlantTruth with a field added by the user"
    plant:
      initial_pitch_deg: 0.57
    segments:
      - {{strategy: pid, duration: 0.25}}
      - {{strategy: geometric, duration: 0.25}}
"""
#: Topics published once per step (``/clock`` once more, at the start).
PER_STEP_TOPICS = ('/msbs/plant/truth', '/msbs/plant/measurement', '/msbs/sensor/measurement',
                   '/msbs/controller/command', '/msbs/controller/status')
SETUP_TIMEOUT = 1200.0
SCENARIO_TIMEOUT = 300.0
ANALYSE_TIMEOUT = 300.0
#: Variables of a sourced workspace: the copy's subprocesses start without the repository's.
#: ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` goes with ``LD_LIBRARY_PATH``: the ROS wheels' start-up
#: hook (``ros_wheels_bootstrapper``) sets both, and sets the library path only without it.
WORKSPACE_VARIABLES = ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH',
                       'LD_LIBRARY_PATH', '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'MSBS_INSTALL_BASE',
                       'PYTHONPATH', 'VIRTUAL_ENV', 'ROS_DOMAIN_ID', 'MSBS_ROS_DOMAIN_ID')


def _source_files():
    listing = subprocess.run(
        ['git', '-C', str(REPO), 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
        check=True, capture_output=True).stdout.decode()
    return sorted({Path(name) for name in listing.split('\0')
                   if name and os.path.lexists(REPO / name)})


def _copy_tree(files, ws):
    for rel in files:
        target = ws / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, target, follow_symlinks=False)
    (ws / '.venv').symlink_to(REPO / '.venv', target_is_directory=True)


def _replace_once(path, anchor, replacement):
    text = path.read_text()
    assert text.count(anchor) == 1, f'{path}: expected one {anchor!r}'
    path.write_text(text.replace(anchor, replacement))


def _edit_as_a_user(ws):
    _replace_once(ws / MSG, 'float64 current_rear\n',
                  'float64 current_rear\n'
                  '# front coil temperature [K]\n'
                  f'float64 {FIELD}\n')
    _replace_once(ws / PLANT_NODE, '    late_ticks: int\n',
                  '    late_ticks: int\n'
                  '    #: Front coil temperature [K].\n'
                  f'    {FIELD}: float\n')
    _replace_once(ws / PLANT_NODE, '            command_latency=self._command_latency,\n',
                  '            command_latency=self._command_latency,\n'
                  f'            {FIELD}={OFFSET} + s.current_front,\n')
    _replace_once(ws / STATUS_MSG, f'float64 {REMOVED}\n', '')


def _files_differing(ws, files):
    copied = {p.relative_to(ws) for p in ws.rglob('*')
              if not p.is_dir() and not p.relative_to(ws).parts[0] == '.venv'}
    assert copied == set(files), 'the copy holds other files than the source tree'
    return {rel for rel in files if (ws / rel).read_bytes() != (REPO / rel).read_bytes()}


def _env():
    env = {k: v for k, v in os.environ.items() if k not in WORKSPACE_VARIABLES}
    env['PATH'] = os.pathsep.join(entry for entry in env.get('PATH', '/usr/bin:/bin').split(
        os.pathsep) if not entry.startswith(str(REPO)))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def _run(command, *, cwd, log, timeout):
    """Run ``command`` in a process group of its own; SIGINT (then SIGKILL) at the timeout."""
    with open(log, 'w') as out:
        proc = subprocess.Popen(command, cwd=cwd, env=_env(), stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            pytest.fail(f'{command} did not end within {timeout} s:\n{_tail(log)}')
    return proc.returncode, log.read_text(errors='replace')


def _tail(log, lines=60):
    return '\n'.join(Path(log).read_text(errors='replace').splitlines()[-lines:])


def _read_bag(bag, topic, typename):
    """Return the stored definition, field names and messages of ``topic``, and all counts."""
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        chosen = [c for c in reader.connections if c.topic == topic]
        assert len(chosen) == 1, [c.topic for c in reader.connections]
        counts = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
        _, fields = reader.typestore.fielddefs[typename]
        messages = []
        for connection, _, raw in reader.messages(connections=chosen):
            msg = reader.deserialize(raw, connection.msgtype)
            assert reader.typestore.serialize_cdr(msg, connection.msgtype) == raw, (
                f'message {len(messages)} of {connection.topic} does not re-serialize to the '
                'bytes recorded: its bytes do not fit the definition stored in the bag')
            messages.append(msg)
        return chosen[0].msgdef.data, [name for name, _ in fields], messages, counts


@pytest.mark.slow
@pytest.mark.graph
def test_a_field_added_to_plant_truth_is_recorded_with_the_plants_value_after_make_setup(
        tmp_path):
    started = time.monotonic()
    ws = tmp_path / 'ws'
    files = _source_files()
    assert {MSG, PLANT_NODE, STATUS_MSG} <= set(files)
    _copy_tree(files, ws)
    _edit_as_a_user(ws)
    assert _files_differing(ws, files) == {MSG, PLANT_NODE, STATUS_MSG}

    # The copy shares the repository's venv: set up, it must need no package installed.
    requirements = subprocess.run(
        'cat requirements/requirements.in requirements/constraints.txt | sha256sum',
        shell=True, cwd=ws, check=True, capture_output=True, text=True).stdout.split()[0]
    stamp = REPO / '.venv' / '.msbs-requirements.sha256'
    assert stamp.is_file() and stamp.read_text().strip() == requirements, (
        'the repository venv is not set up for these requirements: run make setup first')

    code, output = _run(['bash', 'scripts/setup.sh'], cwd=ws, log=tmp_path / 'setup.log',
                        timeout=SETUP_TIMEOUT)
    assert code == 0, f'make setup in the copy failed:\n{_tail(tmp_path / "setup.log")}'
    assert '[setup] virtualenv up to date' in output
    built = re.search(r'^\[setup\] building: (.*)$', output, re.MULTILINE)
    assert built and {'msbs_interfaces', 'msbs_plant_node'} <= set(built.group(1).split())
    setup_seconds = time.monotonic() - started

    scenarios = tmp_path / 'scenarios.yaml'
    scenarios.write_text(SCENARIO_YAML)
    bags = tmp_path / 'bags'
    code, output = _run(
        ['bash', '-c', 'source scripts/env.sh && python -m msbs_bringup.run_scenarios '
         f'--scenarios {scenarios} --only {SCENARIO} --out {bags} --domain-id {DOMAIN_ID}'],
        cwd=ws, log=tmp_path / 'run_scenarios.log', timeout=SCENARIO_TIMEOUT)
    assert code == 0, f'run_scenarios failed:\n{_tail(tmp_path / "run_scenarios.log")}'
    steps = re.search(rf'{SCENARIO}: (\d+) steps in ', output)
    assert steps, output
    steps = int(steps.group(1))
    assert steps == 1000                                   # 0.5 s at dt = 0.5 ms
    bag = bags / SCENARIO

    definition, names, truths, counts = _read_bag(bag, '/msbs/plant/truth', TRUTH)
    assert f'float64 {FIELD}' in definition
    assert names.index(FIELD) == names.index('current_rear') + 1
    assert names.index('voltage_front') == names.index(FIELD) + 1
    assert len(truths) == steps
    wrong = [(m.step, getattr(m, FIELD), m.current_front) for m in truths
             if getattr(m, FIELD) != OFFSET + m.current_front]
    assert not wrong, f'{len(wrong)} messages lack the value the plant set, e.g. {wrong[:3]}'
    assert len({m.current_front for m in truths}) > 1    # the relation holds for a varying value
    first = truths[0].step
    assert [m.step for m in truths] == list(range(first, first + steps))
    assert all(m.variant == 'nonlinear' for m in truths)
    assert all(math.isfinite(m.z_front) and math.isfinite(m.z_rear) for m in truths)
    assert all(abs(m.z_front) < 0.05 and abs(m.z_rear) < 0.05 for m in truths)
    assert {topic: counts.get(topic) for topic in PER_STEP_TOPICS} == dict.fromkeys(
        PER_STEP_TOPICS, steps)
    assert counts.get('/clock') == steps + 1

    definition, names, statuses, _ = _read_bag(bag, '/msbs/controller/status', STATUS)
    assert REMOVED not in definition and REMOVED not in names
    assert names.index('pitch_estimate') == names.index('state_estimate') + 1
    assert len(statuses) == steps
    assert [m.step for m in statuses] == [m.step for m in truths]
    assert {m.strategy for m in statuses} == {'pid', 'geometric'}
    assert all(math.isfinite(m.pitch_estimate) and abs(m.pitch_estimate) < 0.1
               for m in statuses)

    report = tmp_path / 'report'
    analyse = ws / 'install' / 'msbs_analysis' / 'lib' / 'msbs_analysis' / 'msbs_analyse'
    code, output = _run(['bash', '-c', f'source scripts/env.sh && {analyse} {bag} --out {report}'],
                        cwd=ws, log=tmp_path / 'msbs_analyse.log', timeout=ANALYSE_TIMEOUT)
    assert code == 0, f'msbs_analyse failed:\n{_tail(tmp_path / "msbs_analyse.log")}'
    assert SCENARIO in (report / 'report.md').read_text()
    print(f'setup {setup_seconds:.0f} s, total {time.monotonic() - started:.0f} s')

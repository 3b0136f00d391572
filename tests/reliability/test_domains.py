"""
ROS domains: nodes live in the caller's domain; the project's own runs keep to a private one.

* A node started with no ``ROS_DOMAIN_ID`` is in domain 0, where a plain ROS shell looks.
* A run of the scenario runner refuses a domain that holds msbs nodes (and names them), and a
  run that names no domain picks a free one.
* ``make demo`` (``python -m msbs_bringup.demo``) passes, with no Python warning in its output,
  while a plant/sensor/controller graph runs in the default domain, and that graph is
  undisturbed: its plant keeps stepping, it is never paused, and its parameters are untouched.
"""

import os
import subprocess
import sys

from fault_tools import EXECUTABLES, IDEAL_SENSOR, next_domain_id, Probe, wait_until
from msbs_bringup.domain import choose_domain, DomainInUseError
from msbs_bringup.processes import ros_environment, start_node
from msbs_bringup.run_scenarios import run_scenario
from msbs_bringup.scenario import load_scenarios
from msbs_interfaces.msg import PlantTruth
import pytest
from rclpy.qos import qos_profile_sensor_data

DEFAULT_DOMAIN = 0


def _default_domain_env():
    """The caller's environment as a plain ROS shell has it: no ROS_DOMAIN_ID."""
    env = ros_environment()
    env.pop('ROS_DOMAIN_ID', None)
    env.pop('MSBS_ROS_DOMAIN_ID', None)
    return env


def _start(name, tmp_path, parameters=None, *, env=None, domain_id=None):
    package, executable = EXECUTABLES[name]
    return start_node(package, executable, name=name, parameters=parameters, env=env,
                      domain_id=domain_id, log_dir=tmp_path / name)


@pytest.mark.graph
def test_a_node_started_without_ros_domain_id_is_visible_on_domain_0(tmp_path):
    env = _default_domain_env()
    assert 'ROS_DOMAIN_ID' not in env
    plant = _start('plant_node', tmp_path, env=env)
    probe = Probe(DEFAULT_DOMAIN, 'domain_zero_probe')
    try:
        wait_until(lambda: ('plant_node', '/') in probe.node.get_node_names_and_namespaces(),
                   30.0, what='/plant_node on domain 0',
                   state=lambda: str(probe.node.get_node_names_and_namespaces()))
        wait_until(lambda: 'ROS domain 0 (ROS_DOMAIN_ID unset), discovery LOCALHOST'
                   in plant.log(), 30.0, what='the start-up line naming domain 0',
                   state=plant.log)
    finally:
        probe.close()
        assert plant.stop() == 0, plant.log()


@pytest.mark.graph
def test_the_runner_refuses_a_domain_holding_msbs_nodes_and_names_them(tmp_path):
    domain = next_domain_id()
    sensor = _start('sensor_node', tmp_path, domain_id=domain)
    probe = Probe(domain, 'refusal_probe')
    try:
        wait_until(lambda: ('sensor_node', '/') in probe.node.get_node_names_and_namespaces(),
                   30.0, what='/sensor_node')
        with pytest.raises(DomainInUseError, match='/sensor_node'):
            choose_domain(domain)
        scenario = next(iter(load_scenarios().values()))
        with pytest.raises(DomainInUseError, match='/sensor_node'):
            run_scenario(scenario, out_dir=tmp_path / 'bags', domain_id=domain)
        assert not (tmp_path / 'bags' / scenario.name / 'metadata.yaml').exists()
        assert 'set_parameters' not in sensor.log()
    finally:
        probe.close()
        assert sensor.stop() == 0, sensor.log()


@pytest.mark.graph
def test_a_run_that_names_no_domain_skips_an_occupied_one(tmp_path):
    busy, free = next_domain_id(), next_domain_id()
    sensor = _start('sensor_node', tmp_path, domain_id=busy)
    probe = Probe(busy, 'occupied_probe')
    try:
        wait_until(lambda: ('sensor_node', '/') in probe.node.get_node_names_and_namespaces(),
                   30.0, what='/sensor_node')
        probe.close()
        probe = None
        assert choose_domain(candidates=[busy, free]) == free
    finally:
        if probe is not None:
            probe.close()
        sensor.stop()


def _demo_beside_a_default_domain_graph(tmp_path, demo_args):
    env = _default_domain_env()
    graph = [_start('sensor_node', tmp_path, IDEAL_SENSOR, env=env),
             _start('controller_node', tmp_path, {'use_sim_time': True}, env=env),
             _start('plant_node', tmp_path, env=env)]
    probe = Probe(DEFAULT_DOMAIN, 'bystander_probe')
    steps = probe.collect(PlantTruth, 'msbs/plant/truth', qos_profile_sensor_data,
                          keep=lambda msg: msg.step)
    try:
        wait_until(lambda: len(steps) > 100, 60.0, what='the default-domain graph to step')
        before = steps[-1]
        demo_env = dict(os.environ)
        for name in ('ROS_DOMAIN_ID', 'MSBS_ROS_DOMAIN_ID'):
            demo_env.pop(name, None)
        demo = subprocess.run(
            [sys.executable, '-m', 'msbs_bringup.demo', '--out', str(tmp_path / 'results'),
             *demo_args], env=demo_env, capture_output=True, text=True, timeout=1500)
        assert demo.returncode == 0, demo.stdout[-3000:] + demo.stderr[-3000:]
        assert 'Warning' not in demo.stdout + demo.stderr, demo.stderr[-3000:]
        assert 'ROS domain 0 ' not in demo.stdout
        assert 'private, chosen free' in demo.stdout
        assert (tmp_path / 'results' / 'report.md').is_file()
        after = steps[-1]
        wait_until(lambda: steps[-1] > after, 30.0, what='the bystander plant to go on')
        assert after > before
        for process in graph:
            assert process.alive(), process.log()
        assert 'paused at step' not in graph[-1].log(), graph[-1].log()
        assert probe.get_parameters('controller_node', ['strategy']) == {
            'strategy': 'geometric'}
        assert probe.get_parameters('plant_node', ['max_steps']) == {'max_steps': 0}
        received = [step for step in steps if step >= before]
        assert received == sorted(received)
    finally:
        probe.close()
        codes = [process.stop() for process in reversed(graph)]
        assert codes == [0, 0, 0], [process.log() for process in graph]


@pytest.mark.graph
def test_a_demo_scenario_passes_beside_a_graph_in_the_default_domain_and_leaves_it_alone(
        tmp_path):
    # a scenario that sets the strategy live to one the bystander does not run (it runs the
    # default, geometric), so a set that reached the bystander would show
    _demo_beside_a_default_domain_graph(
        tmp_path, ['--only', 's6_live_switch_pid_to_feedback_decoupling', '--no-plots'])


@pytest.mark.graph
@pytest.mark.slow
def test_make_demo_passes_beside_a_graph_in_the_default_domain_and_leaves_it_alone(tmp_path):
    _demo_beside_a_default_domain_graph(tmp_path, [])

"""
``realtime_priority``: a node started with it runs every thread under SCHED_FIFO at that priority.

Skipped, with the reason, where the machine refuses SCHED_FIFO (the node then logs why and runs
on under normal scheduling: msbs_ros_common/test/test_priority.py).
"""

import os

from msbs_ros_common.priority import realtime_priority_refusal
import pytest

from fault_tools import IDEAL_SENSOR, wait_until  # noqa: I100

pytestmark = pytest.mark.graph

PRIORITY = 7


def _policies(pid):
    tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    return {(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in tids}, \
        len(tids)


@pytest.mark.parametrize('name, parameters', [
    ('plant_node', {'mode': 'lockstep'}),
    ('sensor_node', IDEAL_SENSOR),
    ('controller_node', {'strategy': 'pid'}),
    ('recorder_node', {}),
])
def test_a_node_started_with_realtime_priority_runs_every_thread_under_sched_fifo(
        graph, tmp_path, name, parameters):
    refusal = realtime_priority_refusal(PRIORITY)
    if refusal:
        pytest.skip(f'SCHED_FIFO refused on this machine: {refusal}')
    if name == 'recorder_node':
        parameters = {'output_dir': str(tmp_path / 'bag')}
    process = graph.start(name, {**parameters, 'realtime_priority': PRIORITY})
    wait_until(lambda: f'SCHED_FIFO priority {PRIORITY} on' in process.log(), 60.0, graph,
               'the priority applied')
    policies, threads = _policies(process.pid)
    assert policies == {(os.SCHED_FIFO, PRIORITY)}, policies
    assert threads >= 4                         # the DDS threads too
    graph.assert_running()

"""msbs_ros_common.affinity: the CPUs of every thread of a process, refusals explained."""

import os
import subprocess
import sys
import textwrap

from msbs_ros_common.affinity import (
    CpuAffinityError, EVERY_CPU, process_cpu_affinity, set_cpu_affinity)
import pytest


def _run(code):
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=60)


def test_every_thread_of_the_process_and_every_later_thread_runs_on_the_cpus_asked_for():
    # in a child process, so that the test runner keeps its own CPUs
    cpu = max(os.sched_getaffinity(0))
    result = _run(f'''
        import os, threading
        from msbs_ros_common.affinity import set_cpu_affinity
        from msbs_ros_common.priority import process_threads
        stop = threading.Event()
        before = [threading.Thread(target=stop.wait) for _ in range(3)]
        for w in before:
            w.start()
        changed = set_cpu_affinity([{cpu}])
        later = threading.Thread(target=stop.wait)
        later.start()
        cpus = {{tid: sorted(os.sched_getaffinity(tid)) for tid in process_threads()}}
        stop.set()
        print(changed, len(cpus), set(map(tuple, cpus.values())) == {{({cpu},)}})
    ''')
    assert result.returncode == 0, result.stderr
    changed, threads, all_on_cpu = result.stdout.split()
    assert int(changed) == 4 and int(threads) == 5     # main + 3 before; the later one too
    assert all_on_cpu == 'True'


def test_the_default_and_an_empty_list_change_nothing(monkeypatch):
    def forbidden(*_):
        raise AssertionError('sched_setaffinity called')
    monkeypatch.setattr(os, 'sched_setaffinity', forbidden)
    assert set_cpu_affinity(list(EVERY_CPU)) == 0
    assert set_cpu_affinity([]) == 0


@pytest.mark.parametrize('bad', [[10_000], [-2], [0.5], [True]])
def test_a_cpu_the_process_may_not_use_or_not_an_integer_is_refused_by_name(bad):
    with pytest.raises(CpuAffinityError) as info:
        set_cpu_affinity(bad)
    message = str(info.value)
    assert 'cpu_affinity' in message
    if isinstance(bad[0], int) and not isinstance(bad[0], bool):
        assert str(sorted(os.sched_getaffinity(0))) in message   # it names the usable CPUs


class _Node:
    def __init__(self, cpus=None):
        self._cpus = cpus

    def has_parameter(self, name):
        return self._cpus is not None and name == 'cpu_affinity'

    def get_parameter(self, name):
        return type('P', (), {'value': self._cpus})()


def test_nodes_of_one_process_share_their_cpus_and_may_not_ask_for_different_ones():
    cpus = sorted(os.sched_getaffinity(0))
    first = cpus[:1]
    assert process_cpu_affinity([_Node(first), _Node(list(EVERY_CPU)), _Node()]) == first
    assert process_cpu_affinity([_Node(list(EVERY_CPU)), _Node()]) == []
    if len(cpus) > 1:
        with pytest.raises(CpuAffinityError, match='different CPUs'):
            process_cpu_affinity([_Node(first), _Node(cpus[1:2])])

"""msbs_ros_common.priority: SCHED_FIFO for every thread of a process, refusals explained."""

import os
import subprocess
import sys
import textwrap

from msbs_ros_common import priority as prio
from msbs_ros_common.priority import (
    apply_realtime_priority, RealtimePriorityError, set_realtime_priority)
import pytest


@pytest.mark.parametrize('bad', [-1, 100, 1.5, True, '5'])
def test_a_priority_outside_0_to_99_or_not_an_integer_is_refused(bad):
    with pytest.raises((ValueError, TypeError)):
        set_realtime_priority(bad)


def _run(code):
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=60)


def test_every_thread_of_the_process_goes_under_sched_fifo_and_back():
    # in a child process, so that the test runner keeps its own scheduling
    result = _run('''
        import os, threading
        from msbs_ros_common.priority import process_threads, set_realtime_priority
        stop = threading.Event()
        workers = [threading.Thread(target=stop.wait) for _ in range(3)]
        for w in workers:
            w.start()
        try:
            changed = set_realtime_priority(7)
        except OSError as error:
            print('REFUSED', error.strerror)
            raise SystemExit(0)
        tids = process_threads()
        fifo = [(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in tids]
        set_realtime_priority(0)
        back = {os.sched_getscheduler(t) for t in process_threads()}
        stop.set()
        print(changed, len(tids), fifo == [(os.SCHED_FIFO, 7)] * len(tids),
              back == {os.SCHED_OTHER})
    ''')
    assert result.returncode == 0, result.stderr
    out = result.stdout.split()
    if out[0] == 'REFUSED':
        pytest.skip(f'SCHED_FIFO refused here: {" ".join(out[1:])}')
    changed, threads, all_fifo, all_back = out
    assert int(changed) == int(threads) >= 4
    assert all_fifo == 'True' and all_back == 'True'


def test_a_refusal_names_the_capability_and_the_limit_to_grant(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(prio.os, 'sched_setscheduler', refuse)
    with pytest.raises(RealtimePriorityError) as info:
        set_realtime_priority(30)
    text = str(info.value.strerror)
    assert 'CAP_SYS_NICE' in text and 'ulimit -r 30' in text and 'rtprio=30' in text


class _FakeNode:
    def __init__(self, value):
        self.value = value
        self.errors, self.infos = [], []

    def has_parameter(self, name):
        return self.value is not None and name == prio.PARAMETER

    def get_parameter(self, name):
        return type('P', (), {'value': self.value})()

    def get_logger(self):
        node = self
        return type('L', (), {'error': lambda _, m: node.errors.append(m),
                              'info': lambda _, m: node.infos.append(m)})()


def test_a_node_whose_priority_is_refused_logs_why_and_runs_on(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(prio.os, 'sched_setscheduler', refuse)
    node = _FakeNode(20)
    assert apply_realtime_priority(node) == 0
    assert len(node.errors) == 1 and 'running under normal scheduling' in node.errors[0]


def test_a_node_without_the_parameter_or_at_0_is_left_alone(monkeypatch):
    def forbidden(*_):
        raise AssertionError('sched_setscheduler must not be called')
    monkeypatch.setattr(prio.os, 'sched_setscheduler', forbidden)
    assert apply_realtime_priority(_FakeNode(None)) == 0
    assert apply_realtime_priority(_FakeNode(0)) == 0
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_the_refusal_probe_reports_the_childs_reason_and_leaves_this_process_alone():
    from msbs_ros_common.priority import realtime_priority_refusal
    assert realtime_priority_refusal(0) == ''
    assert 'realtime_priority must be in 0-99' in realtime_priority_refusal(150)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    granted = realtime_priority_refusal(5) == ''
    assert granted == (_run('''
        from msbs_ros_common.priority import set_realtime_priority
        set_realtime_priority(5)''').returncode == 0)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER

"""
Real-time scheduling of a node's process (Linux ``SCHED_FIFO``), parameter ``realtime_priority``.

In real-time mode the loop (plant -> sensor -> controller -> plant) must answer within a control
period while other processes (recorder, probes, the desktop) share the cores. Under the default
time-sharing policy a loop process that is woken by its message may wait for a time slice of
any other runnable process; under ``SCHED_FIFO`` it runs at once and keeps the core until it
blocks again. docs/reliability.md (finding R1) has the figures: at 1 kHz on two cores the graph
held the model within 1 mm in every second after the lift-off with priority 20; without it,
72 % of the samples were within 1 mm.

Every node of the project declares ``realtime_priority`` (read-only integer, 0-99, default 0 =
the normal policy, nothing changed); :func:`msbs_ros_common.node_main.run_node` applies it to
every thread of the process once the node exists (the DDS threads too: they receive the
messages). A refused request (no ``CAP_SYS_NICE`` and no ``RLIMIT_RTPRIO``) is logged as an
error naming the fix, and the node runs on under the normal policy. The kernel's real-time
throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a runaway
real-time process from locking the machine.
"""

import errno
import os
import subprocess
import sys
from typing import List

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType

__all__ = [
    'PARAMETER',
    'PRIORITY_MAX',
    'RealtimePriorityError',
    'apply_realtime_priority',
    'declare_realtime_priority',
    'process_threads',
    'realtime_priority_refusal',
    'set_realtime_priority',
]

#: Name of the ROS parameter.
PARAMETER = 'realtime_priority'
#: Highest SCHED_FIFO priority on Linux.
PRIORITY_MAX = 99


class RealtimePriorityError(OSError):
    """The operating system refused (or does not offer) SCHED_FIFO at the requested priority."""


def process_threads() -> List[int]:
    """Return the thread ids of this process (Linux ``/proc/self/task``)."""
    return sorted(int(name) for name in os.listdir('/proc/self/task'))


def set_realtime_priority(priority: int) -> int:
    """
    Put every thread of this process under ``SCHED_FIFO`` at ``priority``.

    Parameters
    ----------
    priority : int
        1-99; 0 puts the threads back under the normal policy (``SCHED_OTHER``).

    Returns
    -------
    int
        Number of threads changed.

    Raises
    ------
    ValueError
        ``priority`` outside 0-99.
    RealtimePriorityError
        The system refused it (the message says how to grant it) or has no SCHED_FIFO.

    """
    if isinstance(priority, bool) or int(priority) != priority:
        raise ValueError(f'realtime_priority must be an integer, got {priority!r}')
    priority = int(priority)
    if not 0 <= priority <= PRIORITY_MAX:
        raise ValueError(f'realtime_priority must be in 0-{PRIORITY_MAX}, got {priority}')
    if not hasattr(os, 'sched_setscheduler') or not os.path.isdir('/proc/self/task'):
        raise RealtimePriorityError(errno.ENOSYS, 'SCHED_FIFO needs Linux')
    policy = os.SCHED_FIFO if priority else os.SCHED_OTHER
    param = os.sched_param(priority)
    changed = 0
    for tid in process_threads():
        try:
            os.sched_setscheduler(tid, policy, param)
        except ProcessLookupError:
            continue                                   # the thread ended meanwhile
        except PermissionError as error:
            raise RealtimePriorityError(
                error.errno,
                f'SCHED_FIFO priority {priority} refused ({error.strerror}): the process needs '
                f'CAP_SYS_NICE or an rtprio limit of at least {priority} (`ulimit -r '
                f'{priority}`; in docker: --cap-add SYS_NICE --ulimit rtprio={priority})'
            ) from None
        changed += 1
    return changed


def realtime_priority_refusal(priority: int = 20) -> str:
    """
    Return why this machine refuses SCHED_FIFO at ``priority``, or '' if it grants it.

    Asked of a short-lived child process, so that the caller's own scheduling is unchanged.
    """
    code = ('from msbs_ros_common.priority import set_realtime_priority; '
            f'set_realtime_priority({int(priority)})')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    if result.returncode == 0:
        return ''
    return (result.stderr.strip().splitlines() or [f'exit code {result.returncode}'])[-1]


def declare_realtime_priority(node) -> None:
    """Declare the read-only ``realtime_priority`` parameter on ``node`` (default 0)."""
    node.declare_parameter(PARAMETER, 0, ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER, read_only=True,
        description=('SCHED_FIFO priority of every thread of this process, 1-99 '
                     '(0 = normal scheduling); for real-time mode, docs/reliability.md R1'),
        integer_range=[IntegerRange(from_value=0, to_value=PRIORITY_MAX, step=1)]))


def apply_realtime_priority(node) -> int:
    """
    Apply the node's ``realtime_priority`` parameter, if it has one, to its process.

    A refusal is logged as an error and the node runs on under the normal policy.

    Returns
    -------
    int
        Number of threads put under SCHED_FIFO.

    """
    if not node.has_parameter(PARAMETER):
        return 0
    priority = node.get_parameter(PARAMETER).value
    if not priority:
        return 0
    try:
        changed = set_realtime_priority(priority)
    except RealtimePriorityError as error:
        node.get_logger().error(f'{error.strerror}; running under normal scheduling')
        return 0
    node.get_logger().info(f'SCHED_FIFO priority {priority} on {changed} threads')
    return changed

"""
The CPUs a node's process runs on (Linux ``sched_setaffinity``), parameter ``cpu_affinity``.

On a machine with few cores the kernel wakes a reader's threads on the CPU of the thread that
woke them: when the real-time loop (the composed ``graph``) publishes its record taps, the
recorder's receive thread and then its Python thread ran on the loop's CPU, and the loop's next
tick waited for them (``benchmarks/sched_trace.py``, ``benchmarks/run_all.py --only realtime``;
docs/performance.md). Keeping the recorder, and any other observer, on a CPU of its own leaves
the loop's CPU to the loop.

Every node of the project declares ``cpu_affinity`` (read-only integer array, default ``[-1]`` =
every CPU the process may use, nothing changed); :func:`msbs_ros_common.node_main.run_nodes`
applies it to every thread of the process once the node exists (the DDS threads too: they
receive the messages), and threads started later inherit it. The nodes of one process (the
composed ``graph``) share one set of CPUs: they must not ask for different ones.
"""

import os
from typing import Iterable, List, Sequence

from msbs_ros_common.priority import process_threads
from rcl_interfaces.msg import ParameterDescriptor, ParameterType

__all__ = ['CpuAffinityError', 'PARAMETER', 'apply_cpu_affinity', 'declare_cpu_affinity',
           'process_cpu_affinity', 'set_cpu_affinity']

#: Name of the ROS parameter.
PARAMETER = 'cpu_affinity'
#: The parameter's default: every CPU the process may use (an empty integer array cannot be
#: declared: rclpy takes ``[]`` for a byte array).
EVERY_CPU = (-1,)


class CpuAffinityError(ValueError):
    """A ``cpu_affinity`` that names no usable CPU, or nodes of one process that disagree."""


def _checked(cpus: Iterable[int]) -> List[int]:
    cpus = list(cpus)
    for cpu in cpus:
        if isinstance(cpu, bool) or not isinstance(cpu, int):
            raise CpuAffinityError(f'cpu_affinity: CPU numbers are integers, got {cpu!r}')
    available = os.sched_getaffinity(0)
    outside = sorted(set(cpus) - available)
    if outside:
        raise CpuAffinityError(f'cpu_affinity: CPU(s) {outside} not available to this '
                               f'process (it may use {sorted(available)})')
    return sorted(set(cpus))


def set_cpu_affinity(cpus: Sequence[int]) -> int:
    """
    Restrict every thread of this process to ``cpus``.

    Parameters
    ----------
    cpus : sequence of int
        CPU numbers, each one the process may use now (``os.sched_getaffinity(0)``); empty or
        :data:`EVERY_CPU`: nothing is changed.

    Returns
    -------
    int
        Number of threads restricted (0: nothing changed).

    Raises
    ------
    CpuAffinityError
        A CPU number that is not an integer or not available to the process.

    """
    if tuple(cpus) == EVERY_CPU:
        return 0
    cpus = _checked(cpus)
    if not cpus:
        return 0
    changed = 0
    for tid in process_threads():
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue                                   # the thread ended meanwhile
        changed += 1
    return changed


def declare_cpu_affinity(node) -> None:
    """Declare the read-only ``cpu_affinity`` parameter on ``node`` (default: every CPU)."""
    node.declare_parameter(PARAMETER, list(EVERY_CPU), ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER_ARRAY, read_only=True,
        description=('CPUs every thread of this process runs on, e.g. [1] '
                     '([-1] = every CPU it may use, unchanged); keeps a recorder or another '
                     'observer off the real-time loop\'s CPU, docs/performance.md')))


def process_cpu_affinity(nodes) -> List[int]:
    """
    Return the CPUs the ``cpu_affinity`` parameters of ``nodes`` (one process) ask for.

    Raises
    ------
    CpuAffinityError
        Two nodes of the process ask for different CPUs, or a CPU is not available.

    """
    asked = set()
    for node in nodes:
        if node.has_parameter(PARAMETER):
            cpus = [int(c) for c in node.get_parameter(PARAMETER).value]
            if cpus and tuple(cpus) != EVERY_CPU:
                asked.add(tuple(_checked(cpus)))
    if len(asked) > 1:
        raise CpuAffinityError(f'cpu_affinity: the nodes of one process ask for different '
                               f'CPUs {sorted(asked)}; they share one set')
    return list(asked.pop()) if asked else []


def apply_cpu_affinity(nodes) -> int:
    """
    Apply the ``cpu_affinity`` of ``nodes`` (one process) to the process; log the CPUs.

    Returns
    -------
    int
        Number of threads restricted (0: unchanged).

    """
    nodes = list(nodes)
    cpus = process_cpu_affinity(nodes)
    if not cpus:
        return 0
    changed = set_cpu_affinity(cpus)
    nodes[0].get_logger().info(f'CPU affinity {cpus} on {changed} threads')
    return changed

"""
Where a report's figures and describing functions are computed: this process or a pool.

:func:`report_executor` gives an executor with the ``submit`` / ``shutdown`` of
:class:`concurrent.futures.Executor`: :class:`InlineExecutor` (each call runs when submitted)
for one job, else a pool of processes started by ``spawn`` (the caller, ``make demo``, may hold
ROS threads, which a fork would copy mid-state), optionally at a lower scheduling priority
(``nice``, also for the kernel's autogroup scheduling), so that a report computed beside
running scenarios takes only the CPU they leave.
"""

from concurrent.futures import Future, ProcessPoolExecutor
import multiprocessing
import os
import threading

__all__ = ['InlineExecutor', 'LowPriorityPool', 'report_executor']


class InlineExecutor:
    """The executor of work done in one process: each call runs when submitted."""

    def submit(self, function, *args, **kwargs) -> Future:
        """Run ``function(*args, **kwargs)`` now; return its (done) future."""
        future: Future = Future()
        future.set_result(function(*args, **kwargs))
        return future

    def shutdown(self, wait: bool = True) -> None:
        """Nothing to stop."""


def _set_group_nice(value: int) -> None:
    with open('/proc/self/autogroup', 'w', encoding='ascii') as group:
        group.write(str(value))


def _restore_when_set(restore, nice: int) -> None:
    restore.wait()
    try:
        os.setpriority(os.PRIO_PROCESS, os.getpid(), nice)     # the worker's main thread
        _set_group_nice(nice)
    except OSError:
        pass                        # without CAP_SYS_NICE the lower priority stays


def _lower_priority(increment: int, restore) -> None:
    # With the kernel's autogroup scheduling (sched_autogroup_enabled, the default of desktop
    # and many server kernels) a nice value counts only within the process's session; the
    # ROS processes a demo starts have sessions of their own. The worker therefore leaves its
    # session for one of its own and sets that group's nice as well.
    nice = os.nice(0)
    os.nice(increment)
    try:
        os.setsid()
        _set_group_nice(nice + increment)
    except OSError:
        pass                        # no autogroup scheduling: the nice value above applies
    threading.Thread(target=_restore_when_set, args=(restore, nice), daemon=True).start()


class LowPriorityPool(ProcessPoolExecutor):
    """
    A pool of ``spawn`` processes that run at a lower priority until :meth:`restore_priority`.

    Parameters
    ----------
    jobs : int
        Worker processes.
    nice : int
        Added to the workers' nice value (and to that of their autogroup, one of their own).

    """

    def __init__(self, jobs: int, nice: int):
        context = multiprocessing.get_context('spawn')
        self._restore = context.Event()
        super().__init__(max_workers=int(jobs), mp_context=context,
                         initializer=_lower_priority, initargs=(int(nice), self._restore))

    def restore_priority(self) -> None:
        """Give the workers their first priority back (where the system allows it: root)."""
        self._restore.set()


def report_executor(jobs: int, *, nice: int = 0):
    """
    Return an executor of ``jobs`` processes (:class:`InlineExecutor` for ``jobs`` <= 1).

    Parameters
    ----------
    jobs : int
        Worker processes.
    nice : int
        Added to the workers' nice value (0: the caller's priority; 10: they run on the CPU
        time that processes of normal priority leave): a :class:`LowPriorityPool`.

    """
    if int(jobs) <= 1:
        return InlineExecutor()
    if nice:
        return LowPriorityPool(jobs, nice)
    # spawn: the caller (make demo) may hold ROS threads, which a fork would copy mid-state
    return ProcessPoolExecutor(max_workers=int(jobs),
                               mp_context=multiprocessing.get_context('spawn'))

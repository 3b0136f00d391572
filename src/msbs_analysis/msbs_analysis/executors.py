"""
Where a report's figures and describing functions are computed: this process or a pool.

:func:`report_executor` gives an executor with the ``submit`` / ``shutdown`` of
:class:`concurrent.futures.Executor`: :class:`InlineExecutor` (each call runs when submitted)
for one job, else a pool of processes started by ``spawn`` (the caller, ``make demo``, may hold
ROS threads, which a fork would copy mid-state), optionally at a lower scheduling priority
(``nice``), so that a report computed beside running scenarios gives way to them. (With the
kernel's autogroup scheduling a nice value counts within the session only: the workers then
give way to the caller's own threads, and the caller's session as a whole gets one share of
the CPU beside each of the ROS processes, which have sessions of their own.)
"""

from concurrent.futures import Future, ProcessPoolExecutor
import multiprocessing
import os

__all__ = ['InlineExecutor', 'report_executor']


class InlineExecutor:
    """The executor of work done in one process: each call runs when submitted."""

    def submit(self, function, *args, **kwargs) -> Future:
        """Run ``function(*args, **kwargs)`` now; return its (done) future."""
        future: Future = Future()
        future.set_result(function(*args, **kwargs))
        return future

    def shutdown(self, wait: bool = True) -> None:
        """Nothing to stop."""


def _lower_priority(increment: int) -> None:
    os.nice(increment)


def report_executor(jobs: int, *, nice: int = 0):
    """
    Return an executor of ``jobs`` processes (:class:`InlineExecutor` for ``jobs`` <= 1).

    Parameters
    ----------
    jobs : int
        Worker processes.
    nice : int
        Added to the workers' nice value (0: the caller's priority; 10: they run on the CPU
        time that processes of normal priority leave).

    """
    if int(jobs) <= 1:
        return InlineExecutor()
    return ProcessPoolExecutor(max_workers=int(jobs),
                               mp_context=multiprocessing.get_context('spawn'),
                               initializer=_lower_priority if nice else None,
                               initargs=(int(nice),) if nice else ())

"""
Serving the msbs nodes: one thread, one events executor, any number of nodes.

Every node keeps its subscriptions, services, timers and parameter services on itself (``ros2
node info`` lists them; ``ros2 node list`` shows each node once). :func:`spin_loop` adds the
nodes of a process (one node for a separate executable, plant, sensor and controller for the
composed ``graph``) to one ``rclpy.experimental.EventsExecutor`` and serves it in the calling
thread. That executor dispatches each message from its C++ event queue in arrival order, about
40 us per message where ``SingleThreadedExecutor`` rebuilds its wait set and tasks in Python
for every callback (several hundred microseconds; ``benchmarks/executor_ring.py`` measures
both). Callbacks never run concurrently, so a parameter change lands between two loop messages
as under ``rclpy.spin``.

An optional :class:`LoopTick` calls a function once per period of the steady clock (the
real-time plant): the executor's wait ends at the next deadline; a late deadline is made up by
calling the function once per elapsed period (``late_ticks`` counts them), with the executor
delivering up to ``EVENTS_PER_LATE_TICK`` events between two made-up calls, so that the other
nodes of the process answer each step.
"""

from dataclasses import dataclass
import time
from typing import Callable, Optional, Sequence

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

__all__ = ['LoopTick', 'WAKE_PERIOD', 'spin_loop', 'steady_clock']

#: Largest number of missed periods made up by a late LoopTick (beyond it they are dropped).
MAX_CATCH_UP = 200
#: Events the executor delivers between two made-up ticks (a step's messages of the composed
#: graph: sensor input, /clock and measurement of the controller, the plant's command).
EVENTS_PER_LATE_TICK = 4
#: Longest wait of the executor between two looks at the stop request [s].
WAKE_PERIOD = 0.05
#: At stop, the executor is served on until this many waits of SETTLE_WAIT in a row
#: delivered nothing to ``settle`` (the recorder's messages already queued), at most for
#: SETTLE_LIMIT [s] (publishers that keep publishing).
SETTLE_IDLE = 5
SETTLE_WAIT = 0.01
SETTLE_LIMIT = 1.0


def steady_clock() -> Clock:
    """
    Return a steady clock for a node's wall-time timers (``create_timer(..., clock=...)``).

    The node's own clock follows /clock under ``use_sim_time``: a timer on it stands still
    while the plant is paused, and every /clock makes the executor look at it again.
    """
    return Clock(clock_type=ClockType.STEADY_TIME)


@dataclass
class LoopTick:
    """A function called once per ``period`` [s] of the steady clock by :func:`spin_loop`."""

    period: float
    callback: Callable[[], None]
    #: Deadlines served later than one period after they were due (made up by extra calls).
    late_ticks: int = 0


def spin_loop(nodes: Sequence[Node], *, tick: Optional[LoopTick] = None,
              should_stop: Callable[[], bool] = lambda: False,
              settle: Optional[Callable[[], int]] = None) -> None:
    """
    Serve ``nodes`` (and ``tick``) in this thread until the context shuts down or stop.

    Parameters
    ----------
    nodes : sequence of rclpy.node.Node
        Nodes of one context, served by one ``EventsExecutor``.
    tick : LoopTick, optional
        Periodic function (real-time stepping).
    should_stop : callable
        Asked after each callback and at least every :data:`WAKE_PERIOD`; true ends the loop
        (a :class:`msbs_ros_common.shutdown.StopRequest`). The context's shutdown ends it
        too, seen within :data:`WAKE_PERIOD` of the next callback or wait.
    settle : callable, optional
        Returns a count that grows while messages are still being taken (the recorder's).
        After a stop the executor is served on while it grows (at most ``SETTLE_LIMIT``), so
        what was queued is taken.

    Raises
    ------
    KeyboardInterrupt
        On SIGINT when rclpy's own signal handlers are installed, as ``rclpy.spin`` does.

    """
    nodes = list(nodes)
    context = nodes[0].context
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    clock = time.monotonic
    next_tick = clock() + tick.period if tick is not None else None
    next_check = 0.0
    try:
        try:
            while not should_stop():
                now = clock()
                if now >= next_check:
                    # rclpy's Context.ok takes a lock and the context's handle: once per
                    # WAKE_PERIOD, not once per message (it cost 7 % of the composed graph)
                    if not context.ok():
                        break
                    next_check = now + WAKE_PERIOD
                if next_tick is None:
                    executor.spin_once(timeout_sec=WAKE_PERIOD)
                    continue
                if now >= next_tick:
                    late = now - next_tick
                    if late >= tick.period:
                        tick.late_ticks += 1
                    if late >= MAX_CATCH_UP * tick.period:     # too far behind: drop the rest
                        skipped = int(late // tick.period)
                        tick.late_ticks += skipped
                        next_tick += skipped * tick.period
                    tick.callback()
                    next_tick += tick.period
                    if clock() >= next_tick:
                        # behind: the other nodes of the process answer this tick before the
                        # next made-up one (in one thread they would starve otherwise)
                        # (a wait of one period at most: it ends with the first event delivered)
                        for _ in range(EVENTS_PER_LATE_TICK):
                            executor.spin_once(timeout_sec=tick.period)
                    continue
                executor.spin_once(timeout_sec=min(next_tick - now, WAKE_PERIOD))
        except ExternalShutdownException:
            # the context shut down between two looks at it (spin_once raises then): the
            # loop ends as it would have at the next look
            if context.ok():
                raise
        if settle is not None and context.ok():
            idle, seen = 0, settle()
            limit = clock() + SETTLE_LIMIT
            while idle < SETTLE_IDLE and context.ok() and clock() < limit:
                executor.spin_once(timeout_sec=SETTLE_WAIT)
                count = settle()
                idle = 0 if count != seen else idle + 1
                seen = count
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown(timeout_sec=0)

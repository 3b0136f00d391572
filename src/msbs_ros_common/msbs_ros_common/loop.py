"""
The control-loop input of a node, served by a lean wait loop instead of the rclpy executor.

rclpy's executor costs a few hundred microseconds of Python per delivered message (it rebuilds
its wait set, tasks and context managers for every callback; py-spy profile in
docs/performance.md), which at the 0.5 ms control period is more than the node's work. A node
that declares ``loop_inputs`` (a list of :class:`LoopInput`: its loop subscription, measurement
or command, and ``/clock`` for a controller on simulated time) is run by :func:`spin_loop`: the
subscriptions live on a helper node (``<name>_loop``) that no executor waits on; the node's
main thread waits on them alone with an rcl wait set, takes each message and calls the node's
callback, the inputs in list order. Everything else of the node (parameter services, its own
services and timers) stays with a ``SingleThreadedExecutor`` that the same thread services
every ``service_period`` (and whenever the loop input is idle), so callbacks never run
concurrently and parameter changes land between two loop messages, as under ``rclpy.spin``.

An optional :class:`LoopTick` calls a function once per period of the steady clock (the
real-time plant): the wait for the loop input ends at the next deadline; a late deadline is
made up by calling the function once per elapsed period (``late_ticks`` counts them).
"""

from dataclasses import dataclass
import time
from typing import Callable, Optional, Sequence

from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition

__all__ = ['LoopInput', 'LoopTick', 'spin_loop']

#: Largest number of missed periods made up at once by a late LoopTick.
MAX_CATCH_UP = 200


def _unused(_msg):
    """Stand in for the callback of the loop subscription (no executor waits on it)."""


class LoopInput:
    """
    One subscription of a node taken by :func:`spin_loop` rather than by an executor.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the input belongs to (its name, namespace and context are used).
    msg_type : type
        Message class.
    topic : str
        Topic name (relative names resolve in the node's namespace; remappings apply).
    callback : callable
        Called with each message, in the node's main thread.
    qos : rclpy.qos.QoSProfile
        Subscription QoS.
    host : rclpy.node.Node, optional
        The helper node of another input of the same node (default: a new one).
    raw : bool
        Take serialized (CDR) bytes instead of messages.

    """

    def __init__(self, node: Node, msg_type, topic: str, callback: Callable, qos, *,
                 host: Optional[Node] = None, raw: bool = False):
        self.owns_host = host is None
        self.host = host if host is not None else Node(
            f'{node.get_name()}_loop', namespace=node.get_namespace(), context=node.context,
            start_parameter_services=False, enable_rosout=False)
        self.subscription = self.host.create_subscription(msg_type, topic, _unused, qos,
                                                          raw=raw)
        self.callback = callback
        self.taken = 0

    def take(self):
        """Return the next queued message, or None."""
        sub = self.subscription
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return None
        self.taken += 1
        return got[0]

    def drain(self) -> None:
        """Pass every queued message to the callback."""
        while True:
            message = self.take()
            if message is None:
                return
            self.callback(message)

    def destroy(self) -> None:
        """Destroy the subscription, and the helper node if this input created it."""
        if self.owns_host:
            self.host.destroy_node()


@dataclass
class LoopTick:
    """A function called once per ``period`` [s] of the steady clock by :func:`spin_loop`."""

    period: float
    callback: Callable[[], None]
    #: Deadlines served later than one period after they were due (made up by extra calls).
    late_ticks: int = 0


def spin_loop(node: Node, loop_inputs: Sequence[LoopInput], *,
              tick: Optional[LoopTick] = None, service_period: float = 0.005,
              should_stop: Callable[[], bool] = lambda: False) -> None:
    """
    Serve ``loop_inputs`` (and ``tick``) in this thread until the context shuts down or stop.

    Parameters
    ----------
    node : rclpy.node.Node
        Serviced by a ``SingleThreadedExecutor`` every ``service_period`` [s].
    loop_inputs : sequence of LoopInput
        The node's loop subscriptions, taken in this order.
    tick : LoopTick, optional
        Periodic function (real-time stepping).
    service_period : float
        Longest time between two services of the executor [s]; also the longest wait, so a
        stop request is seen within this time.
    should_stop : callable
        Asked between two callbacks; true ends the loop (a
        :class:`msbs_ros_common.shutdown.StopRequest`).

    Raises
    ------
    KeyboardInterrupt
        On SIGINT when rclpy's own signal handlers are installed, as ``rclpy.spin`` does.

    """
    context = node.context
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sigint = SignalHandlerGuardCondition(context=context)
    inputs = list(loop_inputs)
    wait_set = _rclpy.WaitSet(len(inputs), 1, 0, 0, 0, 0, context.handle)
    handles = [loop_input.subscription.handle for loop_input in inputs]
    clock = time.monotonic
    next_service = clock() + service_period
    next_tick = clock() + tick.period if tick is not None else None
    try:
        while context.ok() and not should_stop():
            took = False
            for loop_input in inputs:
                message = loop_input.take()
                if message is not None:
                    took = True
                    loop_input.callback(message)
            now = clock()
            if next_tick is not None and now >= next_tick:
                behind = int((now - next_tick) // tick.period)
                if behind:
                    tick.late_ticks += behind
                for _ in range(min(behind, MAX_CATCH_UP) + 1):
                    tick.callback()
                next_tick += (behind + 1) * tick.period
                continue
            if now >= next_service:
                executor.spin_once(timeout_sec=0)
                next_service = clock() + service_period
                continue
            if took:
                continue                    # look for another queued message first
            deadline = next_service if next_tick is None else min(next_service, next_tick)
            wait_set.clear_entities()
            for handle in handles:
                wait_set.add_subscription(handle)
            wait_set.add_guard_condition(sigint.handle)
            wait_set.wait(max(int((deadline - now) * 1e9), 0))
    finally:
        sigint.destroy()
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0)

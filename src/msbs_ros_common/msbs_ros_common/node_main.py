"""The ``main()`` of every msbs node, as in ros2/demos ``demo_nodes_py/topics/talker.py``."""

import time
from typing import Callable, Optional, Sequence, Tuple, Type

from msbs_ros_common.affinity import apply_cpu_affinity, CpuAffinityError
from msbs_ros_common.environment import apply_ros_defaults, describe_ros_environment
from msbs_ros_common.loop import spin_loop
from msbs_ros_common.priority import apply_realtime_priority
from msbs_ros_common.shutdown import process_stop_request, StopRequest
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

__all__ = ['FLUSH_TIMEOUT', 'flush_publishers', 'run_node', 'run_nodes', 'serve']

#: Longest wait at shutdown for the matched reliable readers (the recorder) to acknowledge
#: every message already published [s], for all nodes of a process together. The wait ends as
#: soon as they have; a recorder that falls seconds behind on a loaded machine is waited for
#: up to the participant lease (5 s, the project's Fast DDS profile), after which a reader
#: that died is unmatched anyway.
FLUSH_TIMEOUT = 5.0


def serve(nodes: Sequence[Node], stop: StopRequest) -> None:
    """
    Serve ``nodes`` in this thread until ``stop`` is requested or their context shuts down.

    One :func:`msbs_ros_common.loop.spin_loop` for all of them: a node's ``loop_tick``
    (:class:`msbs_ros_common.loop.LoopTick`, the real-time plant) is called on its period, a
    node's ``settle`` (a count of messages taken) lets the executor take what is still queued
    after the stop.
    """
    ticks = [node.loop_tick for node in nodes if getattr(node, 'loop_tick', None) is not None]
    settles = [node.settle for node in nodes if getattr(node, 'settle', None) is not None]
    if len(ticks) > 1:
        raise ValueError('at most one node of a process may have a loop_tick')
    spin_loop(nodes, tick=ticks[0] if ticks else None, should_stop=lambda: stop.requested,
              settle=(lambda: sum(count() for count in settles)) if settles else None)


def flush_publishers(node: Node, timeout: float = FLUSH_TIMEOUT) -> bool:
    """
    Wait until every message ``node`` published is acknowledged by its reliable readers.

    A process that exits with messages still in its writers' histories loses them for a
    reader that had not taken them yet (the recorder, a step behind under load). ``timeout`` [s]
    bounds the whole wait; returns False when it ran out first (a reader died without
    unmatching: it stays matched until its participant lease expires).
    """
    deadline = time.monotonic() + timeout
    acknowledged = True
    for publisher in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        acknowledged = publisher.wait_for_all_acked(Duration(seconds=left)) and acknowledged
    return acknowledged


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None, *,
             name: str = 'msbs', stop_on: Tuple[Type[BaseException], ...] = (),
             fatal: Tuple[Type[BaseException], ...] = ()) -> int:
    """Run one node as its own process: :func:`run_nodes` with one factory."""
    return run_nodes([factory], args, name=name, stop_on=stop_on, fatal=fatal)


def run_nodes(factories: Sequence[Callable[[], Node]], args: Optional[Sequence[str]] = None,
              *, name: str = 'msbs', stop_on: Tuple[Type[BaseException], ...] = (),
              fatal: Tuple[Type[BaseException], ...] = ()) -> int:
    """
    Create the nodes, serve them in one thread until a stop is asked for, then shut down.

    SIGINT and SIGTERM are taken over by the process's
    :class:`msbs_ros_common.shutdown.StopRequest` (if the console script has not done so before
    the imports) and rclpy is started without signal handlers: a signal ends the serving loop
    between two callbacks, never inside one, and signals during the cleanup are ignored. The
    cleanup flushes every node's publishers (:func:`flush_publishers`), destroys the nodes in
    reverse order (the recorder closes its bag there) and shuts the context down; a node with
    a ``flush_batches`` method (its record tap) publishes what it holds before the flush. The
    exit code is 0 for a stop by signal or by ``stop_on``.

    The command-line arguments reach every node of the process as in ROS 2 composition:
    ``--params-file`` sections apply to the node they name, ``-p name:=value`` to all nodes
    that declare ``name``, ``-p node_name:name:=value`` to one, ``-r node_name:__node:=new``
    renames one node.

    Discovery is confined to this host unless the environment says otherwise
    (:func:`msbs_ros_common.environment.apply_ros_defaults`); the domain is the caller's
    ``ROS_DOMAIN_ID`` (0 when unset), as for any ROS 2 node. One log line at start-up names
    both. A node that declares ``realtime_priority`` (:mod:`msbs_ros_common.priority`) or
    ``cpu_affinity`` (:mod:`msbs_ros_common.affinity`) gets it applied to its process before it
    is served; a ``cpu_affinity`` that names no usable CPU is a fatal configuration error.

    Parameters
    ----------
    factories : sequence of callable
        Build the nodes, in this order (called after ``rclpy.init``).
    args : sequence of str, optional
        Command-line arguments for ``rclpy.init``.
    name : str
        Logger name for a fatal error.
    stop_on : tuple of exception types
        Raised from a callback to end the process normally (e.g. a recording that is complete).
    fatal : tuple of exception types
        Configuration errors: logged as one fatal line, exit code 1. A parameter value
        refused at declaration (``rclpy.exceptions.ParameterException``) always is.

    Returns
    -------
    int
        Exit code: 0, or 1 after a fatal configuration error.

    """
    stop = process_stop_request()
    environment = apply_ros_defaults()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    code = 0
    try:
        for factory in factories:
            nodes.append(factory())
        nodes[0].get_logger().info(describe_ros_environment(environment))
        apply_cpu_affinity(nodes)
        for node in nodes:
            apply_realtime_priority(node)
        serve(nodes, stop)
    except (KeyboardInterrupt, ExternalShutdownException) + tuple(stop_on):
        pass
    except (ParameterException, CpuAffinityError) + tuple(fatal) as error:
        get_logger(name).fatal(f'{type(error).__name__}: {error}')
        code = 1
    finally:
        for node in nodes:
            if node.context.ok() and hasattr(node, 'flush_batches'):
                node.flush_batches()            # a record tap not yet full
        # one deadline for all nodes of the process (the composed graph: three), so that the
        # whole flush stays within FLUSH_TIMEOUT and a caller's stop timeout (10 s) holds
        flush_end = time.monotonic() + FLUSH_TIMEOUT
        for node in nodes:
            left = max(flush_end - time.monotonic(), 0.0)
            if node.context.ok() and not flush_publishers(node, left):
                node.get_logger().warn(
                    f'a reader did not acknowledge every message within {FLUSH_TIMEOUT} s')
        for node in reversed(nodes):
            node.destroy_node()
        if len(stop.signals) > 1:
            get_logger(name).info(
                f'stopped on {stop.first_signal()}; {len(stop.signals) - 1} further '
                'signal(s) during shutdown ignored')
        rclpy.try_shutdown()
        stop.ignore_from_now()
    return code

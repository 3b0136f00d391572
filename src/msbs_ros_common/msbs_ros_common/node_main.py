"""The ``main()`` of every msbs node, as in ros2/demos ``demo_nodes_py/topics/talker.py``."""

from typing import Callable, Optional, Sequence, Tuple, Type

from msbs_core.environment import apply_ros_defaults
from msbs_ros_common.loop import spin_loop
from msbs_ros_common.priority import apply_realtime_priority
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node

__all__ = ['run_node']


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None, *,
             name: str = 'msbs', stop_on: Tuple[Type[BaseException], ...] = (),
             fatal: Tuple[Type[BaseException], ...] = ()) -> int:
    """
    Create the node, spin it until shutdown, then destroy it.

    Discovery is confined to this host and a domain id is chosen unless the environment says
    otherwise (:func:`msbs_core.environment.apply_ros_defaults`), before ``rclpy.init``. A node
    with a ``loop_inputs`` attribute (list of :class:`msbs_ros_common.loop.LoopInput`, and
    optionally a ``loop_tick``) is served by :func:`msbs_ros_common.loop.spin_loop`, any other by
    ``rclpy.spin``. A node that declares ``realtime_priority``
    (:mod:`msbs_ros_common.priority`) gets it applied to its process before it spins.

    Parameters
    ----------
    factory : callable
        Builds the node (called after ``rclpy.init``).
    args : sequence of str, optional
        Command-line arguments for ``rclpy.init``.
    name : str
        Logger name for a fatal error.
    stop_on : tuple of exception types
        Raised from a callback to end the node normally (e.g. a recording that is complete).
    fatal : tuple of exception types
        Configuration errors: logged as fatal, exit code 1.

    Returns
    -------
    int
        Exit code: 0, or 1 after a fatal configuration error.

    """
    apply_ros_defaults()
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        apply_realtime_priority(node)
        loop_inputs = getattr(node, 'loop_inputs', None)
        if not loop_inputs:
            rclpy.spin(node)
        else:
            spin_loop(node, loop_inputs, tick=getattr(node, 'loop_tick', None))
    except (KeyboardInterrupt, ExternalShutdownException) + tuple(stop_on):
        pass
    except tuple(fatal) as error:
        get_logger(name).fatal(f'{type(error).__name__}: {error}')
        return 1
    finally:
        if node is not None:
            node.destroy_node()
            for loop_input in getattr(node, 'loop_inputs', None) or ():
                loop_input.destroy()
        rclpy.try_shutdown()
    return 0

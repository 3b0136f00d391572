"""
Stop requests from SIGINT and SIGTERM, acted on between two callbacks, never inside one.

rclpy's own signal handling shuts the context down from the signal handler while the node may
be publishing (``RCLError: publisher's context is invalid``, a failed wait set, a crash in a
destroyed handle) and raises ``KeyboardInterrupt`` wherever the main thread happens to be, also
inside the cleanup that closes a bag. A node of this project therefore starts rclpy without
signal handlers (``SignalHandlerOptions.NO``) and installs :class:`StopRequest` instead: a
SIGINT or SIGTERM only records that a stop was asked for. The node's serving loop
(:func:`msbs_ros_common.node_main.run_node`) looks at the request between two callbacks, leaves,
and then cleans up with the context still valid: publishers flushed, recorder bag closed, node
destroyed, context shut down. Further signals during that cleanup (``ros2 launch`` run without a
terminal forwards SIGINT again) are counted and ignored; SIGKILL ends the process as always.

No rclpy import: a node's console script (:func:`deferred_main`) installs the process's
request before it imports the node's module (rclpy, numba, about a second), so a Ctrl-C right
after the start ends the node cleanly too.
"""

import gc
import importlib
import signal
import threading
from typing import Callable, Dict, List, Optional

__all__ = ['STOP_SIGNALS', 'StopRequest', 'deferred_main', 'process_stop_request']

#: The signals that ask a node to stop (Ctrl-C, ``kill``, ``docker stop``, launch).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """
    Records SIGINT/SIGTERM of this process instead of acting on them where they arrive.

    Use :meth:`install` once in the main thread; :attr:`requested` turns true at the first
    signal and stays true. Python runs the handler in the main thread between two bytecodes, so
    the handler itself never interrupts a C call of rcl or the bag writer.
    """

    def __init__(self):
        self._event = threading.Event()
        self._received: List[int] = []
        self._previous: Dict[int, object] = {}

    def install(self) -> 'StopRequest':
        """Take over SIGINT and SIGTERM for this process (main thread only); return self."""
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def restore(self) -> None:
        """Give SIGINT and SIGTERM back to the handlers they had before :meth:`install`."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def ignore_from_now(self) -> None:
        """
        Ignore SIGINT and SIGTERM for the rest of the process (call when the cleanup is done).

        Python's finalization gives every signal with a handler of its own back to the default
        action, which would let a late repeated signal kill the process while it exits; an
        ignored signal stays ignored.
        """
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)

    def _on_signal(self, signum, _frame) -> None:
        self._received.append(signum)
        self._event.set()

    @property
    def requested(self) -> bool:
        """Return True once a stop was asked for."""
        return self._event.is_set()

    @property
    def signals(self) -> List[str]:
        """Names of the signals received so far, in order."""
        return [signal.Signals(sig).name for sig in self._received]

    def first_signal(self) -> Optional[str]:
        """Name of the signal that asked for the stop (None: no signal)."""
        names = self.signals
        return names[0] if names else None


_PROCESS_REQUEST: Optional[StopRequest] = None


def process_stop_request() -> StopRequest:
    """Return this process's :class:`StopRequest`, installing it at the first call."""
    global _PROCESS_REQUEST
    if _PROCESS_REQUEST is None:
        _PROCESS_REQUEST = StopRequest().install()
    return _PROCESS_REQUEST


def deferred_main(module: str, name: str = 'main') -> Callable[..., int]:
    """
    Return a console-script entry point: take over the stop signals, then run ``module.name``.

    Parameters
    ----------
    module : str
        The node's module, imported only when the entry point runs.
    name : str
        Its ``main`` function.

    """
    def main(args=None) -> int:
        process_stop_request()
        code = getattr(importlib.import_module(module), name)(args)
        # The process exits next, its nodes destroyed and its bag closed: with the heap
        # frozen, the interpreter's last collections do not walk every object of the imported
        # modules (numba, scipy: 0.3-0.9 s of the stop of a loop node).
        gc.freeze()
        return code
    main.__doc__ = f'Take over SIGINT/SIGTERM, run {module}.{name}, freeze the heap for the exit.'
    return main

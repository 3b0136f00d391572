"""
Batches that fall due in a real-time step, published once the step's loop is closed.

In the composed graph one thread serves the whole loop of a real-time step: the plant's tick
publishes the measurement, the sensor and the controller answer, and the plant takes the
command. A batch that fills in that step (a record tap, :class:`msbs_ros_common.record_tap
.RecordTap`) and is published at once delays every callback after it: the taps of the three
nodes fill in the same step, and their writes to the recorder's process held that step's
command past the next tick (``benchmarks/run_all.py --only realtime``). The real-time plant
therefore enables :class:`StepFlushes` for its process: a batch that falls due is only marked,
and the plant publishes the marked ones once it has taken the step's command
(:meth:`StepFlushes.run`), in the time left until the next tick. A batch marked and not
published by the time it holds twice its steps (no command comes) is published at once; an
explicit ``flush`` (a pause, a reset, a stop, a parameter change) always publishes.

The same per-process :class:`StepFlushes` knows the process's record taps
(:meth:`StepFlushes.register`): before a parameter of any node of the process changes, every
tap of the process is published (:meth:`StepFlushes.flush_registered`), so that the recorder
holds every message published before the parameter event.
"""

import weakref

__all__ = ['StepFlushes', 'step_flushes']

_BY_CONTEXT = weakref.WeakKeyDictionary()


class StepFlushes:
    """The batches of one process (one rclpy context): marked for the end of the step, taps."""

    def __init__(self):
        self.enabled = False
        self._due = []
        self._registered = weakref.WeakSet()

    def register(self, batch) -> None:
        """Remember ``batch`` (it has ``flush()``) for :meth:`flush_registered`."""
        self._registered.add(batch)

    def flush_registered(self) -> None:
        """Publish every registered batch of the process (before a parameter change)."""
        for batch in list(self._registered):
            batch.flush()

    def defer(self, batch) -> bool:
        """Mark ``batch`` (it has ``flush()``) for :meth:`run`; False when not enabled."""
        if not self.enabled:
            return False
        if not any(item is batch for item in self._due):
            self._due.append(batch)
        return True

    def forget(self, batch) -> None:
        """Unmark ``batch``: it has just been published (a flush, or full twice over)."""
        if self._due:
            self._due = [item for item in self._due if item is not batch]

    def run(self) -> None:
        """Publish the marked batches, in the order they fell due."""
        due, self._due = self._due, []
        for batch in due:
            batch.flush()


def step_flushes(context) -> StepFlushes:
    """
    Return the :class:`StepFlushes` of the process's ``context`` (made on first use).

    ``context`` None (a publisher of no rclpy context): a StepFlushes of its own, never enabled
    by a plant.
    """
    if context is None:
        return StepFlushes()
    flushes = _BY_CONTEXT.get(context)
    if flushes is None:
        flushes = _BY_CONTEXT[context] = StepFlushes()
    return flushes

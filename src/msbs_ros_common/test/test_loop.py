"""spin_loop delivers messages in order, answers services between them, keeps tick deadlines."""

import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from msbs_ros_common.loop import LoopTick, spin_loop
from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS, RECORDER_QOS


class _Stop(Exception):
    """Ends spin_loop from a callback."""


def test_loop_input_messages_arrive_in_order_and_the_service_is_answered(context):
    node = Node('loop_under_test', context=context)
    talker = Node('loop_talker', context=context)
    got = []
    answered = []

    def on_message(msg):
        got.append(msg.data)

    def on_trigger(request, response):
        answered.append(True)
        response.success = True
        return response
    node.create_service(Trigger, 'loop_test/trigger', on_trigger)
    node.create_subscription(Int32, 'loop_test/data', on_message, RECORDER_QOS)
    pub = talker.create_publisher(Int32, 'loop_test/data', PUBLISHER_QOS)
    client = talker.create_client(Trigger, 'loop_test/trigger')

    def talk():
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        client.wait_for_service(timeout_sec=20.0)
        client.call_async(Trigger.Request())
        for k in range(200):
            pub.publish(Int32(data=k))
    thread = threading.Thread(target=talk, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20.0

    def check():
        if len(got) == 200 and answered:
            raise _Stop
        assert time.monotonic() < deadline, f'{len(got)} messages, service {answered}'
    try:
        with pytest.raises(_Stop):
            spin_loop([node], tick=LoopTick(0.01, check))
    finally:
        thread.join(timeout=30.0)
        talker.destroy_node()
        node.destroy_node()
    assert got == sorted(got) and len(got) == 200 and got[-1] == 199
    assert answered == [True]             # the executor was serviced between messages


class _SteppedClock:
    """
    Stand-in for ``time.monotonic`` in msbs_ros_common.loop: time moves only when read.

    Every reading advances it by ``step`` [s] (the cost of one pass of the loop), and
    :meth:`spend` advances it by a callback's duration, so the tick schedule depends on the
    loop's logic alone, not on how loaded the machine is.
    """

    def __init__(self, step):
        self.now = 1000.0
        self.step = step

    def monotonic(self):
        self.now += self.step
        return self.now

    def spend(self, seconds):
        self.now += seconds


class _IdleExecutor:
    """
    Stand-in for the events executor of a node with nothing to deliver: every wait returns at once.

    The real executor would block for the wait's timeout, which the :class:`_SteppedClock` does
    not see (it moves only when read): under that clock both give the loop the same schedule,
    this one without spending the waits' wall time.
    """

    def __init__(self, context):
        self.context = context
        self.waits = 0

    def add_node(self, node):
        """Nothing to serve."""

    def remove_node(self, node):
        """Nothing to serve."""

    def spin_once(self, timeout_sec=None):
        """Deliver nothing, at once."""
        self.waits += 1

    def shutdown(self, timeout_sec=None):
        """Nothing to stop."""


def test_a_late_tick_is_made_up_by_one_call_per_elapsed_period(context, monkeypatch):
    import msbs_ros_common.loop as loop_module
    clock = _SteppedClock(step=1e-4)
    monkeypatch.setattr(loop_module, 'time', clock)
    monkeypatch.setattr(loop_module, 'EventsExecutor', _IdleExecutor)
    node = Node('loop_ticks', context=context)
    node.create_subscription(Int32, 'loop_test/unused', lambda msg: None, LOOP_QOS)
    period = 0.01
    start = clock.now
    calls = []
    real_deadline = time.monotonic() + 30.0        # bound on the wall-clock time of the test

    def on_tick():
        calls.append(clock.now)
        if len(calls) == 10:
            clock.spend(0.055)                     # miss the next five 10 ms deadlines
        assert time.monotonic() < real_deadline, f'{len(calls)} ticks in 30 s'
        if clock.now - start >= 0.5:
            raise _Stop
    tick = LoopTick(period, on_tick)
    try:
        with pytest.raises(_Stop):
            spin_loop([node], tick=tick)
    finally:
        node.destroy_node()
    # deadlines +10 ... +50 ms fall inside the 55 ms: the one due at +10 is served when the
    # loop regains control, four make-up calls follow back to back (late by more than a
    # period: +20 ... +50), then the schedule resumes on its grid
    assert tick.late_ticks == 4
    gaps = np.diff(calls)
    assert np.sum(gaps < 0.1 * period) == 4
    on_grid = (np.asarray(calls[15:]) - start) / period
    assert np.abs(on_grid - np.round(on_grid)).max() < 0.1
    # and over the whole run there is one call per elapsed period
    assert len(calls) == int((calls[-1] - start) / period)


@pytest.mark.parametrize('with_tick', [False, True])
def test_a_context_shut_down_from_a_callback_ends_the_loop_without_an_error(context, with_tick):
    # the context is looked at once per WAKE_PERIOD: a shutdown between two looks surfaces as
    # ExternalShutdownException from the executor, which the loop takes as its end
    node = Node('loop_shutdown', context=context)
    calls = []

    def shut_down():
        calls.append(time.monotonic())
        if len(calls) == 3:
            rclpy.shutdown(context=context)
    node.create_timer(0.01, shut_down)
    tick = LoopTick(0.001, lambda: None) if with_tick else None
    started = time.monotonic()
    spin_loop([node], tick=tick)                # returns; raises nothing
    assert len(calls) == 3
    assert not context.ok()
    assert time.monotonic() - started < 5.0

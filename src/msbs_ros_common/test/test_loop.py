"""spin_loop delivers the loop input in order, services the executor, and keeps tick deadlines."""

import os
import threading
import time

from msbs_core.environment import apply_ros_defaults
import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from msbs_ros_common.loop import LoopInput, LoopTick, spin_loop
from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS, RECORDER_QOS

DOMAIN_ID = 160 + os.getpid() % 20


class _Stop(Exception):
    """Ends spin_loop from a callback."""


@pytest.fixture
def context():
    apply_ros_defaults()                   # discovery confined to this host
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.try_shutdown(context=ctx)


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
    loop_input = LoopInput(node, Int32, 'loop_test/data', on_message, RECORDER_QOS)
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
            spin_loop(node, [loop_input], tick=LoopTick(0.01, check))
    finally:
        thread.join(timeout=30.0)
        loop_input.destroy()
        talker.destroy_node()
        node.destroy_node()
    assert got == sorted(got) and len(got) == 200 and got[-1] == 199
    assert answered == [True]             # the executor was serviced between messages


def test_a_late_tick_is_made_up_by_one_call_per_elapsed_period(context):
    node = Node('loop_ticks', context=context)
    loop_input = LoopInput(node, Int32, 'loop_test/unused', lambda msg: None, LOOP_QOS)
    calls = []
    start = time.monotonic()

    def on_tick():
        calls.append(time.monotonic())
        if len(calls) == 10:
            time.sleep(0.055)             # miss five 10 ms deadlines once
        if time.monotonic() - start >= 0.5:
            raise _Stop
    tick = LoopTick(0.01, on_tick)
    try:
        with pytest.raises(_Stop):
            spin_loop(node, [loop_input], tick=tick)
    finally:
        loop_input.destroy()
        node.destroy_node()
    elapsed = calls[-1] - start
    assert tick.late_ticks >= 4
    assert abs(len(calls) - elapsed / 0.01) <= 2    # simulated periods keep pace with time

"""The relay floor of benchmarks/relay_floor.py: what its relays publish, and its windows."""

import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))

from relay_floor import filled, RelayFloor, RELAY_TOPICS  # noqa: E402

MEASUREMENT = 'msbs_interfaces/msg/Measurement'
#: Each relay's messages of one step in the order the node it stands for publishes them, as
#: (topic index in its record tap, type): the plant node publishes the measurement first.
STEP_ORDER = {
    'plant': ((1, MEASUREMENT), (0, 'rosgraph_msgs/msg/Clock'),
              (2, 'msbs_interfaces/msg/PlantTruth')),
    'sensor': ((0, MEASUREMENT),),
    'controller': ((0, 'msbs_interfaces/msg/VoltageCommand'),
                   (1, 'msbs_interfaces/msg/ControllerStatus')),
}


def test_each_relay_records_the_topics_of_the_node_it_stands_for():
    from msbs_controller_node.controller_node import TAPPED_TOPICS as CONTROLLER_TOPICS
    from msbs_plant_node.plant_node import TAPPED_TOPICS as PLANT_TOPICS
    from msbs_sensor_node.sensor_node import OUTPUT_TOPIC
    assert RELAY_TOPICS == {'plant': PLANT_TOPICS, 'sensor': (OUTPUT_TOPIC,),
                            'controller': CONTROLLER_TOPICS}


def test_a_filled_record_holds_the_values_given_and_zeros_elsewhere():
    from msbs_ros_common.wire import installed
    messages = installed()
    typename = 'msbs_interfaces/msg/ControllerStatus'
    record = filled(messages, typename, strategy='pid', errors=(0.5, -0.5))
    layout = messages.layout(typename)
    assert layout.unpack(layout.pack(record)) == record
    assert (record.strategy, record.errors, record.error_names) == ('pid', (0.5, -0.5), ())
    assert record.state_estimate == (0.0,) * 6            # float64[6]
    assert record.header.stamp.sec == 0 and record.header.frame_id == ''
    assert record.measurement_valid is False and record.step == 0


def _steps_in_tap(relay, batches, messages, dt):
    """Return the step of each group of ``relay``'s tapped messages, in order."""
    from msbs_bringup.recorder_node import tapped_messages
    read_batch = messages.layout('msbs_interfaces/msg/RecordBatch').unpacker()
    order = STEP_ORDER[relay]
    taken = []
    for data in batches:
        batch = read_batch(data)
        assert batch.topic_names == tuple('/' + topic.lstrip('/')
                                          for topic in RELAY_TOPICS[relay])
        taken.extend(tapped_messages(batch))
    assert len(taken) % len(order) == 0
    steps = []
    for start in range(0, len(taken), len(order)):
        group = []
        for (index, raw), (expected_index, typename) in zip(taken[start:start + len(order)],
                                                            order):
            assert index == expected_index
            record = messages.layout(typename).unpack(bytes(raw))
            if typename == 'rosgraph_msgs/msg/Clock':
                group.append(round((record.clock.sec + record.clock.nanosec * 1e-9) / dt))
            else:
                group.append(record.step)
        assert len(set(group)) == 1                        # one step's messages together
        steps.append(group[0])
    return steps


def _once_each(steps):
    """Return ``steps`` without consecutive repeats (the plant end offers a step again)."""
    return [s for i, s in enumerate(steps) if i == 0 or s != steps[i - 1]]


def test_the_composed_floor_publishes_each_step_on_its_topics_and_in_its_record_taps(
        ros_domain_id):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from msbs_interfaces.msg import ControllerStatus, PlantTruth, RecordBatch
    from msbs_ros_common.qos import RECORDER_QOS
    from msbs_ros_common.wire import installed
    messages = installed()
    steps, dt, record_batch = 60, 0.5e-3, 7
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = rclpy.create_node('floor_reader', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received = {name: [] for name in ('truth', 'status', *RELAY_TOPICS)}
    subscriptions = [
        node.create_subscription(PlantTruth, 'msbs/plant/truth', received['truth'].append,
                                 RECORDER_QOS, raw=True),
        node.create_subscription(ControllerStatus, 'msbs/controller/status',
                                 received['status'].append, RECORDER_QOS, raw=True)]
    subscriptions += [node.create_subscription(RecordBatch, f'msbs/record/relay_{relay}',
                                               received[relay].append, RECORDER_QOS, raw=True)
                      for relay in RELAY_TOPICS]
    spinning = True

    def spin():
        while spinning:
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        with RelayFloor(domain_id=ros_domain_id, composed=True, record_batch=record_batch,
                        dt=dt) as floor:
            deadline = time.monotonic() + 30.0
            while any(s.get_publisher_count() < 1 for s in subscriptions):
                assert time.monotonic() < deadline, 'the reader did not match the floor'
                time.sleep(0.05)
            time.sleep(0.5)
            floor.run(steps, warmup=0)          # steps 0 ... steps
            # a second window fills the taps past the first one's last step
            floor.run(2 * record_batch, warmup=0)
            first_window = list(range(steps + 1))
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not all(
                    _once_each(_steps_in_tap(relay, list(received[relay]), messages, dt))
                    [:steps + 1] == first_window for relay in RELAY_TOPICS):
                time.sleep(0.1)
    finally:
        spinning = False
        thread.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    for relay in RELAY_TOPICS:
        assert _once_each(_steps_in_tap(relay, received[relay], messages, dt))[:steps + 1] \
            == first_window, relay
    # truth and status also went out on their own topics, every step
    for name, typename in (('truth', 'msbs_interfaces/msg/PlantTruth'),
                           ('status', 'msbs_interfaces/msg/ControllerStatus')):
        read = messages.layout(typename).unpacker()
        assert set(first_window) <= {read(data).step for data in received[name]}, name


def test_a_floor_run_in_windows_times_each_window_and_goes_on_from_the_last_step(
        ros_domain_id):
    steps, warmup, dt = 300, 50, 0.5e-3
    with RelayFloor(domain_id=ros_domain_id, composed=True, with_tap=True, record_batch=20,
                    dt=dt) as floor:
        windows = []
        for _ in range(2):
            windows.append(floor.run(steps, warmup=warmup))
            # the loop rests at the step after the window's last answered one
            assert floor.next_step == len(windows) * (warmup + steps + 1)
    for window in windows:
        assert window['steps'] == steps
        assert 0.0 < window['p50_s'] <= window['p99_s'] <= window['max_s']
        assert window['real_time_factor'] == dt / window['wall_per_step_s']

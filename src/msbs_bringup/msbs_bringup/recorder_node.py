"""
Recorder node: write every topic of the msbs graph to a rosbag2 MCAP bag with provenance.

The per-step messages of the graph reach the recorder one way: the loop nodes' record taps
(``tap_topics``, ``msbs_interfaces/RecordBatch``: the CDR bytes of the messages a node
published on its recorded topics, several steps per message; :mod:`msbs_ros_common.record_tap`).
The recorder writes each message of a tap to the bag under its own topic and type, with the
stamp of that topic, unchanged; it subscribes to ``/parameter_events`` itself. Subscriptions
take serialized (raw) messages, one at a time in arrival order (the events executor of
:func:`msbs_ros_common.loop.spin_loop`); at a stop, what is still queued is taken before the
bag closes (``settle``). CDR is read with the wire layer (:mod:`msbs_ros_common.wire`): the
stamps, the taps and the controller status, from the installed definitions.

The writers its subscriptions have matched on their own side go out on
``recorder_node/matched_writers`` (:mod:`msbs_ros_common.matched_writers`): a loop node
started with ``wait_for_reader: /recorder_node`` publishes nothing before its writers are in
that set, so the recorder takes the messages of different writers in the order they were
published from the first step on.

Bag timestamps are simulated time: ``header.stamp`` for the project's messages, the ``clock``
field for ``/clock``, and for ``/parameter_events`` the last ``/clock`` value taken before the
event (see docs/recording.md).

A bag the file system refuses to write (a full disk, a quota, an I/O error) ends the recording:
the recorder stores nothing more, closes the bag in the room of the reserve it holds
(:class:`msbs_bringup.bag_io.BagRecorder`), logs one error naming the bag, the cause and what
the bag holds, and exits with status 1. The loop nodes step on without it.

"""

from datetime import datetime
import importlib
import json
from pathlib import Path
import shutil
import signal
import sys

from msbs_bringup.bag_io import BagRecorder, BagWriteError, TAP_TOPICS, timeline_json, TOPICS
from msbs_bringup.provenance import git_commit_of
from msbs_bringup.timeline import StrategyTimeline
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from msbs_interfaces.msg import RecordBatch
from msbs_ros_common.affinity import declare_cpu_affinity
from msbs_ros_common.matched_writers import MatchedWriters
from msbs_ros_common.node_main import run_node
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import RECORDER_QOS
from msbs_ros_common.record_tap import RECORD_BATCH
from msbs_ros_common.shutdown import StopRequest
from msbs_ros_common.stamps import time_to_ns
from msbs_ros_common.wire import installed, MessageSet
from rclpy.node import Node
from rclpy.qos import qos_profile_parameter_events

__all__ = ['GRAPH_QOS', 'RecordBatchError', 'RecorderNode', 'RecordingComplete',
           'RecordingFailed', 'git_commit_of', 'main', 'tapped_messages']

#: QoS of every graph topic (msbs_ros_common.qos): reliable, transient local, keeping the
#: publishers' whole history depth, so a late match or a slow recorder loses nothing.
GRAPH_QOS = RECORDER_QOS

_STATUS_TYPE = 'msbs_interfaces/msg/ControllerStatus'


class RecordingComplete(Exception):
    """Raised from a callback when ``stop_after_steps`` steps have been recorded."""


class RecordingFailed(Exception):
    """
    Raised from a callback when the bag could not be written, to stop the recorder.

    Only where the process has no :class:`msbs_ros_common.shutdown.StopRequest` (the recorder
    outside :func:`main`); with one the recorder asks it to stop (``_end_on_write_failure``).
    """


class RecordBatchError(ValueError):
    """A RecordBatch whose offsets or topic indices do not fit its data."""


def tapped_messages(batch):
    """
    Return ``(topic index, bytes)`` of each message of a RecordBatch record, in order.

    Raises
    ------
    RecordBatchError
        ``ends`` not increasing, past the data, of another count than ``topic_index``, or a
        topic index past ``topic_names``.

    """
    data, ends, index = memoryview(batch.data), batch.ends, batch.topic_index
    if len(ends) != len(index) or (ends and ends[-1] > len(data)) \
            or any(i >= len(batch.topic_names) for i in index):
        raise RecordBatchError('RecordBatch offsets or topic indices do not fit its data')
    messages, start = [], 0
    for topic, end in zip(index, ends):
        if end < start:
            raise RecordBatchError('RecordBatch ends are not increasing')
        messages.append((topic, data[start:end]))
        start = end
    return messages


def _msg_class(msgtype: str):
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class RecorderNode(Node):
    """Record the graph's topics to one bag; close it with provenance on shutdown."""

    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self._declare_parameters()
        scenario = self.get_parameter('scenario').value
        output_dir = self.get_parameter('output_dir').value
        if not output_dir:
            output_dir = str(Path('bags') / '{}_{}'.format(
                scenario or 'run', datetime.now().strftime('%Y%m%d_%H%M%S')))
        self._output = Path(output_dir)
        #: the BagWriteError that ended the recording (set by close_bag), None without
        self.write_failure = None
        self._stop_after = int(self.get_parameter('stop_after_steps').value)
        msg_dir = self.get_parameter('msg_dir').value
        messages = MessageSet(msg_dir) if msg_dir else installed()
        self._typestore = messages.typestore

        topics = {self.resolve_topic_name(spec.name): spec for spec in TOPICS}
        window_ns = int(round(self.get_parameter('reorder_window').value * 1e9))
        self._bag = BagRecorder(self._output, self._typestore, topics,
                                reorder_window_ns=window_ns)
        self._timeline = StrategyTimeline()
        self._sim_now_ns = 0
        self._step_topics = [name for name, spec in topics.items()
                             if spec.qos == 'graph']
        self._write_provenance(scenario)

        self._last_raw = {}
        self.repeats_dropped = 0
        self.unknown_tapped = 0
        # the bag stamp of each topic's messages, read from their bytes (wire layouts)
        self._stamp_of = {name: messages.layout(spec.msgtype).stamp_reader()
                          for name, spec in topics.items() if spec.stamp != 'receive'}
        self._read_status = messages.layout(_STATUS_TYPE).unpacker()
        self._read_batch = messages.layout(RECORD_BATCH).unpacker()
        for name, spec in topics.items():
            if spec.qos == 'parameter_events':
                self.create_subscription(_msg_class(spec.msgtype), name,
                                         self._make_callback(name, spec),
                                         qos_profile_parameter_events, raw=True)
        take = self._make_tap_callback(topics)
        for name in self.get_parameter('tap_topics').value:
            self.create_subscription(RecordBatch, name, take, GRAPH_QOS, raw=True)
        # the writers its subscriptions have matched, for the loop nodes' wait_for_reader
        self.matched_writers = MatchedWriters(self)
        self.get_logger().info(
            f'recording {len(topics)} topics (from the record taps) to {self._output} '
            '(MCAP, metadata v9)')

    def _declare_parameters(self):
        def text(description):
            return ParameterDescriptor(description=description, read_only=True)

        self.declare_parameter('scenario', '', text('scenario name stored in the bag'))
        self.declare_parameter(
            'seed', 0, ParameterDescriptor(
                description='random seed of the run, stored in the bag [-]', read_only=True,
                integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)]))
        self.declare_parameter(
            'git_commit', '', text('commit of the code; empty: git rev-parse HEAD of the '
                                   'current directory, else "unknown"'))
        self.declare_parameter(
            'params_file', '', text('parameter YAML of the run; copied into the bag '
                                    'directory as params.yaml'))
        self.declare_parameter(
            'output_dir', '', text('bag directory to create (must not exist); empty: '
                                   'bags/<scenario>_<date>_<time>'))
        self.declare_parameter(
            'segments', '', text('segment plan of the run as JSON (list of {label, strategy, '
                                 'start [s], duration [s], reset}); stored in the bag'))
        self.declare_parameter(
            'msg_dir', '', text('directory of the msbs_interfaces .msg files; empty: '
                                'share/msbs_interfaces/msg of the installed package'))
        self.declare_parameter(
            'stop_after_steps', 0, ParameterDescriptor(
                description='close the bag and exit once every graph topic has this many '
                            'messages; 0 = record until SIGINT/SIGTERM [-]', read_only=True,
                integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)]))
        self.declare_parameter(
            'reorder_window', 0.05, ParameterDescriptor(
                description='messages are written once older than the newest stamp minus '
                            'this window, so the bag is in time order [s]', read_only=True,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)]))
        self.declare_parameter(
            'tap_topics', list(TAP_TOPICS), ParameterDescriptor(
                description='the record taps to read (RecordBatch, the loop nodes\' '
                            'msbs/record/<node name>): every per-step message of the graph '
                            'reaches the bag through them', read_only=True))
        declare_realtime_priority(self)
        declare_cpu_affinity(self)

    def _validate_parameters(self, parameters):
        for param in parameters:
            if param.name == 'params_file' and param.value:
                if not Path(param.value).is_file():
                    return SetParametersResult(
                        successful=False, reason=f'params_file {param.value!r} not found')
            if param.name == 'output_dir' and param.value and Path(param.value).exists():
                return SetParametersResult(
                    successful=False, reason=f'output_dir {param.value!r} exists already')
        return SetParametersResult(successful=True)

    def _write_provenance(self, scenario):
        commit = self.get_parameter('git_commit').value or git_commit_of(Path.cwd())
        params_file = self.get_parameter('params_file').value
        self._bag.set_custom_data('scenario', scenario)
        self._bag.set_custom_data('git_commit', commit)
        self._bag.set_custom_data('seed', str(self.get_parameter('seed').value))
        self._bag.set_custom_data('params_file', params_file)
        if params_file:
            shutil.copyfile(params_file, self._output / 'params.yaml')
            self._bag.set_custom_data('params_copy', 'params.yaml')
        segments = self.get_parameter('segments').value
        if segments:
            self._bag.set_custom_data('segments', segments)
        self._bag.set_custom_data('recorder_started', datetime.now().isoformat())

    def _entry(self, topic, spec, data):
        """
        Return (topic, bag stamp, data) of one message taken, None for a repeat.

        Taken from ``topic`` (or from a tap, for that topic); a status updates the timeline.
        """
        if self._is_repeat(topic, data):
            return None
        kind = spec.stamp
        if kind == 'receive':
            stamp = self._sim_now_ns
        else:
            stamp = self._stamp_of[topic](data)
            if kind == 'clock' and stamp > self._sim_now_ns:
                self._sim_now_ns = stamp
        if spec.msgtype == _STATUS_TYPE:
            self._take_status(data)
        return topic, stamp, data

    def _make_callback(self, topic, spec):
        def callback(data):
            entry = self._entry(topic, spec, data)
            if entry is not None:
                self._store(entry)
            self._check_complete()
        return callback

    def _make_tap_callback(self, topics):
        specs_of = {}               # a tap's topic names -> (name, spec or None) per index

        def callback(data):
            batch = self._read_batch(data)
            names = batch.topic_names
            messages = tapped_messages(batch)
            specs = specs_of.get(names)
            if specs is None:
                specs = specs_of[names] = tuple((name, topics.get(name)) for name in names)
            entries = []
            for index, raw in messages:
                topic, spec = specs[index]
                if spec is None:
                    self._unknown(topic)
                    continue
                entry = self._entry(topic, spec, bytes(raw))
                if entry is not None:
                    entries.append(entry)
            self._store(*entries)           # one look at the reorder window per batch
            self._check_complete()
        return callback

    def _store(self, *entries):
        """Queue ``(topic, stamp, data)`` entries in the bag; end there if it cannot be written."""
        if self._bag is None:
            return                      # ended by a failed write
        try:
            self._bag.add_many(entries)
        except BagWriteError as error:
            self._end_on_write_failure(error)

    def _end_on_write_failure(self, error):
        """
        End the bag now (one error logged, :meth:`close_bag`), then stop the process.

        The stop is the one SIGTERM asks for: the process's StopRequest ends the serving loop
        after this callback. An exception out of a callback would do it too, but the events
        executor logs every such exception as FATAL with its traceback.
        """
        self.close_bag()
        handler = signal.getsignal(signal.SIGTERM)
        if not isinstance(getattr(handler, '__self__', None), StopRequest):
            raise RecordingFailed(str(error)) from error
        signal.raise_signal(signal.SIGTERM)

    def _unknown(self, topic):
        if not self.unknown_tapped:
            self.get_logger().warning(f'a record tap holds {topic}, not a recorded topic')
        self.unknown_tapped += 1

    def _is_repeat(self, topic, raw) -> bool:
        # A lockstep plant re-publishes the step it waits on (start-up, restart of the loop
        # nodes at a segment boundary): a byte-identical repeat of the previous message of a
        # topic carries nothing new and is not recorded again.
        if raw == self._last_raw.get(topic):
            self.repeats_dropped += 1
            return True
        self._last_raw[topic] = raw
        return False

    def _check_complete(self):
        if self._stop_after and self._bag is not None and self._recorded_all_steps():
            raise RecordingComplete(f'{self._stop_after} steps recorded')

    def settle(self) -> int:
        """Return the number of messages taken so far (the stop takes the rest first)."""
        if self._bag is None:
            return 0
        return sum(self._bag.received.values()) + self.repeats_dropped

    def _take_status(self, data):
        status = self._read_status(data)
        stamp = status.header.stamp
        if self._timeline.update(stamp_ns=time_to_ns(stamp.sec, stamp.nanosec),
                                 step=status.step, strategy=status.strategy,
                                 previous_strategy=status.previous_strategy,
                                 switch_count=status.switch_count):
            self.get_logger().info(f'strategy {status.strategy!r} from step {status.step}')

    def _recorded_all_steps(self):
        counts = self._bag.received
        return all(counts[name] >= self._stop_after for name in self._step_topics)

    def counts(self):
        """Return the number of messages received per resolved topic name."""
        return self._bag.counts()

    def close_bag(self):
        """
        Store the strategy timeline and counts, close the bag and print the counts.

        After a failed write (:class:`msbs_bringup.bag_io.BagWriteError`, during the recording
        or in this close) the bag is ended in the room of its reserve and one error is logged:
        the bag, the cause and what the bag holds (:attr:`write_failure` is set).
        """
        if self._bag is None:
            return
        bag, self._bag = self._bag, None
        bag.set_custom_data('strategy_timeline', timeline_json(self._timeline.as_dicts()))
        bag.set_custom_data('message_counts', json.dumps(bag.counts(), sort_keys=True))
        bag.set_custom_data('repeats_dropped', str(self.repeats_dropped))
        try:
            bag.close()
        except BagWriteError:
            pass                        # bag.failure, reported below
        if bag.failure is not None:
            self.write_failure = bag.failure
            self.get_logger().error(bag.failure_report())
            return
        print(f'recorder: closed {bag.path}', flush=True)
        for name, count in bag.counts().items():
            print(f'recorder: {name}: {count} messages', flush=True)
        if bag.late_messages:
            print(f'recorder: {bag.late_messages} messages later than the reorder window',
                  flush=True)

    def destroy_node(self):
        """Close the bag, destroy the node."""
        self.close_bag()
        return super().destroy_node()


def main(args=None):
    """
    Run the recorder until SIGINT/SIGTERM or ``stop_after_steps``; close the bag.

    Returns 1 when the bag could not be written (a full disk: the recorder stops and ends the
    bag, :meth:`RecorderNode.close_bag`; at start: one fatal line), else the code of
    :func:`msbs_ros_common.node_main.run_node`.
    """
    recorders = []

    def recorder():
        node = RecorderNode()
        recorders.append(node)
        return node

    code = run_node(recorder, args, name='recorder_node',
                    stop_on=(RecordingComplete, RecordingFailed), fatal=(BagWriteError,))
    if recorders and recorders[0].write_failure is not None:
        return 1
    return code


if __name__ == '__main__':
    sys.exit(main())

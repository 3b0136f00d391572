"""
QoS profiles of the msbs graph topics (docs/qos.md); the gate holding output for the recorder.

Publishers are reliable and volatile, with a history of ``PUBLISHER_DEPTH`` messages: a reader
that falls behind under load (the recorder, a process of its own) is re-sent what it missed
from that history, so nothing is lost, but a reader that joins late gets no history: ``ros2
topic echo`` (which adopts the durability the publishers offer) starts at the current step. The
recorder's subscriptions are reliable and volatile with the same depth. The loop's own
subscriptions are reliable and volatile with ``LOOP_DEPTH``.

Since no history is replayed, a recording must not begin before the recorder reads every
topic: a node whose ``wait_for_reader`` parameter names a node (the recorder, ``/recorder_node``)
publishes nothing until that node's subscriptions to every topic it publishes (or to its record
tap, :mod:`msbs_ros_common.record_tap`), and to the node's ``/parameter_events``, are discovered
and matched on both sides: the node's writers matched with them, and the reader's announcement
of them matched on its own side (:mod:`msbs_ros_common.matched_writers`; :class:`ReaderGate`).
The lockstep plant offers its first step again every ``republish_period`` meanwhile.
"""

from msbs_ros_common.environment import LOOP_DEPTH, PUBLISHER_DEPTH
from msbs_ros_common.matched_writers import (
    MATCHED_WRITERS_QOS, matched_writers_topic, own_writer_gids)
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['LOOP_QOS', 'PUBLISHER_QOS', 'READER_PARAMETER', 'RECORDER_QOS', 'ReaderGate',
           'declare_wait_for_reader']

PUBLISHER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST, depth=PUBLISHER_DEPTH,
                           durability=DurabilityPolicy.VOLATILE)
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=LOOP_DEPTH, durability=DurabilityPolicy.VOLATILE)
RECORDER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, depth=PUBLISHER_DEPTH,
                          durability=DurabilityPolicy.VOLATILE)

#: Name of the parameter naming the node that must read every topic before the first message.
READER_PARAMETER = 'wait_for_reader'
#: The topic of every node's parameter events (rclpy's own publisher of each node).
PARAMETER_EVENTS = '/parameter_events'


def declare_wait_for_reader(node) -> None:
    """Declare the read-only string parameter ``wait_for_reader`` (default '': no wait)."""
    node.declare_parameter(READER_PARAMETER, '', ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description='fully qualified name of a node (the recorder: /recorder_node) that must '
                    'read every topic this node publishes, and announce this node\'s writers '
                    'matched on <name>/matched_writers, before it publishes anything; '
                    'empty: publish at once'))


def _full_name(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


class ReaderGate:
    """
    True once the node named by ``wait_for_reader`` reads every message of ``publishers``.

    "Reads" means: a subscription of that node is on each topic of ``publishers``, or on the
    topic of ``tap`` (the node's :class:`msbs_ros_common.record_tap.RecordTap`, which carries
    the same messages: a recorder reading the taps), and on ``/parameter_events`` (which no
    tap carries: the events of the node's parameter changes, volatile like every topic, are
    lost to a reader not yet matched), every publisher (the tap's and the node's
    parameter events' too) is matched with every subscription in the graph on its topic, and
    the reader has matched, on its own side, each of the node's writers on the topics it
    reads: they are in the reader's latest ``MatchedWriters`` message
    (:mod:`msbs_ros_common.matched_writers`; a message the reader takes before it has
    matched the writer is delayed behind the messages of other writers). Once true it stays
    true.

    Parameters
    ----------
    node : rclpy.node.Node
        The publishing node (it has declared ``wait_for_reader``).
    publishers : sequence of rclpy.publisher.Publisher
        The node's publishers whose messages the reader must not miss.
    tap : msbs_ros_common.record_tap.RecordTap, optional
        The node's record tap (None: it has none).

    """

    def __init__(self, node, publishers, tap=None):
        from msbs_interfaces.msg import MatchedWriters
        self._node = node
        self._publishers = list(publishers)
        self._tap = tap.publisher if tap is not None else None
        # rclpy's publisher of the node's parameter events (absent when the node was made
        # with start_parameter_services=False)
        self._events = next((publisher for publisher in node.publishers
                             if publisher.topic_name == PARAMETER_EVENTS), None)
        reader = node.get_parameter(READER_PARAMETER).value
        self.reader = _full_name(*reader.rsplit('/', 1)) if reader else ''
        self._open = not self.reader
        self._logged = False
        self._reader_matched = frozenset()      # GIDs of the writers the reader matched
        self._own_gids = {}                     # topic -> GIDs of the node's writers on it
        if not self._open:
            node.create_subscription(MatchedWriters, matched_writers_topic(self.reader),
                                     self._on_matched, MATCHED_WRITERS_QOS)

    def _on_matched(self, message):
        self._reader_matched = frozenset(message.gids)

    def _matched_by_reader(self, publishers) -> bool:
        """Return whether the reader announced each of the node's writers of ``publishers``."""
        for publisher in publishers:
            topic = publisher.topic_name
            own = self._own_gids.get(topic)
            if not own:                 # a writer's GID is its own for its life: read once
                own = self._own_gids[topic] = own_writer_gids(self._node, topic)
            if not own or not own <= self._reader_matched:
                return False
        return True

    def _subscriptions(self, publisher):
        """Return (the reader subscribes, every subscription is matched) for one topic."""
        infos = self._node.get_subscriptions_info_by_topic(publisher.topic_name)
        reads = any(_full_name(info.node_namespace, info.node_name) == self.reader
                    for info in infos)
        return reads, publisher.get_subscription_count() >= len(infos)

    def __bool__(self) -> bool:
        """Return True once the reader reads every topic (always, without a reader)."""
        if self._open:
            return True
        events = [self._events] if self._events is not None else []
        publishers = self._publishers + ([self._tap] if self._tap is not None else []) + events
        seen = {publisher.topic_name: self._subscriptions(publisher)
                for publisher in publishers}
        matched = all(every for _, every in seen.values())
        per_step = all(seen[publisher.topic_name][0] for publisher in self._publishers)
        tapped = self._tap is not None and seen[self._tap.topic_name][0]
        changes = all(seen[publisher.topic_name][0] for publisher in events)
        read = (self._publishers if per_step else [self._tap]) + events
        if not (matched and (per_step or tapped) and changes
                and self._matched_by_reader(read)):
            if not self._logged:
                waited = ', '.join(publisher.topic_name for publisher in self._publishers)
                if self._tap is not None:
                    waited = f'{self._tap.topic_name} (or {waited})'
                if events:
                    waited = f'{waited} and {PARAMETER_EVENTS}'
                self._node.get_logger().info(
                    f'waiting for {self.reader} to read {waited} and to announce those '
                    f'writers matched on {matched_writers_topic(self.reader)}')
                self._logged = True
            return False
        self._open = True
        if self._logged:
            self._node.get_logger().info(f'{self.reader} reads every topic: publishing')
        return True

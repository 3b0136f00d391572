"""
The writers a reader has matched on its own side, announced to the nodes that wait for it.

A reliable writer that has matched a reader (what ``Publisher.get_subscription_count``
counts, on the writer's side) keeps every later message for it until it is acknowledged. The
reader takes them only once it has matched the writer on its own side as well: a message that
arrives before is sent again when the reader asks for it, and a message of another writer that
the reader had matched already overtakes it. The recorder stamps ``/parameter_events`` with the
last ``/clock`` it took (docs/recording.md), so at the start of a run a parameter event could be
stamped as if it came before or long after the step it followed.

On its own side a subscription counts the writers it has matched
(``Subscription.get_publisher_count``); when that count equals the writers on its topic in the
reader's graph that its QoS can match (a best-effort ``/clock`` writer never matches the
recorder's reliable subscription), every one of them is matched. :class:`MatchedWriters` (the
recorder's) publishes the endpoint GIDs of those writers on ``<reader>/matched_writers``
(``MatchedWriters``, :data:`MATCHED_WRITERS_QOS`) whenever the set changes. A node that waits
for that reader (:class:`msbs_ros_common.qos.ReaderGate`) publishes nothing before each of its
writers that the reader reads is in it.
"""

from msbs_ros_common.loop import steady_clock
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, qos_check_compatible, QoSCompatibility, QoSProfile,
    ReliabilityPolicy)

__all__ = ['FULL_REFRESH_PERIOD', 'MATCHED_WRITERS_QOS', 'MatchedWriters', 'UPDATE_PERIOD',
           'gid_text', 'matched_writers_topic', 'own_writer_gids']

#: QoS of ``<reader>/matched_writers``: the latest set, also for a node that starts later.
MATCHED_WRITERS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 history=HistoryPolicy.KEEP_LAST, depth=1)
#: How often the reader looks at its subscriptions' matched writers [s] (steady clock).
UPDATE_PERIOD = 0.01
#: How often it reads the writers of every topic again although no count changed [s]: a writer
#: that went away and one that came within one update leave the counts as they were.
FULL_REFRESH_PERIOD = 0.5


def matched_writers_topic(reader: str) -> str:
    """Return the topic of the writers matched by ``reader`` (a fully qualified node name)."""
    return f'{reader.rstrip("/")}/matched_writers'


def gid_text(info) -> str:
    """Return the endpoint GID of a ``TopicEndpointInfo`` as lowercase hexadecimal."""
    return bytes(info.endpoint_gid).hex()


def own_writer_gids(node, topic: str) -> set:
    """Return the GIDs of ``node``'s writers on ``topic`` (fully qualified) in its graph."""
    namespace, name = node.get_namespace(), node.get_name()
    return {gid_text(info) for info in node.get_publishers_info_by_topic(topic)
            if info.node_name == name and info.node_namespace == namespace}


class MatchedWriters:
    """
    Publish the writers that ``node``'s subscriptions have matched on their own side.

    Every :data:`UPDATE_PERIOD` it compares, per subscription, the writers it has matched with
    the writers on its topic in the graph; where either count changed (and for every
    subscription every :data:`FULL_REFRESH_PERIOD`), it reads that topic's writers again. A
    topic's writers are matched when the count of matched ones equals that of those its QoS can
    match; while they are not, those of its writers found matched
    before stay in the set (a matched writer stays matched until it leaves). The set goes out on
    :func:`matched_writers_topic` of the node when it changes.

    Parameters
    ----------
    node : rclpy.node.Node
        The reader (the recorder), its subscriptions made.

    """

    def __init__(self, node):
        from msbs_interfaces.msg import MatchedWriters as MatchedWritersMessage
        self._node = node
        self._message = MatchedWritersMessage
        self.publisher = node.create_publisher(
            MatchedWritersMessage, matched_writers_topic(node.get_fully_qualified_name()),
            MATCHED_WRITERS_QOS)
        self._counts = {}                   # subscription -> (writers in the graph, matched)
        self._gids = {}                     # subscription -> GIDs of its matched writers
        self.announced = None
        self._updates = 0
        self._refresh_every = max(1, round(FULL_REFRESH_PERIOD / UPDATE_PERIOD))
        node.create_timer(UPDATE_PERIOD, self.update, clock=steady_clock())

    def update(self) -> None:
        """Look at every subscription's writers; publish the set when it changed."""
        node = self._node
        refresh = self._updates % self._refresh_every == 0
        self._updates += 1
        subscriptions = list(node.subscriptions)
        for subscription in subscriptions:
            topic = subscription.topic_name
            counts = (node.count_publishers(topic), subscription.get_publisher_count())
            if not refresh and self._counts.get(subscription) == counts:
                continue
            self._counts[subscription] = counts
            qos = subscription.qos_profile
            writers = {gid_text(info) for info in node.get_publishers_info_by_topic(topic)
                       if qos_check_compatible(info.qos_profile, qos)[0]
                       != QoSCompatibility.ERROR}
            if counts[1] == len(writers):
                self._gids[subscription] = writers
            else:                           # which of them are matched is not known
                self._gids[subscription] = self._gids.get(subscription, set()) & writers
        for gone in set(self._gids) - set(subscriptions):
            del self._gids[gone], self._counts[gone]
        matched = sorted(set().union(*self._gids.values())) if self._gids else []
        if matched != self.announced:
            self.announced = matched
            self.publisher.publish(self._message(gids=matched))

# The writers that a reader has matched on its own side: it takes every message they publish
# from now on, in the order each publishes them. The recorder publishes this on
# <its name>/matched_writers (reliable, transient local, keep-last 1) when the set changes; a
# loop node waiting for the recorder (wait_for_reader) publishes nothing before its own writers
# on the topics the recorder reads are in it (msbs_ros_common.matched_writers).

# the writers' endpoint GIDs, as the ROS graph gives them (TopicEndpointInfo.endpoint_gid),
# each as lowercase hexadecimal, sorted
string[] gids

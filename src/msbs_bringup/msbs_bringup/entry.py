"""Console script ``recorder_node``: stop signals taken over before the node's imports."""

from msbs_ros_common.shutdown import deferred_main

__all__ = ['main']

main = deferred_main('msbs_bringup.recorder_node')

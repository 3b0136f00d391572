"""Console scripts ``recorder_node`` and ``graph``: stop signals taken over before imports."""

from msbs_ros_common.shutdown import deferred_main

__all__ = ['graph', 'main']

main = deferred_main('msbs_bringup.recorder_node')
graph = deferred_main('msbs_bringup.graph')

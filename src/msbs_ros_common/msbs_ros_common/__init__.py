"""
ROS 2 glue shared by the msbs nodes.

The ROS environment defaults of every process (:mod:`msbs_ros_common.environment`), the graph's
QoS profiles and the node ``main()`` pattern (ros2/demos ``talker.py``), so that every
node behaves the same at start-up and shutdown.
"""

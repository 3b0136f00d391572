"""
The ``graph`` executable: plant, sensor and controller nodes in one process, one thread.

ROS 2 composition of the three loop nodes (``ros2 run msbs_bringup graph``): each node is the
same class, with the same name, parameters, services and topics as when started alone
(``plant_node``, ``sensor_node``, ``controller_node``), and ``ros2 param``, the reset service
and the recorder see no difference. One thread serves all three with one events executor
(:func:`msbs_ros_common.loop.spin_loop`), so a step's three loop messages cross no process
boundary. The recorder stays a process of its own; the separate executables stay for fault
isolation and for nodes on different machines.

Parameters reach the nodes as in ROS 2 composition (docs/composition.md):

* ``--ros-args --params-file FILE``: one section per node name (``plant_node:``,
  ``sensor_node:``, ``controller_node:``) or ``/**:`` for all;
* ``-p name:=value``: every node that declares ``name`` (``use_sim_time``,
  ``realtime_priority``, ``params_file``);
* ``-p controller_node:strategy:=pid``: one node only (rcl's node-prefixed override);
* ``-r plant_node:__node:=rig_plant``: renames one node (a bare ``-r __node:=...`` would
  give all three the same name).
"""

import sys

from msbs_controller_node.controller_node import ControllerNode
from msbs_plant_node.plant_node import PlantNode
from msbs_ros_common.node_main import run_nodes
from msbs_sensor_node.sensor_node import SensorNode

__all__ = ['NODE_CLASSES', 'main']

#: The composed nodes in order of creation: the plant last, so that the step it publishes on
#: creation finds the sensor's subscription there already.
NODE_CLASSES = (ControllerNode, SensorNode, PlantNode)


def main(args=None):
    """Run the plant, sensor and controller nodes in this process until stopped."""
    return run_nodes(NODE_CLASSES, args, name='graph', fatal=(ValueError,))


if __name__ == '__main__':
    sys.exit(main())

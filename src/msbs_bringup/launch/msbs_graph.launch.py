"""
Start the msbs graph on a ROS 2 install: plant, sensor, controller and recorder.

    ros2 launch msbs_bringup msbs_graph.launch.py strategy:=geometric variant:=nonlinear
    ros2 launch msbs_bringup msbs_graph.launch.py composed:=false    # three loop processes

``composed:=true`` (default): plant, sensor and controller in the one process of the ``graph``
executable (ROS 2 composition; each node keeps its name, parameters and topics), their
parameters in one file with a section per node; ``composed:=false``: each in its own process.
The recorder is always a process of its own. A thin declaration of the same installed
executables and parameter files that the scenario runner starts (msbs_bringup/run_scenarios.py);
tests/test_launch_file.py checks statically that every package, executable and file it names
exists.
"""

import os
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml


def _loop_nodes(context, params_file, sensor_yaml, controller_yaml):
    """Return the loop nodes: the composed graph, or three processes (``composed``)."""
    def arg(name):
        return LaunchConfiguration(name).perform(context)
    # wait_for_reader: no loop message before the recorder reads every topic
    plant = {'params_file': params_file, 'variant': arg('variant'),
             'initial_pitch_deg': float(arg('initial_pitch_deg')),
             'wait_for_reader': '/recorder_node'}
    sensor = {'wait_for_reader': '/recorder_node'}
    controller = {'params_file': params_file, 'use_sim_time': True,
                  'strategy': arg('strategy'), 'wait_for_reader': '/recorder_node'}
    if arg('composed').lower() in ('true', '1', 'yes'):
        # no name=: launch would remap __node of every node of the process to it
        sections = {'plant_node': {'ros__parameters': plant},
                    'sensor_node': {'ros__parameters': sensor},
                    'controller_node': {'ros__parameters': controller}}
        handle, path = tempfile.mkstemp(prefix='msbs_graph_', suffix='.yaml')
        with os.fdopen(handle, 'w') as stream:
            yaml.safe_dump(sections, stream)
        return [Node(package='msbs_bringup', executable='graph',
                     parameters=[sensor_yaml, controller_yaml, path])]
    return [
        Node(package='msbs_plant_node', executable='plant_node', name='plant_node',
             parameters=[plant]),
        Node(package='msbs_sensor_node', executable='sensor_node', name='sensor_node',
             parameters=[sensor_yaml, sensor]),
        Node(package='msbs_controller_node', executable='controller_node', name='controller_node',
             parameters=[controller_yaml, controller]),
    ]


def generate_launch_description():
    """Return the launch description of the graph."""
    core_share = get_package_share_directory('msbs_core')
    params_file = os.path.join(core_share, 'config', 'msbs_params.yaml')
    sensor_yaml = os.path.join(get_package_share_directory('msbs_sensor_node'),
                               'config', 'sensor.yaml')
    controller_yaml = os.path.join(get_package_share_directory('msbs_controller_node'),
                                   'config', 'controller.yaml')
    return LaunchDescription([
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')),
        DeclareLaunchArgument('composed', default_value='true',
                              description='true: plant, sensor, controller in one process '
                                          '(graph); false: three processes'),
        DeclareLaunchArgument('strategy', default_value='geometric',
                              description='pid | feedback_decoupling | geometric'),
        DeclareLaunchArgument('variant', default_value='nonlinear',
                              description='plant variant: nonlinear | linear'),
        DeclareLaunchArgument('initial_pitch_deg', default_value='0.57',
                              description='initial pitch of the model [deg]'),
        DeclareLaunchArgument('output_dir', default_value='',
                              description='bag directory (empty: bags/<scenario>_<time>)'),
        OpaqueFunction(function=_loop_nodes, args=[params_file, sensor_yaml, controller_yaml]),
        Node(package='msbs_bringup', executable='recorder_node', name='recorder_node',
             parameters=[{'scenario': 'launch', 'params_file': params_file,
                          'output_dir': LaunchConfiguration('output_dir')}]),
    ])

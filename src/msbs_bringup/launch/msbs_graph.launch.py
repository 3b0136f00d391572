"""
Start the msbs graph on a ROS 2 install: plant, sensor, controller and recorder.

    ros2 launch msbs_bringup msbs_graph.launch.py strategy:=geometric variant:=nonlinear

A thin declaration of the same installed executables and parameter files that the scenario
runner starts (msbs_bringup/run_scenarios.py); tests/test_launch_file.py checks statically that
every package, executable and file it names exists.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description of the four-node graph."""
    core_share = get_package_share_directory('msbs_core')
    params_file = os.path.join(core_share, 'config', 'msbs_params.yaml')
    sensor_yaml = os.path.join(get_package_share_directory('msbs_sensor_node'),
                               'config', 'sensor.yaml')
    controller_yaml = os.path.join(get_package_share_directory('msbs_controller_node'),
                                   'config', 'controller.yaml')
    return LaunchDescription([
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')),
        DeclareLaunchArgument('strategy', default_value='geometric',
                              description='pid | feedback_decoupling | geometric'),
        DeclareLaunchArgument('variant', default_value='nonlinear',
                              description='plant variant: nonlinear | linear'),
        DeclareLaunchArgument('initial_pitch_deg', default_value='0.57',
                              description='initial pitch of the model [deg]'),
        DeclareLaunchArgument('output_dir', default_value='',
                              description='bag directory (empty: bags/<scenario>_<time>)'),
        Node(package='msbs_plant_node', executable='plant_node', name='plant_node',
             parameters=[{'params_file': params_file,
                          'variant': LaunchConfiguration('variant'),
                          'initial_pitch_deg': LaunchConfiguration('initial_pitch_deg')}]),
        Node(package='msbs_sensor_node', executable='sensor_node', name='sensor_node',
             parameters=[sensor_yaml]),
        Node(package='msbs_controller_node', executable='controller_node', name='controller_node',
             parameters=[controller_yaml, {'params_file': params_file, 'use_sim_time': True,
                                           'strategy': LaunchConfiguration('strategy')}]),
        Node(package='msbs_bringup', executable='recorder_node', name='recorder_node',
             parameters=[{'scenario': 'launch', 'params_file': params_file,
                          'output_dir': LaunchConfiguration('output_dir')}]),
    ])

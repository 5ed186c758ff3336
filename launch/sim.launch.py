"""Simulated Pioneer 3-DX + perception + learner, each its own process (needs a ROS install).

    ros2 launch smc_ros sim.launch.py [params_file:=...] [namespace:=...] [use_sim_time:=true]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('smc_ros'), 'config', 'sim.yaml')
    params = LaunchConfiguration('params_file')
    ns = LaunchConfiguration('namespace')
    sim_time = {'use_sim_time': LaunchConfiguration('use_sim_time')}
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameter file; sections keyed /**/NODE: '
                              'so that they apply in any namespace'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node and its relative topics '
                              '(e.g. robot1: /robot1/cmd_vel)'),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description='perception and learner follow the sim clock (/clock)'),
        Node(package='smc_ros', executable='sim_node', name='sim_node', namespace=ns,
             parameters=[params, {'use_sim_time': False}], output='screen'),
        Node(package='smc_ros', executable='perception_node', name='perception_node',
             namespace=ns, parameters=[params, sim_time], output='screen'),
        Node(package='smc_ros', executable='learner_node', name='learner_node', namespace=ns,
             parameters=[params, sim_time], output='screen'),
    ])

"""Perception + learner against a replayed bag, on the bag's clock (needs a ROS install).

    ros2 launch smc_ros replay.launch.py [params_file:=...] [namespace:=...] [model_path:=...]
    ros2 bag play BAG --clock          # or: smc-ros bag play BAG (it replays /clock if recorded)

The learner learns from the bag's observations as it would have live: its durations come from
the messages' stamps, so a replay at any rate teaches the same model (docs/bags.md). It still
publishes cmd_vel; nothing drives on it unless a base is listening.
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
    replay = {'use_sim_time': True}
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameter file; sections keyed /**/NODE:'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes and their relative topics'),
        DeclareLaunchArgument('model_path', default_value='',
                              description='SQLite model file the learner continues and '
                              'commits to ("" = in memory)'),
        Node(package='smc_ros', executable='perception_node', name='perception_node',
             namespace=ns, parameters=[params, replay], output='screen'),
        Node(package='smc_ros', executable='learner_node', name='learner_node', namespace=ns,
             parameters=[params, replay,
                         {'model_path': LaunchConfiguration('model_path')}],
             output='screen'),
    ])

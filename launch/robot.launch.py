"""A real Pioneer 3-DX: perception + learner against a running base driver (ROS install).

The driver (for example grupo-avispa/pioneer_ros2 or p2os2) must provide ``cmd_vel`` and
``odom``, a camera driver ``camera/image_raw``, and the gripper's IR beam ``ir_bump`` as
sensor_msgs/Range (fixed-distance convention); remap here if yours differ.

    ros2 launch smc_ros robot.launch.py [params_file:=...] [namespace:=...]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('smc_ros'), 'config',
                                  'robot.yaml')
    params = LaunchConfiguration('params_file')
    ns = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameter file; sections keyed /**/NODE: '
                              'so that they apply in any namespace'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node and its relative topics '
                              '(e.g. robot1: /robot1/cmd_vel)'),
        Node(package='smc_ros', executable='perception_node', name='perception_node',
             namespace=ns, parameters=[params, {'use_sim_time': False}], output='screen'),
        Node(package='smc_ros', executable='learner_node', name='learner_node', namespace=ns,
             parameters=[params, {'use_sim_time': False}], output='screen'),
    ])

"""smc_ros: sensorimotor coordination (Glover 2014) for a ROS 2 mobile robot.

The package itself is the ROS-free core: perception, the learned models, planning,
persistence and experiments. ROS nodes live in ``smc_ros.nodes``; they and ``smc_msg_bridge``
are the only places that import rclpy.
"""

__version__ = '0.1.0'

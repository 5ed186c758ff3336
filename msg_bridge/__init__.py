"""smc_msg_bridge: the only code that speaks both ROS 2 messages and the project's plain types.

Installed under the import name ``smc_msg_bridge`` (the source folder is ``msg_bridge/``).
It imports message packages, rclpy and numpy. Of the core it takes one thing: the plain
observation types of ``smc_ros.perception.observation``, which ``observation`` builds from
``smc/observation`` clouds. No other module here imports ``smc_ros`` or ``smc_sim`` (motor
primitives and the like are taken by their attributes), so the sim node uses the bridge
without the learning core; ``tests/test_layers.py`` holds it to that.

Modules: ``image`` (Image <-> ndarray), ``twist`` (Twist <-> (v, omega)), ``beam``
(Range <-> IR beam state), ``observation`` (colour components and appearance features <->
PointCloud2), ``graph`` (the learned graph -> MarkerArray, status), ``qos`` (the profiles
every node uses), ``params`` (dataclass fields -> declared ROS parameters), ``runner`` (a
node's main), ``bag`` (rosbag2 record and play without ros2cli).
"""

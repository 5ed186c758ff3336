"""smc_msg_bridge: the only code that speaks both ROS 2 messages and the project's plain types.

Installed under the import name ``smc_msg_bridge`` (the source folder is ``msg_bridge/``).
It imports message packages and numpy, never ``smc_ros`` or ``smc_sim``: core types are
taken by their attributes, so the sim node can use the bridge without the learning core.

Modules: ``image`` (Image <-> ndarray), ``twist`` (Twist <-> (v, omega)), ``beam``
(Range <-> IR beam state), ``observation`` (colour components <-> PointCloud2), ``qos``
(the profiles every node uses), ``params`` (dataclass fields -> declared ROS parameters).
"""

"""smc_ros: sensorimotor coordination (Glover 2014) for a ROS 2 mobile robot.

The loop, folder by folder (``docs/architecture.md``)::

    camera ─► perception/ ─► models/ ─► cmd_vel        the core: no rclpy, no messages
                  ▲              │
                  └── nodes/ ────┘                     rclpy nodes around the core
    studies/  cli.py                                   studies, demo, command line

``perception`` turns images into observations, ``models`` learns the SMDP from them and
plans, ``nodes`` wraps both in ROS 2 nodes (with ``smc_msg_bridge`` converting messages),
``studies`` runs the thesis's experiments on the fast path or through the nodes.
``config`` holds the validated-dataclass configuration every layer reads.
"""

__version__ = '0.1.0'

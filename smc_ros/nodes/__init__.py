"""rclpy nodes: declare parameters, wire topics, convert with smc_msg_bridge, call the core."""

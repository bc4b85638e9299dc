"""The rclpy nodes: thin wrappers over the ROS-free modules of the package."""

"""ROS 2 nodes of the deorbit guidance (thin rclpy wrappers; logic lives in the ROS-free core)."""

"""Recording and bag tooling: rosbag2-compatible MCAP bags without a ROS install of rosbag2.

- `bagfile`: ROS-free bag directory writer (MCAP, profile ros2, cdr, full message definitions,
  `offered_qos_profiles`, metadata.yaml version 9), `repair` for crashed bags, `bag_info`.
- `recorder_node`: rclpy node recording raw (serialized) messages into a bag.
- `reader`: `read_bag(dir)` -> (topic, log_time_ns, rclpy message) for replay.
- `cli`: `deorbit record`, `deorbit bag info`, `deorbit bag repair`.
"""

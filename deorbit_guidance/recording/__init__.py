"""Recording and bag tooling: rosbag2-compatible MCAP bags without a ROS install of rosbag2,
and the replay of recorded runs against the current guidance. No command line here (that is
deorbit_guidance.cli); errors are `errors.BagError` / `ReplayError` / `ReportError`.

Bags:      `bagdir` (directory layout, metadata.yaml), `schemas` (message definitions, type
           hashes), `qos` (offered QoS profiles), `runconfig` (the run-configuration record),
           `writer` (BagWriter), `repair` (crashed bags), `info` (bag_info), `reader`
           (read_bag -> rclpy messages), `recorder_node` (rclpy node recording raw CDR).
Replay:    `loading` (a bag as a Recording, its configuration), `tolerances`, `checks`
           (recorded vs replayed), `replay` (open and closed loop), `formatting` (the diff
           table), `report` (plots and summary.md), `golden` (the golden bags of bags/).
"""

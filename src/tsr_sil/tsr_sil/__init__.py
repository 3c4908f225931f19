"""What runs the TSR nodes: the `tsr-sil` runner (ROS graph), the ROS-free core loop, campaigns, reproduction
and run reports. Importing this package does not import rclpy."""

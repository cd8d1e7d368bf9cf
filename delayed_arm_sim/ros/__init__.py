"""What every node shares: topics, QoS, stamps, parameter plumbing (rclpy)."""

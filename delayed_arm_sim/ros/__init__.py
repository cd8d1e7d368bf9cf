"""What every node shares that needs rclpy: the QoS profile, the executor, the start
gate, parameter declaration, and the body of every node's ``main``."""

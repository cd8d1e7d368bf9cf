"""What every node shares that needs rclpy: the QoS profiles, the executor, the
waits for partners, parameter declaration, and the body of every node's ``main``."""

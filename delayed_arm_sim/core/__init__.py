"""ROS-free cores: physics, delay line, integrator, signals, parameters."""

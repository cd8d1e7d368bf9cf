"""Delayed two-link arm under adaptive NN control, as a ROS 2 Jazzy package.

Subpackages, from the bottom up: ``core`` the ROS-free physics and the
parameter schema; ``interface`` the ROS-free message contract (topics, CDR);
``ros`` what every node shares that needs rclpy; ``nodes`` the plant, recorder,
player and relay; ``bag`` rosbag2/MCAP files; ``run`` the ``run`` command and
its modes; ``report`` metrics and figures from a recording; ``sweep`` and
``viewer``.  Importing this package imports no ROS module.
"""

__version__ = "0.1.0"

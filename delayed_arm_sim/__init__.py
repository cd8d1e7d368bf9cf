"""Delayed two-link arm under adaptive NN control, as a ROS 2 Jazzy package.

The subpackage ``core`` holds the ROS-free physics; ``ros`` what every node
shares; ``nodes`` the plant, recorder and player; ``bag`` the rosbag2/MCAP
files; ``experiment`` running, reporting and benchmarking.  Importing this
package imports no ROS module.
"""

__version__ = "0.1.0"

"""Watching a run: the Foxglove live server, the viewing topics, the URDF.

The viewing topics (``/viewer/...``) are built from the loop's own messages
at a viewer's rate, off the loop's critical path; ``scene`` builds them,
``live`` serves them with the loop topics over the Foxglove WebSocket
protocol (``foxglove-sdk``, no ROS), ``bags`` serves a recorded bag or writes
the viewing topics beside it (``viewer.mcap``), ``urdf`` describes the arm
for RViz.
This module imports no foxglove-sdk, so that ``run`` can name these without it.
"""

#: The Foxglove server's port unless ``--foxglove-port``.
DEFAULT_PORT = 8765


class ViewerError(RuntimeError):
    """The viewer cannot serve (a port in use, foxglove-sdk missing); one line."""

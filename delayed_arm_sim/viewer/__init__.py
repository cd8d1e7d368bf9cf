"""Watching a run: the Foxglove live server, the viewing topics, the URDF.

The viewing topics (``/viewer/...``) are built from the loop's own messages
at a viewer's rate, off the loop's critical path; ``scene`` builds them,
``live`` serves them with the loop topics over the Foxglove WebSocket
protocol (``foxglove-sdk``, no ROS), ``bag_play`` serves a recorded bag,
``bag_topics`` writes them beside a bag (``viewer.mcap``), ``urdf`` describes the arm for RViz.
"""


class ViewerError(RuntimeError):
    """The viewer cannot serve (a port in use, foxglove-sdk missing); one line.
    Here, not in ``live``, so that ``run`` can name it without foxglove-sdk."""

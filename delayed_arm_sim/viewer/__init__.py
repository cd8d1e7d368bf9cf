"""Watching a run: the Foxglove live server, the viewing topics, the URDF.

The viewing topics (``/viewer/...``) are built from the loop's own messages
at a viewer's rate, off the loop's critical path; ``scene`` builds them,
``live`` serves them with the loop topics over the Foxglove WebSocket
protocol (``foxglove-sdk``, no ROS), ``bag_play`` serves a recorded bag,
``bag_topics`` writes them beside a bag (``viewer.mcap``), ``run_hooks`` is
what ``run --foxglove`` adds to a run, ``urdf`` describes the arm for RViz.
This module imports no foxglove-sdk, so that ``run`` can name these without it.
"""

#: The Foxglove server's port unless ``--foxglove-port``.
DEFAULT_PORT = 8765


class ViewerError(RuntimeError):
    """The viewer cannot serve (a port in use, foxglove-sdk missing); one line."""

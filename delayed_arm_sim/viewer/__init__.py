"""Watching a run (docs/LIVE_VIEW.md): the Foxglove live server (``live``), the
viewing topics (``scene``), recorded bags (``bags``), the URDF (``urdf``).
This module imports no foxglove-sdk, so that ``run`` can name these without it.
"""

#: The Foxglove server's port unless ``--foxglove-port``.
DEFAULT_PORT = 8765


class ViewerError(RuntimeError):
    """The viewer cannot serve (a port in use, foxglove-sdk missing); one line."""

"""The transport-delay relays of a run (issue 11): which, and how the loop is rerouted.

A section ``feedback_delay`` or ``command_delay`` with ``model`` other than
``none`` puts a relay node ``delay`` of that name into the run: the controller
then reads ``/feedback_delay/joint_states`` instead of ``/joint_states``, the
plant ``/command_delay/effort_command`` instead of ``/effort_command`` (ROS
remapping, ``-r``); the originals and the delayed copies are all recorded.
"""

from __future__ import annotations

from delayed_arm_sim.core.params import transport_delay_configs
from delayed_arm_sim.interface.topics import DELAY_ROUTES, LOOP_TOPICS

#: The node whose input each relay replaces.
RECEIVER = {"feedback_delay": "controller", "command_delay": "plant"}


def active_relays(tree: dict) -> dict:
    """{relay name: its params.Config} of the relays the tree switches on."""
    return transport_delay_configs(tree)


def remappings(relays: dict, node: str) -> list[str]:
    """``-r`` arguments (after ``--ros-args``) that reroute ``node`` through its relay."""
    args = []
    for name in relays:
        if RECEIVER[name] == node:
            source, delayed = DELAY_ROUTES[name]
            args += ["-r", f"{source}:={delayed}"]
    return args


def node_cli_args(relays: dict, node: str):
    """``cli_args`` for an in-process node (None: no remapping)."""
    args = remappings(relays, node)
    return ["--ros-args", *args] if args else None


def recorded_topics(relays: dict) -> list[str]:
    """The loop topics and the delayed copies of the active relays."""
    return [*LOOP_TOPICS, *(DELAY_ROUTES[name][1] for name in relays)]

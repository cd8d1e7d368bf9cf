"""``delayed-arm play BAG``: republish a recorded run with its timing and /clock.

The player node runs in this process, on the caller's ROS environment
(``ROS_DOMAIN_ID`` etc.), so the user's own tools see the replay.
"""

from __future__ import annotations

import argparse
import sys

from delayed_arm_sim.arguments import positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``play`` subcommand's arguments."""
    parser.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or .mcap file")
    parser.add_argument("--rate", type=positive_float, default=1.0,
                        help="playback speed factor (default 1.0)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                        help="topics to play (default: all in the bag)")
    parser.add_argument("--loop", action="store_true", help="start over when done")
    parser.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                        help="before the first message, wait for N subscribers on every topic")
    from delayed_arm_sim.viewer.options import add_foxglove_arguments
    add_foxglove_arguments(parser)      # --foxglove: served to Foxglove instead of DDS


def play(bag, rate: float = 1.0, topics=None, loop: bool = False,
         wait_for_subscribers: int = 0) -> int:
    """Play ``bag``; returns the number of messages published.

    Raises ``BagError`` (a ValueError) for a bag that cannot be read and
    ``ValueError`` for a bad rate or topic, each with a one-line text.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from delayed_arm_sim.nodes.player_node import Player

    context = rclpy.Context()             # private: never clashes with a caller's rclpy
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.ALL)
    node = None
    try:
        node = Player(bag=str(bag), rate=float(rate), topics=topics, loop=bool(loop),
                      wait_for_subscribers=int(wait_for_subscribers), context=context)
        return node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        return node.published if node is not None else 0
    finally:
        if node is not None:
            node.destroy_node()
        context.try_shutdown()


def main_from_args(args: argparse.Namespace) -> int:
    """Run ``play`` from parsed arguments; exit status 0, or 2 with one line on stderr."""
    if getattr(args, "foxglove", False):
        from delayed_arm_sim.viewer.bag_play import main_from_args as serve
        return serve(args)
    try:
        play(args.bag, rate=args.rate, topics=args.topics, loop=args.loop,
             wait_for_subscribers=getattr(args, "wait_for_subscribers", 0))
    except (ValueError, OSError) as err:          # BagError is a ValueError
        print(f"delayed-arm play: error: {err}", file=sys.stderr)
        return 2
    return 0

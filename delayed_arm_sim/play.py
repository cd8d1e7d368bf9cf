"""``delayed-arm play BAG``: republish a recorded run with its timing and /clock.

The player node runs in this process, on the caller's ROS environment
(``ROS_DOMAIN_ID`` etc.), so the user's own tools see the replay; with
``--foxglove`` the bag is served to Foxglove instead (``viewer.bags``).
"""

from __future__ import annotations

import sys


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


def main_from_args(args) -> int:
    """``delayed-arm play``: exit status 0, or 2 with one line on stderr."""
    from delayed_arm_sim.viewer import ViewerError
    try:
        if args.foxglove:
            from delayed_arm_sim.viewer.bags import serve_bag
            serve_bag(args.bag, rate=args.rate, loop=args.loop, port=args.foxglove_port,
                      topics=args.topics, wait_for=args.wait_for_subscribers)
        else:
            play(args.bag, rate=args.rate, topics=args.topics, loop=args.loop,
                 wait_for_subscribers=args.wait_for_subscribers)
    except (ValueError, OSError, ViewerError) as err:       # BagError is a ValueError
        print(f"delayed-arm play: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:                               # Ctrl-C ends serving
        return 130
    return 0

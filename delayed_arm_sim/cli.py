"""``delayed-arm``: run, report, play and sweep the delayed-arm experiment.

    delayed-arm run [--config FILE] [--duration S] [--out DIR] [--processes | --headless [--no-bag]]
    delayed-arm report BAG [--out DIR]
    delayed-arm play BAG [--rate R] [--topics T ...] [--loop]
    delayed-arm sweep SPEC [--out DIR] [--workers N | --scheduler ADDRESS] [--resume | --force]

Subcommands import their modules only when chosen, so ``--help`` is quick.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_at_start(signum, frame):
    """Ctrl-C while this module is still being imported: nothing is open yet."""
    os.write(2, b"delayed-arm: interrupted\n")
    os._exit(130)


if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _interrupted_at_start)

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

from delayed_arm_sim.arguments import positive_float  # noqa: E402


def _add_run(sub):
    p = sub.add_parser("run", help="run the lockstep experiment, record it, report it")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="ROS 2 parameter YAML (missing keys take the paper's values)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                   help="simulated seconds (default: the config's plant.duration, else 20)")
    p.add_argument("--out", type=Path, default=Path("runs/latest"), metavar="DIR",
                   help="output directory: the bag, metrics.json, figures (default runs/latest)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--processes", action="store_true",
                      help="each node in its own OS process, as `ros2 run` starts them")
    mode.add_argument("--headless", action="store_true",
                      help="the cores in one Python loop without ROS messaging")
    p.add_argument("--no-bag", action="store_true",
                   help="with --headless: metrics.json (and the figures) from the arrays, no bag")
    p.add_argument("--force", action="store_true", help="replace a run already in DIR")
    p.add_argument("--open-network", action="store_true",
                   help="let DDS discovery leave this host (default: localhost only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true",
                   help="only the bag and params.yaml (`delayed-arm report DIR` makes the rest)")
    from delayed_arm_sim.viewer.options import add_foxglove_arguments
    add_foxglove_arguments(p, run=True)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from delayed_arm_sim.run.command import RunOptions, run
    return run(RunOptions(config=args.config, duration=args.duration, out=args.out,
                          processes=args.processes, headless=args.headless,
                          no_bag=args.no_bag, force=args.force,
                          open_network=args.open_network,
                          progress=False if args.no_progress else None,
                          report=not args.no_report,
                          foxglove_port=args.foxglove_port if args.foxglove else None,
                          viewer_topics=args.viewer_topics))


def _add_report(sub):
    from delayed_arm_sim.report import report
    p = sub.add_parser("report", help="metrics.json and figures from a bag alone")
    report.add_arguments(p)
    p.set_defaults(func=report.main_from_args)


def _add_play(sub):
    from delayed_arm_sim import play
    p = sub.add_parser("play", help="republish a bag with its timing and /clock")
    play.add_arguments(p)
    p.set_defaults(func=play.main_from_args)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="many headless runs from a sweep spec, on Dask workers")
    p.set_defaults(func=_sweep)
    from delayed_arm_sim.sweep.runner import add_arguments
    add_arguments(p)


def _sweep(args) -> int:
    from delayed_arm_sim.sweep.runner import main_from_args
    return main_from_args(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="delayed-arm",
        description="Adaptive NN tracking control of a two-link arm with time-varying "
                    "delays, as a ROS 2 node graph.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_run(sub)
    _add_report(sub)
    _add_play(sub)
    _add_sweep(sub)
    from delayed_arm_sim.viewer.urdf import add_subcommand as _add_urdf
    _add_urdf(sub)
    return parser


def main(argv=None) -> int:
    # from here on Ctrl-C is a KeyboardInterrupt again (the run installs its own
    # handler); building the parser imports the subcommands' modules
    if signal.getsignal(signal.SIGINT) is _interrupted_at_start:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except KeyboardInterrupt:
        print("delayed-arm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

"""``delayed-arm``: run, report, play and sweep the delayed-arm experiment.

    delayed-arm run [--config FILE] [--duration S] [--out DIR] [--processes | --headless [--no-bag]]
    delayed-arm report BAG [--out DIR] [--recover] [--allow-incomplete]
    delayed-arm play BAG [--rate R] [--topics T ...] [--loop] [--foxglove]
    delayed-arm sweep SPEC [--out DIR] [--workers N | --scheduler ADDRESS] [--resume | --force]
    delayed-arm urdf [--config FILE] [--out FILE]

Every subcommand's arguments are here; its module is imported only when it
runs, so ``--help`` is quick.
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

from delayed_arm_sim.arguments import port_number, positive_float, positive_int  # noqa: E402
from delayed_arm_sim.viewer import DEFAULT_PORT  # noqa: E402


def _add_foxglove(p) -> None:
    p.add_argument("--foxglove", action="store_true",
                   help="serve the topics live to Foxglove (WebSocket on 127.0.0.1)")
    p.add_argument("--foxglove-port", type=port_number, default=DEFAULT_PORT, metavar="PORT",
                   help=f"the Foxglove server's port (default {DEFAULT_PORT}; 0: any free)")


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
    _add_foxglove(p)
    p.add_argument("--viewer-topics", action="store_true",
                   help="also write the viewing topics (/viewer/...) to "
                        "DIR/viewer/viewer.mcap, for Foxglove to open")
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
    p = sub.add_parser("report", help="metrics.json and figures from a bag alone")
    p.add_argument("bag", metavar="BAG",
                   help="bag directory (metadata.yaml + one .mcap) or .mcap file")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="where metrics.json and the figures go (default: the bag directory)")
    p.add_argument("--recover", action="store_true",
                   help="report a truncated or damaged bag from what its intact chunks hold")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="report a bag with a gap anyway (metrics.json and the titles say what)")
    p.set_defaults(func=_report)


def _report(args) -> int:
    from delayed_arm_sim.report.report import main_from_args
    return main_from_args(args)


def _add_play(sub):
    p = sub.add_parser("play", help="republish a bag with its timing and /clock")
    p.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or .mcap file")
    p.add_argument("--rate", type=positive_float, default=1.0,
                   help="playback speed factor (default 1.0)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                   help="topics to play (default: all in the bag)")
    p.add_argument("--loop", action="store_true", help="start over when done")
    p.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="before the first message, wait for N subscribers on every topic")
    _add_foxglove(p)                      # --foxglove: served to Foxglove instead of DDS
    p.set_defaults(func=_play)


def _play(args) -> int:
    from delayed_arm_sim.play import main_from_args
    return main_from_args(args)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="many headless runs from a sweep spec, on Dask workers")
    p.add_argument("spec", type=Path, metavar="SPEC", help="sweep spec (YAML)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output directory (default runs/sweeps/<SPEC name>)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="worker processes of the embedded Dask cluster (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="use a running Dask scheduler, e.g. tcp://HOST:8786")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="run only the points missing from DIR/results.csv")
    again.add_argument("--force", action="store_true", help="replace a sweep already in DIR")
    p.add_argument("--batch", type=positive_int, default=1, metavar="N",
                   help="points per Dask task (default 1); more amortizes Dask's "
                        "per-task cost over very short points")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)


def _sweep(args) -> int:
    from delayed_arm_sim.sweep.runner import SweepOptions, sweep
    return sweep(SweepOptions(spec=args.spec, out=args.out, workers=args.workers,
                              scheduler=args.scheduler, resume=args.resume, force=args.force,
                              progress=False if args.no_progress else None,
                              batch=args.batch))


def _add_urdf(sub):
    p = sub.add_parser("urdf", help="write the arm's URDF from the plant parameters")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="ROS 2 parameter YAML (missing keys take the paper's values)")
    p.add_argument("--out", type=Path, metavar="FILE", default=None,
                   help="file to write (default: standard output)")
    p.set_defaults(func=_urdf)


def _urdf(args) -> int:
    from delayed_arm_sim.viewer.urdf import main_from_args
    return main_from_args(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="delayed-arm",
        description="Adaptive NN tracking control of a two-link arm with time-varying "
                    "delays, as a ROS 2 node graph.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_run, _add_report, _add_play, _add_sweep, _add_urdf):
        add(sub)
    return parser


def main(argv=None) -> int:
    # from here on Ctrl-C is a KeyboardInterrupt again (the run installs its own
    # handler)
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

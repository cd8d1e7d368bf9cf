"""``delayed-arm``: run, report, play and sweep the delayed-arm experiment.

    delayed-arm run [--config FILE] [--duration S] [--out DIR] [--processes | --headless [--no-bag]]
                    [--foxglove [--rate R] [--wait-for-subscribers N]]
    delayed-arm report BAG [--out DIR] [--recover] [--allow-incomplete]
    delayed-arm play BAG [--rate R] [--topics T ...] [--loop] [--foxglove]
    delayed-arm sweep SPEC [--out DIR] [--set KEY=VALUE ...] [--duration S]
                      [--workers N | --scheduler ADDRESS] [--resume | --force]
    delayed-arm delay-map RESULTS_CSV [--out DIR]
    delayed-arm urdf [--config FILE] [--out FILE]

Every subcommand's arguments are here; its module is imported only when it
runs, so ``--help`` is quick.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_at_start(signum, frame):
    """Ctrl-C or SIGTERM before the command has a handler of its own (``run``'s
    and ``sweep``'s StopRequest, ``play``'s rclpy): nothing is open yet, and no
    KeyboardInterrupt may land inside an extension's import."""
    os.write(2, b"delayed-arm: interrupted\n" if signum == signal.SIGINT
             else b"delayed-arm: terminated\n")
    os._exit(128 + signum)


for _signum, _default in ((signal.SIGINT, signal.default_int_handler),
                          (signal.SIGTERM, signal.SIG_DFL)):
    if signal.getsignal(_signum) is _default:
        signal.signal(_signum, _interrupted_at_start)

import argparse  # noqa: E402
import importlib  # noqa: E402
from pathlib import Path  # noqa: E402

from delayed_arm_sim.arguments import play_rate, port_number, positive_float  # noqa: E402
from delayed_arm_sim.arguments import out_directory, positive_int, scheduler_address  # noqa: E402
from delayed_arm_sim.arguments import rate, setting, subscriber_count  # noqa: E402
from delayed_arm_sim.viewer import DEFAULT_PORT  # noqa: E402


def _main_of(module: str):
    """A subcommand's ``main_from_args(args)``, its module imported only when it runs."""
    return lambda args: importlib.import_module(module).main_from_args(args)


def _add_foxglove(p) -> None:
    p.add_argument("--foxglove", action="store_true",
                   help="serve the topics live to Foxglove (WebSocket on 127.0.0.1)")
    p.add_argument("--foxglove-port", type=port_number, metavar="PORT",
                   help=f"the Foxglove server's port (default {DEFAULT_PORT}; 0: any free)")


def _add_run(sub):
    p = sub.add_parser("run", help="run the lockstep experiment, record it, report it")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="ROS 2 parameter YAML (missing keys take the paper's values)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                   help="simulated seconds (default: the config's plant.duration, else 20)")
    p.add_argument("--out", type=out_directory, default=Path("runs/latest"), metavar="DIR",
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
    p.add_argument("--rate", type=rate, default=None, metavar="R",
                   help="with --foxglove: the run's pace (default 1: real time; 0: as fast "
                        "as possible; not with --processes)")
    p.add_argument("--wait-for-subscribers", type=subscriber_count, default=0, metavar="N",
                   help="with --foxglove: start once N clients have subscribed")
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
                          rate=args.rate, wait_for_subscribers=args.wait_for_subscribers,
                          viewer_topics=args.viewer_topics))


def _add_report(sub):
    p = sub.add_parser("report", help="metrics.json and figures from a bag alone")
    p.add_argument("bag", metavar="BAG",
                   help="bag directory (metadata.yaml + one .mcap) or .mcap file")
    p.add_argument("--out", type=out_directory, metavar="DIR", default=None,
                   help="where metrics.json and the figures go (default: the bag directory)")
    p.add_argument("--recover", action="store_true",
                   help="report a truncated or damaged bag from what its intact chunks hold")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="report a bag with a gap anyway (metrics.json and the titles say what)")
    p.set_defaults(func=_main_of("delayed_arm_sim.report.report"))


def _add_play(sub):
    p = sub.add_parser("play", help="republish a bag with its timing and /clock")
    p.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or .mcap file")
    p.add_argument("--rate", type=play_rate, default=1.0,
                   help="playback speed factor (default 1.0)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                   help="topics to play (default: all in the bag)")
    p.add_argument("--loop", action="store_true", help="start over when done")
    p.add_argument("--wait-for-subscribers", type=subscriber_count, default=0, metavar="N",
                   help="before the first message, wait for N subscribers on every topic "
                        "(with --foxglove: N clients)")
    _add_foxglove(p)                      # --foxglove: served to Foxglove instead of DDS
    p.set_defaults(func=_main_of("delayed_arm_sim.play"))


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="many headless runs from a sweep spec, on Dask workers")
    p.add_argument("spec", type=Path, metavar="SPEC", help="sweep spec (YAML)")
    p.add_argument("--out", type=out_directory, metavar="DIR",
                   help="output directory (default runs/sweeps/<SPEC name>)")
    p.add_argument("--set", type=setting, action="append", default=[], metavar="KEY=VALUE",
                   help="a grid key swept over this one value, any other key set in the "
                        "base (repeatable; VALUE is YAML)")
    p.add_argument("--duration", type=positive_float, metavar="SECONDS",
                   help="simulated seconds per point instead of the spec's")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="worker processes of the embedded Dask cluster (default: one per core)")
    where.add_argument("--scheduler", type=scheduler_address, metavar="ADDRESS",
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
                              batch=args.batch, sets=dict(args.set), duration=args.duration))


def _add_delay_map(sub):
    p = sub.add_parser("delay-map", help="the delay margins of a network-delay sweep")
    p.add_argument("results", type=Path, metavar="RESULTS_CSV", help="the sweep's results.csv")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="where network_delay.png and .md go (default: beside RESULTS_CSV)")
    p.set_defaults(func=_main_of("delayed_arm_sim.sweep.delay_map"))


def _add_urdf(sub):
    p = sub.add_parser("urdf", help="write the arm's URDF from the plant parameters")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="ROS 2 parameter YAML (missing keys take the paper's values)")
    p.add_argument("--out", type=Path, metavar="FILE", default=None,
                   help="file to write (default: standard output)")
    p.set_defaults(func=_main_of("delayed_arm_sim.viewer.urdf"))


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("delayed_arm_sim")
    except PackageNotFoundError:             # the source tree, not installed
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="delayed-arm",
        description="Adaptive NN tracking control of a two-link arm with time-varying "
                    "delays, as a ROS 2 node graph.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_run, _add_report, _add_play, _add_sweep, _add_delay_map, _add_urdf):
        add(sub)
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        # play's Foxglove server ends on a KeyboardInterrupt
        if args.command == "play" and signal.getsignal(signal.SIGINT) is _interrupted_at_start:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        if getattr(args, "foxglove_port", None) is not None and not args.foxglove:
            parser.error("--foxglove-port: only with --foxglove")
        if getattr(args, "foxglove", False) and args.foxglove_port is None:
            args.foxglove_port = DEFAULT_PORT
        return args.func(args)
    except KeyboardInterrupt:
        print("delayed-arm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

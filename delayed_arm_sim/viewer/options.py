"""The viewer's command-line flags, shared by ``run`` and ``play``."""

from __future__ import annotations

import argparse

DEFAULT_PORT = 8765


def port_number(text: str) -> int:
    """argparse type: a TCP port 0–65535 (0: any free port, printed)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a port number 0-65535, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 0-65535, got {text!r}")
    return value


def add_foxglove_arguments(parser: argparse.ArgumentParser, run: bool = False) -> None:
    parser.add_argument("--foxglove", action="store_true",
                        help="serve the topics live to Foxglove (WebSocket on 127.0.0.1)")
    parser.add_argument("--foxglove-port", type=port_number, default=DEFAULT_PORT,
                        metavar="PORT",
                        help=f"the Foxglove server's port (default {DEFAULT_PORT}; 0: any free)")
    if run:
        parser.add_argument("--viewer-topics", action="store_true",
                            help="also write the viewing topics (/viewer/...) to "
                                 "DIR/viewer/viewer.mcap, for Foxglove to open")

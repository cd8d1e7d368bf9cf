"""argparse types shared by the ``delayed-arm`` subcommands (one line each on a bad value)."""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path


def _checked(text: str, parse, ok, wanted: str):
    try:
        value = parse(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    return _checked(text, float, lambda v: 0 < v < math.inf, "a number > 0")


def rate(text: str) -> float:
    """argparse type: a pace, 0 (as fast as possible) or the player's 0.001 to 1000
    (1: real time)."""
    return _checked(text, float, lambda v: v == 0 or 1e-3 <= v <= 1e3,
                    "0 or a number from 0.001 to 1000")

def play_rate(text: str) -> float:
    """argparse type: a playback rate, 0.001 to 1000 (the player's bounds)."""
    return _checked(text, float, lambda v: 1e-3 <= v <= 1e3, "a number from 0.001 to 1000")


def subscriber_count(text: str) -> int:
    """argparse type: a number of subscribers to wait for, 0 to 1000."""
    return _checked(text, int, lambda v: 0 <= v <= 1000, "a whole number from 0 to 1000")


def scheduler_address(text: str) -> str:
    """argparse type: a Dask scheduler's [tcp:// or tls://]HOST:PORT."""
    host = r"(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9.-]+)"
    return _checked(text, lambda t: t if re.fullmatch(rf"((tcp|tls)://)?{host}:\d{{1,5}}", t)
                    else None, bool, "tcp://HOST:PORT or tls://HOST:PORT")


def positive_int(text: str) -> int:
    """argparse type: a whole number > 0."""
    return _checked(text, int, lambda v: v >= 1, "a whole number > 0")


def port_number(text: str) -> int:
    """argparse type: a TCP port 0–65535 (0: any free port, printed)."""
    return _checked(text, int, lambda v: 0 <= v <= 65535, "a port number 0-65535")


def setting(text: str) -> tuple[str, str]:
    """argparse type: ``KEY=VALUE`` (the value's YAML is read by the command)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE, got {text!r}")
    return key, value

def out_directory(text: str) -> Path:
    """argparse type: an output directory that is not empty text, resolves (no
    symlink loop, no name too long) and is not inside an earlier run."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a directory, got ''")
    try:
        resolved = Path(text).resolve()
        os.lstat(resolved)
    except (FileNotFoundError, NotADirectoryError):    # prepare_output says what is in the way
        pass
    except (OSError, RuntimeError) as exc:        # RuntimeError: a symlink loop
        raise argparse.ArgumentTypeError(f"{text[:80]}: {getattr(exc, 'strerror', None) or exc}")
    run = next((p for p in resolved.parents if (p / "metadata.yaml").is_file()), None)
    if run is not None:
        raise argparse.ArgumentTypeError(f"{text} is inside the run in {run}; choose a "
                                         f"directory outside it")
    return Path(text)

"""argparse types shared by the ``delayed-arm`` subcommands (one line each on a bad value)."""

from __future__ import annotations

import argparse
import math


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
    """argparse type: a pace, a finite number >= 0 (1: real time, 0: as fast as possible)."""
    return _checked(text, float, lambda v: 0 <= v < math.inf, "a number >= 0")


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

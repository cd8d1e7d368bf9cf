"""What a run leaves in its output directory, and preparing that directory.

DIR is itself the rosbag2 bag (``metadata.yaml`` and one ``*.mcap``, as
docs/INTERFACES.md pins), with the run's ``params.yaml``, ``metrics.json`` and
figures beside them.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from delayed_arm_sim.core.params import SHARED, ParameterError

PARAMS_FILE = "params.yaml"
METRICS_FILE = "metrics.json"
#: What a run writes; only these are removed when a run replaces another.
RUN_FILES = ("metadata.yaml", "*.mcap", PARAMS_FILE, METRICS_FILE, "fig*.png")


class OutputError(OSError):
    """The output directory cannot be used; its text is one line."""


def prepare_output(out: Path, replace: bool) -> None:
    """Make sure ``out`` can take a new run's files.

    An existing run there is kept unless ``replace``; anything else in the
    directory is never touched, and makes the run refuse to start.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory")
    if out.is_dir():
        present = list(out.iterdir())
        ours = {p for pattern in RUN_FILES for p in out.glob(pattern)}
        foreign = [p.name for p in present if p not in ours]
        if foreign:
            names = ", ".join(foreign[:3])
            raise OutputError(f"{out}: holds files that are not a run's ({names}); "
                              f"choose an empty or new --out")
        if ours and not replace:
            raise OutputError(f"{out}: already holds a run; pass --force to replace it")
        for p in ours:
            p.unlink()
        try:
            out.rmdir()        # the bag writer creates it afresh
        except OSError as exc:
            raise OutputError(f"{out}: cannot be replaced ({exc.strerror})") from None
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create ({exc.strerror})") from None
    probe = parent / f".{out.name}.probe"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{out}: not writable ({exc.strerror})") from None


def parameter_file_text(tree: dict) -> str:
    """A parameter tree as a ROS 2 parameter YAML (``--params-file``)."""
    doc = {SHARED: {"ros__parameters": tree[SHARED]}}
    for node, params in tree.items():
        if node != SHARED:
            doc[node] = {"ros__parameters": params}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def install_file(src: Path, dst: Path) -> None:
    try:
        shutil.copyfile(src, dst)
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror})") from None


__all__ = ["OutputError", "ParameterError", "prepare_output", "parameter_file_text",
           "install_file", "PARAMS_FILE", "METRICS_FILE"]

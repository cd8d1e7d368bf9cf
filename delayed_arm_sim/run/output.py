"""What a run leaves in its output directory, and preparing that directory.

DIR is itself the rosbag2 bag (``metadata.yaml`` and one ``*.mcap``, as
docs/INTERFACES.md pins), with the run's ``params.yaml``, ``metrics.json`` and
figures beside them.
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import stat
import tempfile
from pathlib import Path

import yaml

from delayed_arm_sim.core.params import SHARED
from delayed_arm_sim.report.metrics import METRICS_FILE, written_beside

PARAMS_FILE = "params.yaml"
#: What a run writes; only these are removed when a run replaces another.
RUN_FILES = ("metadata.yaml", "*.mcap", PARAMS_FILE, METRICS_FILE, "fig*.png", ".*.part-*",
             "viewer")


class OutputError(OSError):
    """The output directory cannot be used; its text is one line."""


class OutputPlan:
    """Where a run writes (``write_dir``) and how it lands in ``--out``.

    A new or empty ``--out`` is written in place (an empty directory keeps its
    mode and owner).  A run that replaces another (``--force``) is written
    beside it, in a staging directory of the same parent, and ``commit()``
    swaps the two atomically (``renameat2(RENAME_EXCHANGE)``) before removing
    the old run; until then nothing of the old run is touched.  A symlink
    ``--out`` is followed: the run it points to is replaced.
    """

    def __init__(self, out: Path, write_dir: Path, staging: Path | None = None):
        self.out = out
        self.write_dir = write_dir
        self._staging = staging           # the directory holding write_dir, if replacing

    @property
    def replacing(self) -> bool:
        """Whether the run is written beside an old one, not yet put in its place."""
        return self._staging is not None

    def commit(self) -> None:
        """Put the new run in place of the old one (a no-op when written in place)."""
        if self._staging is None:
            return
        target = self.out.resolve()
        try:
            mode = stat.S_IMODE(os.stat(target).st_mode)
            os.chmod(self.write_dir, mode)
            _exchange(self.write_dir, target)
        except OSError as exc:
            raise OutputError(f"{self.out}: cannot put the new run in place "
                              f"({exc.strerror}); it is in {self.write_dir}") from None
        self.write_dir = target
        self.abort()                      # the staging directory now holds the old run

    def abort(self) -> None:
        """Drop the staging directory: nothing new was recorded, the old run stays."""
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> None:
    """Swap two directories atomically (Linux renameat2), else by two renames."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is not None:
        if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b),
                     _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.ENOSYS, errno.EINVAL):
            raise OSError(err, os.strerror(err))
    aside = b.with_name(f".{b.name}.old-{os.getpid()}")
    os.rename(b, aside)
    os.rename(a, b)
    os.rename(aside, a)


def has_bag(directory) -> bool:
    """Whether ``directory`` holds a bag's ``*.mcap`` (the recorder has started)."""
    return any(Path(directory).glob("*.mcap"))


def own_files(out: Path, patterns, what: str) -> list[Path]:
    """The files of ``out`` that ``patterns`` name (what a run or a sweep
    writes); anything else there is refused, and is never touched."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory")
    present = list(out.iterdir()) if out.is_dir() else []
    ours = {p for pattern in patterns for p in out.glob(pattern)}
    foreign = sorted(p.name for p in present if p not in ours)
    if foreign:
        raise OutputError(f"{out}: holds files that are not a {what}'s "
                          f"({', '.join(foreign[:3])}); choose an empty or new --out")
    return sorted(ours)


def prepare_output(out: Path, replace: bool) -> OutputPlan:
    """Make sure ``out`` can take a new run's files; returns where to write them.

    An existing run there is kept unless ``replace``; anything else in the
    directory makes the run refuse to start.  Nothing is removed here: a
    replaced run goes only on ``OutputPlan.commit()``.
    """
    out = Path(out)
    if own_files(out, RUN_FILES, "run"):
        if not replace:
            raise OutputError(f"{out}: already holds a run; pass --force to replace it")
        return staged(out)
    if out.is_dir():
        _probe(out, out)                  # empty: written in place, mode kept
        return OutputPlan(out, out)
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create ({exc.strerror})") from None
    _probe(out, parent)
    return OutputPlan(out, out)


def _probe(out: Path, directory: Path) -> None:
    probe = directory / f".{out.name or 'out'}.probe-{os.getpid()}"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{out}: not writable ({exc.strerror})") from None


def staged(out: Path) -> OutputPlan:
    """A plan that writes beside the existing ``out`` and swaps on ``commit()``."""
    target = out.resolve()
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=target.parent))
    except OSError as exc:
        raise OutputError(f"{out}: cannot be replaced: nothing can be written beside it in "
                          f"{target.parent} ({exc.strerror}); the old run is kept") from None
    # the bag names its file after its directory: the new one gets the same name
    return OutputPlan(out, staging / target.name, staging)


def parameter_file_text(tree: dict) -> str:
    """A parameter tree as a ROS 2 parameter YAML (``--params-file``)."""
    doc = {SHARED: {"ros__parameters": tree[SHARED]}}
    for node, params in tree.items():
        if node != SHARED:
            doc[node] = {"ros__parameters": params}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def install_file(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst`` through a file beside it and a rename: ``dst`` is
    either whole or absent, never empty (a full disk)."""
    try:
        with written_beside(dst) as part:
            shutil.copyfile(src, part)
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror})") from None


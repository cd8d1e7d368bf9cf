"""``njit``: numba's compiler as every core uses it, and where its cache lives.

``numba.njit(cache=True, error_model="numpy")``: a float division by zero gives
inf or NaN, for the divergence guard to see, instead of raising in compiled
code; ``NUMBA_DISABLE_JIT=1`` runs the same functions as plain Python.

numba keys a cached function on its own source file only, so the cache
directory is named after a hash of every compiled source (``compiled_sources``):
any change of any of them starts a fresh cache.  It lives in the package's
``__pycache__`` or, where that is not writable, in the user's cache
(``$XDG_CACHE_HOME/delayed_arm_sim``); a ``NUMBA_CACHE_DIR`` the user set is
kept.  It is set at import, before numba is imported.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]          # .../delayed_arm_sim
_ROOT = _PACKAGE.parent                                 # site-packages or the source tree

#: The packages whose modules may hold compiled functions.
PACKAGES = ("delayed_arm_sim", "reference_gen", "adaptive_nn_controller")
_USES_NJIT = b"from delayed_arm_sim.core.jit import njit"


def compiled_sources(root: Path = _ROOT) -> list[str]:
    """The files holding compiled functions (relative to ``root``): this one and
    every module that imports ``njit`` from it, found, not listed by hand (a
    list missed ``core/arm_model.py``, whose change then left stale code)."""
    found = {"delayed_arm_sim/core/jit.py"}
    for package in PACKAGES:
        for folder, subfolders, files in os.walk(root / package):
            subfolders[:] = [d for d in subfolders if d != "__pycache__"]   # numba's cache
            for name in files:
                path = Path(folder, name)
                try:
                    if name.endswith(".py") and _USES_NJIT in path.read_bytes():
                        found.add(path.relative_to(root).as_posix())
                except OSError:
                    pass
    return sorted(found)


def sources_hash(root: Path = _ROOT) -> str:
    """A short hash of the compiled sources' contents."""
    digest = hashlib.sha1()
    for name in compiled_sources(root):
        digest.update(name.encode())
        digest.update((root / name).read_bytes())
    return digest.hexdigest()[:12]


def writable(directory: Path) -> bool:
    """Whether a file can be created in ``directory`` (created if missing)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".probe-"):
            return True
    except OSError:
        return False


def user_cache_root(environ=os.environ) -> Path:
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "delayed_arm_sim"


def cache_dir(environ=os.environ, package: Path = _PACKAGE, is_writable=writable) -> str | None:
    """The cache directory to use; None: the user set NUMBA_CACHE_DIR (kept)."""
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    name = f"numba-{sources_hash(package.parent)}"
    in_package = package / "__pycache__" / name
    if is_writable(in_package):
        return str(in_package)
    return str(user_cache_root(environ) / name)


def _configure() -> None:
    chosen = cache_dir()
    if chosen is None:
        return
    os.environ["NUMBA_CACHE_DIR"] = chosen
    if "numba" in sys.modules:             # imported before us: make it read the variable
        from numba.core import config
        config.reload_config()


_configure()

import numba  # noqa: E402  (after the cache directory is set)


def njit(function=None, *, signature=None):
    """``numba.njit(signature, cache=True, error_model="numpy")``: ``@njit``, or
    ``@njit(signature=...)`` to compile for that signature at once."""
    decorate = numba.njit(signature, cache=True, error_model="numpy")
    return decorate if function is None else decorate(function)

"""Parameter YAML as rcl reads it, safely: the loader and its one-line error.

``load_yaml`` is the project's one YAML loader for what a user writes
(parameter files, ``-p`` values, sweep specs, the parameter table): it reads
2e-4 and 1.0e9 as floats, as rcl's parser does (YAML 1.1 wants a dot and a
signed exponent), so that one file means the same to both; it refuses
aliases (``*name``: rcl's parser has none, and a tree of nested aliases can
expand a small file into billions of nodes), duplicate keys (YAML forbids
them; PyYAML would keep the last silently), nesting deeper than ``MAX_DEPTH``
and integers outside int64 (what a ROS parameter holds).  ``read_text`` reads
such a file, refusing one that is not a regular file (a FIFO, a device, a
directory: opened without blocking), too large or not UTF-8.  Nothing here
imports ROS.
"""

from __future__ import annotations

import os
import re
import stat

import yaml

#: A parameter file larger than this is refused before it is parsed.
MAX_FILE_BYTES = 1_000_000
#: Mappings and lists nested deeper than this are refused (no parameter nests so).
MAX_DEPTH = 64


class ParameterError(ValueError):
    """A parameter (or parameter file) a user got wrong; its text is one line."""


class _Refused(yaml.YAMLError):
    """What the loader refuses in a parameter file, with the line."""


class _ParamLoader(yaml.SafeLoader):
    _depth = 0

    def compose_node(self, parent, index):
        event = self.peek_event()
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(f"line {line}: aliases (*{event.anchor}) "
                           f"are not allowed in a parameter file")
        if self._depth >= MAX_DEPTH:
            raise _Refused(f"line {line}: nested deeper than {MAX_DEPTH} levels")
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_yaml_int(self, node):
        if len(node.value) > 32:          # int64 has 19 digits: never parse a huge one
            raise _Refused(f"line {node.start_mark.line + 1}: integer beyond 64 bits")
        value = super().construct_yaml_int(node)
        if not -2**63 <= value < 2**63:
            raise _Refused(f"line {node.start_mark.line + 1}: integer beyond 64 bits")
        return value

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key is not None and key in seen:
                raise _Refused(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
            seen.add(key)
        return super().construct_mapping(node, deep)


_ParamLoader.add_constructor("tag:yaml.org,2002:int", _ParamLoader.construct_yaml_int)
_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def load_yaml(text: str, what: str):
    """Parse a parameter YAML (a file's text or one ``-p`` value); ParameterError
    naming ``what`` if it is not valid."""
    try:
        return yaml.load(text, Loader=_ParamLoader)
    except _Refused as exc:
        raise ParameterError(f"{what}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark else ""
        raise ParameterError(f"{what}: not valid YAML{line}") from None


def read_text(path, what: str = "parameter file", max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of a file a user names (a ``what``); ParameterError naming it if it
    cannot be read, is not a regular file, is larger than ``max_bytes`` or is
    not UTF-8.  Never blocks: a FIFO is opened non-blocking and refused."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise ParameterError(f"{path}: not a regular file; not a {what}")
        with os.fdopen(fd, "rb") as handle:
            raw = handle.read(max_bytes + 1)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if len(raw) > max_bytes:
        raise ParameterError(f"{path}: larger than {max_bytes} bytes; not a {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start})") from None

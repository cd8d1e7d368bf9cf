"""Parameter YAML as rcl reads it, safely: the loader and its one-line error.

``load_yaml`` is the project's one YAML loader for what a user writes
(parameter files, ``-p`` values, sweep specs, the parameter table): it reads
2e-4 and 1.0e9 as floats, as rcl's parser does (YAML 1.1 wants a dot and a
signed exponent), so that one file means the same to both; it refuses
aliases (``*name``: rcl's parser has none, and a tree of nested aliases can
expand a small file into billions of nodes) and duplicate keys (YAML forbids
them; PyYAML would keep the last silently).  ``read_text`` reads such a file,
refusing one too large or not UTF-8.  Nothing here imports ROS.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

#: A parameter file larger than this is refused before it is parsed.
MAX_FILE_BYTES = 1_000_000


class ParameterError(ValueError):
    """A parameter (or parameter file) a user got wrong; its text is one line."""


class _Refused(yaml.YAMLError):
    """What the loader refuses in a parameter file, with the line."""


class _ParamLoader(yaml.SafeLoader):
    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _Refused(
                f"line {event.start_mark.line + 1}: aliases (*{event.anchor}) "
                f"are not allowed in a parameter file"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key is not None and key in seen:
                raise _Refused(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
            seen.add(key)
        return super().construct_mapping(node, deep)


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


def read_text(path) -> str:
    """A parameter file's text; ParameterError naming it if it cannot be read,
    is larger than ``MAX_FILE_BYTES`` or is not UTF-8."""
    try:
        with Path(path).open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ParameterError(f"{path}: larger than {MAX_FILE_BYTES} bytes; not a parameter file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start})") from None

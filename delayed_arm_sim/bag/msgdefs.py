"""Complete ``ros2msg`` message definitions, as rosbag2 stores them in MCAP schemas.

rosbag2 (``rosbag2_cpp`` ``LocalMessageDefinitionSource::get_full_text``)
writes the root type's ``.msg`` text as read from disk, then, depth first and
for each not yet written dependency in sorted order, a newline, a line of 80
``=``, a line ``MSG: <type as named in the field>`` and that type's text.
Dependencies are the field types of a ``.msg`` that are not primitive; a bare
name (``Header``) is qualified with the package of the file that uses it.

The ``.msg`` files live in ``<prefix>/share/<package>/msg/``; the prefixes are
``AMENT_PREFIX_PATH`` and, for the pip-installed ROS wheels, ``sys.prefix``.
No ROS import.
"""

from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80

#: A field's type at the start of a line: ``pkg/Type`` in ``pkg/Type[] name``.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8",
    "int16", "uint16", "int32", "uint32", "int64", "uint64", "string",
})

_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")


class DefinitionError(LookupError):
    """A message definition could not be found; the text is one line."""


def search_prefixes() -> list[Path]:
    """Install prefixes to search: AMENT_PREFIX_PATH entries, then sys.prefix."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for extra in (sys.prefix, sys.base_prefix):
        if Path(extra) not in prefixes:
            prefixes.append(Path(extra))
    return prefixes


def _split(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def _find(type_name: str, suffix: str) -> Path | None:
    """``share/<pkg>/msg/<Type><suffix>`` of ``pkg/msg/Type`` (or ``pkg/Type``), if any."""
    package, namespace, name = _split(type_name)
    for prefix in search_prefixes():
        candidate = prefix / "share" / package / namespace / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


@lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    path = _find(type_name, ".msg")
    if path is None:
        package, namespace, name = _split(type_name)
        raise DefinitionError(
            f"no definition of {type_name}: {package}/{namespace}/{name}.msg not found under "
            f"share/ of AMENT_PREFIX_PATH or {sys.prefix}")
    return path.read_text(encoding="utf-8")


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, sorted as rosbag2 sorts them."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """The complete ``ros2msg`` text of ``type_name`` with all its dependencies."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionError(f"definition of {type_name} nests too deeply")
        text = _msg_text(name)
        result = text
        for dep in dependencies(text, _split(name)[0]):
            if dep not in seen:
                seen.add(dep)
                result += f"\n{SEPARATOR}\nMSG: {dep}\n" + append(dep, depth - 1)
        return result

    return append(type_name, 50)


# ---------------------------------------------------------------- type hashes

#: RIHS01 hashes of the loop's types in ROS 2 Jazzy, for an install that ships
#: no ``.json`` type descriptions; ``test_bag_msgdefs`` checks them against the
#: shipped files.
JAZZY_TYPE_HASHES = {
    "rosgraph_msgs/msg/Clock":
        "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "trajectory_msgs/msg/JointTrajectory":
        "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
}


@lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash rosbag2 stores (``type_description_hash``, channel
    metadata ``topic_type_hash``): from the shipped type description, else the
    vendored one, else "" (as rosbag2 writes for a type without one)."""
    import json

    try:
        path = _find(type_name, ".json")
    except DefinitionError:
        return ""
    if path is not None:
        try:
            hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
            for entry in hashes:
                if entry["type_name"] == _canonical(type_name):
                    return str(entry["hash_string"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    return JAZZY_TYPE_HASHES.get(_canonical(type_name), "")


def _canonical(type_name: str) -> str:
    package, namespace, name = _split(type_name)
    return f"{package}/{namespace}/{name}"

"""The docs' parameter tables and config/paper.yaml as the parameter table gives
them: the tests keep the files equal to these."""

from __future__ import annotations

import json
import os
import re

from delayed_arm_sim.core.params import SPECS, TREE_SECTIONS, Param


def _yaml_value(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, str) and re.fullmatch(r"[a-z_]+", value):
        return value
    return json.dumps(value)


def _meaning(p: Param, unit: bool = False) -> str:
    """Its text, with the unit if asked, and "(project)" if not the paper's."""
    unit_text = f" [{p.unit}]" if unit and p.unit else ""
    return p.text + unit_text + ("" if p.paper or p.ros else " (project)")


def parameter_table(section: str) -> str:
    """The Markdown table of one section, as README.md and docs/INTERFACES.md
    carry it (a test keeps them equal to this)."""
    rows = [
        "| parameter | default | unit | allowed | at run time | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for p in SPECS[section].values():
        allowed = p.bounds or " or ".join(p.choices) or p.pattern[1]
        each = "each " if p.type == "pair" and p.bounds else ""
        when = "rclpy's" if p.ros else "live" if p.live else "read-only"
        rows.append(
            f"| `{p.name}` | {_yaml_value(p.default)} | {p.unit} | {each}{allowed} | {when} | "
            f"{_meaning(p).replace('|', '&#124;')} |"
        )
    return "\n".join(rows)


def defaults_file_text() -> str:
    """The defaults as a ROS 2 parameter file, every parameter commented with
    its meaning and unit: config/paper.yaml after its opening comments."""
    lines: list[str] = []
    for section in TREE_SECTIONS:
        lines += [""] * bool(lines) + [f"{section}:", "  ros__parameters:"]
        opened: list[str] = []
        for p in SPECS[section].values():
            *groups, leaf = p.name.split(".")
            same = len(os.path.commonprefix([opened, groups]))
            lines += [f"    {'  ' * d}{group}:" for d, group in enumerate(groups[same:], same)]
            opened = groups
            entry = f"    {'  ' * len(groups)}{leaf}: {_yaml_value(p.default)}"
            lines.append(f"{entry:<39} # {_meaning(p, unit=True)}")
    return "\n".join(lines) + "\n"

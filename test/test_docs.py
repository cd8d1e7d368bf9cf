"""The repository carries its own documents, and they agree with the code.

- docs/MODEL.md and docs/INTERFACES.md exist; every mention of them is by
  their place in the repository, and no file names a path outside it;
- the parameter tables of README.md and docs/INTERFACES.md are the ones the
  schema (core/params.py) gives, for every section;
- docs/INTERFACES.md names every topic, command and second-wave name;
- package.xml names only rosdep keys rosdistro has (issue 12, item 6).
"""

from __future__ import annotations

import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from delayed_arm_sim.core.params import SCHEMA, parameter_table
from delayed_arm_sim.interface.topics import LOOP_TOPICS

REPO = Path(__file__).resolve().parents[1]
DOCS = {"MODEL.md": REPO / "docs" / "MODEL.md", "INTERFACES.md": REPO / "docs" / "INTERFACES.md"}


def tracked_text_files():
    try:
        names = subprocess.run(
            ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    names += [str(p.relative_to(REPO)) for p in DOCS.values()]
    for name in sorted(set(names)):
        path = REPO / name
        if path.suffix in (".png", ".mcap") or not path.is_file():
            continue
        try:
            yield name, path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue


def test_the_documents_are_in_the_repository():
    for path in DOCS.values():
        assert path.is_file(), path
        assert path.read_text(encoding="utf-8").startswith("# ")


def test_no_path_outside_the_repository_and_the_documents_cited_by_their_place():
    outside = re.compile(r"(?<![\w.])/(?:work|home|Users|root)/")
    bare = re.compile(r"(?<![\w/])(MODEL|INTERFACES)\.md")
    for name, text in tracked_text_files():
        if name == "test/test_docs.py":
            continue
        for number, line in enumerate(text.splitlines(), 1):
            assert not outside.search(line), f"{name}:{number}: {line.strip()}"
            if not name.startswith("docs/"):
                assert not bare.search(line), (
                    f"{name}:{number} cites {bare.search(line)[0]} without docs/: {line.strip()}"
                )


def _blocks(text):
    """{section: table} of the generated parameter tables in a Markdown text."""
    found = {}
    for match in re.finditer(r"<!-- parameters: (\S+) .*?-->\n((?:\|.*\n)+)", text):
        found[match[1]] = match[2].rstrip("\n")
    return found


@pytest.mark.parametrize("document", ["README.md", "docs/INTERFACES.md"])
def test_the_parameter_tables_are_the_schemas(document):
    blocks = _blocks((REPO / document).read_text(encoding="utf-8"))
    assert set(blocks) == set(SCHEMA), document
    for section, table in blocks.items():
        assert table == parameter_table(section), f"{document}: the {section} table"


def test_interfaces_names_every_topic_command_and_second_wave_name():
    text = DOCS["INTERFACES.md"].read_text(encoding="utf-8")
    names = [
        *LOOP_TOPICS,
        "delayed-arm run",
        "delayed-arm report",
        "delayed-arm play",
        "delayed-arm bench",
        "--headless --no-bag",
        "delayed-arm sweep",
        "results.csv",
        "feedback_delay",
        "command_delay",
        "controller.law",
        "pd_gravity",
        "computed_torque",
        "--foxglove-port",
        "/viewer/",
        "use_sim_time",
    ]
    for name in names:
        assert f"`{name}" in text or name in text, name
    for params in SCHEMA.values():
        for p in params:
            assert f"`{p.name}`" in text, p.name


def test_model_has_every_equation_and_reading():
    text = DOCS["MODEL.md"].read_text(encoding="utf-8")
    for eq in ("(5)", "(6)", "(8)", "(10)", "(15)", "(26)", "(30)", "(32)", "(67)", "(72)", "(76)"):
        assert eq in text, eq
    readings = re.findall(r"^\| (\d) \|", text, flags=re.M)
    assert readings == [str(n) for n in range(1, 10)]


#: Keys checked against ros/rosdistro rosdep/base.yaml and rosdep/python.yaml
#: (snapshot of 2026-08-22), and the ROS packages of Jazzy.  mcap-ros2-support
#: is a pip key whose package depends on PyPI "mcap".
ROSDISTRO_KEYS = {
    "python3-numpy",
    "python3-yaml",
    "python3-matplotlib",
    "python3-tqdm",
    "python3-numba",
    "mcap-ros2-support",
    "python3-pytest",
    "python3-hypothesis",
    "python3-rosbags-pip",
    "python3-websockets",
    "python3-protobuf",
}
ROS_PACKAGES = {
    "rclpy",
    "ament_index_python",
    "builtin_interfaces",
    "rosgraph_msgs",
    "sensor_msgs",
    "std_msgs",
    "trajectory_msgs",
    "rcl_interfaces",
}


def test_package_xml_names_only_keys_rosdep_resolves():
    root = ET.parse(REPO / "package.xml").getroot()
    keys = {e.text.strip() for e in root if e.tag.endswith("depend")}
    assert keys - ROS_PACKAGES <= ROSDISTRO_KEYS, keys - ROS_PACKAGES - ROSDISTRO_KEYS
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert "rosdep install --from-paths src --ignore-src -y\n" in readme
    assert "--skip-keys" not in readme

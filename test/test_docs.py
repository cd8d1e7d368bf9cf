"""The repository carries its own documents, and they agree with the code.

- README.md and docs/*.md cite documents by their place in the repository,
  no file names a path outside it, and every relative link resolves;
- every `delayed-arm` command and flag and every `make` target they show
  exists, and docs/INTERFACES.md names every executable, topic, subcommand
  and flag;
- the parameter tables of docs/INTERFACES.md are the ones the parameter
  table (core/parameters.yaml) gives, for every section;
- the README's ROS workspace commands keep the form the contract pins;
- package.xml names only rosdep keys rosdistro has.
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from delayed_arm_sim.cli import build_parser
from delayed_arm_sim.core.params import SPECS
from delayed_arm_sim.interface.topics import DELAYED_TOPICS, LOOP_TOPICS
from params_helpers import parameter_table

REPO = Path(__file__).resolve().parents[1]
DOCS = {"MODEL.md": REPO / "docs" / "MODEL.md", "INTERFACES.md": REPO / "docs" / "INTERFACES.md"}
#: The user's documents: the README and every page of docs/.
GUIDES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
#: The ROS executables, one launcher each (setup.py reads the same directory).
EXECUTABLES = sorted(p.name for p in (REPO / "launchers").iterdir())


def tracked_text_files():
    try:
        names = subprocess.run(
            ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    names += [str(p.relative_to(REPO)) for p in GUIDES]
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


@pytest.mark.parametrize("document", ["docs/INTERFACES.md"])
def test_the_parameter_tables_are_the_schemas(document):
    blocks = _blocks((REPO / document).read_text(encoding="utf-8"))
    assert set(blocks) == set(SPECS), document
    for section, table in blocks.items():
        assert table == parameter_table(section), f"{document}: the {section} table"


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """`delayed-arm`'s subcommand name -> its parser, from the real CLI."""
    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_interfaces_names_every_executable_topic_subcommand_and_flag():
    text = DOCS["INTERFACES.md"].read_text(encoding="utf-8")
    names = [f"`{name}`" for name in (*EXECUTABLES, *LOOP_TOPICS, *DELAYED_TOPICS)]
    names += ["`feedback_delay`", "`command_delay`", "`controller.law`", "/viewer/", "results.csv"]
    for name in names:
        assert name in text, name
    for command, parser in subcommands().items():
        assert f"delayed-arm {command}" in text, command
        for flag in (f for f in parser._option_string_actions if f.startswith("--")):
            assert re.search(rf"(?<![\w-]){flag}(?![\w-])", text), f"{command} {flag}"
    for params in SPECS.values():
        for name in params:
            assert f"`{name}`" in text, name


def test_model_has_every_equation_and_reading():
    text = DOCS["MODEL.md"].read_text(encoding="utf-8")
    for eq in ("(5)", "(6)", "(8)", "(10)", "(15)", "(26)", "(30)", "(32)", "(67)", "(72)", "(76)"):
        assert eq in text, eq
    readings = re.findall(r"^\| (\d) \|", text, flags=re.M)
    assert readings == [str(n) for n in range(1, 10)]


def code_pieces(text: str):
    """(piece, is_code_line) for what a Markdown text shows as code: every
    inline span, and every line of a code block without its `# comment` (a
    line that starts with `[` continues the command above it)."""
    prose, lines, fenced = [], [], False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced or (line.startswith("    ") and "`" not in line):
            code = re.sub(r"(^|\s)#(\s.*|$)", "", line).strip()
            if code.startswith("[") and lines:
                lines[-1] += " " + code
            elif code:
                lines.append(code)
            continue
        prose.append(line)
    for span in re.findall(r"`([^`]+)`", "\n".join(prose)):
        yield " ".join(span.split()), False
    for line in lines:
        yield line, True


def documented(program: str):
    """(document, what follows `program`, is_code_line) for every time a
    README.md or docs/*.md shows `program` followed by something."""
    start = re.compile(rf"(?<![\w-]){re.escape(program)}(?![\w-])")
    for doc in GUIDES:
        for piece, is_line in code_pieces(doc.read_text(encoding="utf-8")):
            for after in start.split(piece)[1:]:
                if after.strip():
                    yield doc.relative_to(REPO), after.strip(), is_line


def test_every_documented_delayed_arm_command_and_flag_exists():
    parsers, shown = subcommands(), set()
    for doc, after, is_line in documented("delayed-arm"):
        command = after.split()[0]
        if not re.fullmatch(r"[a-z][\w-]*", command):
            continue  # a placeholder: `delayed-arm COMMAND --help`
        assert command in parsers, f"{doc}: delayed-arm {after}"
        for flag in re.findall(r"(?<![\w-])--[a-z][\w-]*", after):
            assert flag in parsers[command]._option_string_actions, f"{doc}: delayed-arm {after}"
        # a concrete command line (no [options], | or UPPER placeholders) parses whole
        if is_line and not re.search(r"[][|…]|\.\.\.|\b[A-Z][A-Z_]*\b", after):
            try:
                build_parser().parse_args(shlex.split(after))
            except SystemExit:
                pytest.fail(f"{doc}: the parser refuses delayed-arm {after}")
        shown.add(command)
    readme = {c.split()[0] for d, c, _ in documented("delayed-arm") if d.name == "README.md"}
    assert readme >= set(parsers), f"the README shows no delayed-arm {set(parsers) - readme}"


def test_every_documented_make_target_exists():
    makefile = (REPO / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([\w-]+):(?!=)", makefile, flags=re.M))
    shown = set()
    for doc, after, _ in documented("make"):
        target = after.split()[0]
        assert target in targets, f"{doc}: make {after}"
        shown.add(target)
    assert {"run", "test", "lint", "bench", "install", "clean"} <= shown


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives a Markdown text's headings."""
    headings = re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_every_relative_link_resolves_inside_the_repository():
    for doc in GUIDES:
        text = doc.read_text(encoding="utf-8")
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue  # https:, mailto:
            path, _, anchor = target.partition("#")
            file = (doc.parent / path).resolve() if path else doc
            where = f"{doc.relative_to(REPO)}: ({target})"
            assert file.is_relative_to(REPO) and file.exists(), where
            if anchor:
                assert anchor in anchors(file.read_text(encoding="utf-8")), where


def test_every_python_file_the_documents_name_exists():
    for doc in GUIDES:
        for path in re.findall(r"[\w/]+/\w+\.py\b", doc.read_text(encoding="utf-8")):
            found = (REPO / path).is_file() or (REPO / "delayed_arm_sim" / path).is_file()
            assert found, f"{doc.relative_to(REPO)} names {path}"


def test_the_readme_starts_each_node_on_one_line_by_its_executable():
    """The contract: the README's "In a ROS 2 workspace" commands are lines
    that begin `ros2 run delayed_arm_sim <executable>`, each complete on one
    line, runnable as printed from the workspace root."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## In a ROS 2 workspace\n", 1)[1].split("\n## ", 1)[0]
    started = set()
    for line in (line.strip() for line in section.splitlines()):
        if not line.startswith("ros2 run"):
            continue
        match = re.match(r"ros2 run delayed_arm_sim (\S+)( |$)", line)
        assert match and match[1] in EXECUTABLES and not line.endswith("\\"), line
        started.add(match[1])
        for path in re.findall(r"--params-file (\S+)", line):
            assert (REPO / path.removeprefix("src/delayed_arm_sim/")).is_file(), line
    assert started >= {"plant", "reference", "controller", "recorder", "player"}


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
    "diagnostic_msgs",
    "rcl_interfaces",
}


def test_package_xml_names_only_keys_rosdep_resolves():
    root = ET.parse(REPO / "package.xml").getroot()
    keys = {e.text.strip() for e in root if e.tag.endswith("depend")}
    assert keys - ROS_PACKAGES <= ROSDISTRO_KEYS, keys - ROS_PACKAGES - ROSDISTRO_KEYS
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert "rosdep install --from-paths src --ignore-src -y\n" in readme
    assert "--skip-keys" not in readme

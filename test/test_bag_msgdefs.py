"""Full ``ros2msg`` definitions in rosbag2's MCAP schema layout (issue 6).

rosbag2 writes the root .msg text, then for each dependency (depth first,
sorted) a blank line, 80 '=', ``MSG: <type as written in the field>`` and its
text.  The expected field lines below are the .msg files' declarations written
out by hand.
"""

from __future__ import annotations

import pytest

from delayed_arm_sim.bag.msgdefs import DefinitionError, full_definition

SEP = "=" * 80


def declarations(text: str) -> list[str]:
    """Non-empty, non-comment lines, with separators and MSG: lines kept."""
    lines = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip() if not line.startswith("MSG:") else line
        if line:
            lines.append(" ".join(line.split()))
    return lines


def test_joint_state_holds_header_and_time_in_rosbag2_layout():
    text = full_definition("sensor_msgs/msg/JointState")
    assert declarations(text) == [
        "std_msgs/Header header",
        "string[] name",
        "float64[] position",
        "float64[] velocity",
        "float64[] effort",
        SEP,
        "MSG: std_msgs/Header",
        "builtin_interfaces/Time stamp",
        "string frame_id",
        SEP,
        "MSG: builtin_interfaces/Time",
        "int32 sec",
        "uint32 nanosec",
    ]
    # The main text is the file verbatim (it ends in a newline), then a newline,
    # then the two-line delimiter.
    assert text.startswith("# This is a message that holds data to describe the state")
    assert f"float64[] effort\n\n{SEP}\nMSG: std_msgs/Header\n# Standard metadata" in text
    assert f"string frame_id\n\n{SEP}\nMSG: builtin_interfaces/Time\n# This message" in text
    assert text.endswith("uint32 nanosec\n")


def test_dependencies_depth_first_in_sorted_order_each_once():
    # JointTrajectory: std_msgs/Header (-> Time) sorts before
    # trajectory_msgs/JointTrajectoryPoint (bare name, qualified) (-> Duration).
    text = full_definition("trajectory_msgs/msg/JointTrajectory")
    assert [line for line in text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: trajectory_msgs/JointTrajectoryPoint",
        "MSG: builtin_interfaces/Duration",
    ]
    assert text.count(SEP) == 4


def test_clock_has_time_only():
    text = full_definition("rosgraph_msgs/msg/Clock")
    assert declarations(text) == [
        "builtin_interfaces/Time clock",
        SEP,
        "MSG: builtin_interfaces/Time",
        "int32 sec",
        "uint32 nanosec",
    ]


@pytest.mark.parametrize("name", ["no_such_pkg/msg/Thing", "sensor_msgs/msg/NoSuchType",
                                  "not a type"])
def test_missing_definition_is_one_line(name):
    with pytest.raises(DefinitionError) as err:
        full_definition(name)
    assert "\n" not in str(err.value)
    assert name.split("/")[-1] in str(err.value) or name in str(err.value)


def test_vendored_type_hashes_equal_the_shipped_ones():
    """issue 12 item 5: the RIHS01 hashes of the loop types, as rosidl ships them in
    share/<pkg>/msg/<Type>.json, are what the bag records (and the fallback table)."""
    import json
    import sys
    from pathlib import Path

    from delayed_arm_sim.bag.msgdefs import JAZZY_TYPE_HASHES, type_description_hash

    for type_name, vendored in JAZZY_TYPE_HASHES.items():
        package, _, name = type_name.split("/")
        shipped = json.loads((Path(sys.prefix) / "share" / package / "msg" / f"{name}.json")
                             .read_text())["type_hashes"]
        (expected,) = [h["hash_string"] for h in shipped if h["type_name"] == type_name]
        assert vendored == expected
        assert type_description_hash(type_name) == expected

"""The files a viewer loads: the URDF, read by a URDF library (yourdfpy), not by
the package (its forward kinematics are the package's, the arm stands in a
vertical plane), and the Foxglove layout's plot ranges."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yourdfpy

from delayed_arm_sim.core.kinematics import forward_kinematics
from experiment_helpers import REPO

L_A, L_B = 0.36, 0.32                      # the paper's link lengths (config/paper.yaml)


@pytest.fixture(scope="module")
def robot():
    return yourdfpy.URDF.load(str(REPO / "urdf" / "two_link_arm.urdf"), load_meshes=False,
                              build_collision_scene_graph=False)


def test_joints_turn_freely(robot):
    assert {name: j.type for name, j in robot.joint_map.items()} == {
        "joint1": "continuous", "joint2": "continuous", "end_point_joint": "fixed"}


@pytest.mark.parametrize("q", [(0.0, 0.0), (math.pi / 2, 0.0), (0.3, -1.1), (-2.0, 2.5),
                               (1.5, 0.7)])
def test_forward_kinematics_in_the_vertical_plane(robot, q):
    robot.update_cfg({"joint1": q[0], "joint2": q[1]})
    x1, y1, x2, y2 = forward_kinematics(q[0], q[1], L_A, L_B)
    # the model's plane is the base's x-z plane: its y (against gravity) is z, up
    elbow = robot.get_transform("link2", "base")[:3, 3]
    end = robot.get_transform("end_point", "base")[:3, 3]
    np.testing.assert_allclose(elbow, (x1, 0.0, y1), atol=1e-12)
    np.testing.assert_allclose(end, (x2, 0.0, y2), atol=1e-12)


def test_straight_up_is_against_gravity(robot):
    robot.update_cfg({"joint1": math.pi / 2, "joint2": 0.0})
    np.testing.assert_allclose(robot.get_transform("end_point", "base")[:3, 3],
                               (0.0, 0.0, L_A + L_B), atol=1e-12)


def test_layout_ranges_show_the_paper_run_after_its_start():
    """u and the error on fixed ranges that hold the paper run after 1 s (the error:
    its second half), which its start-up peaks would squash: the signal fills at
    least a third of its range."""
    panels = json.loads((REPO / "docs" / "foxglove" / "layout.json").read_text())["configById"]
    metrics = json.loads((REPO / "docs" / "results" / "metrics.json").read_text())
    for panel, shown in (("Plot!u", "max_abs_effort_after_1s"),
                         ("Plot!error", "max_tracking_error")):
        low, high = panels[panel]["minYValue"], panels[panel]["maxYValue"]
        assert low == -high
        assert metrics[shown] < high <= 3 * metrics[shown], panel

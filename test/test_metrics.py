"""compute_metrics / write_metrics against numbers worked out by hand.

The run and its arithmetic are in report_helpers' docstring.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import report_helpers as rh  # noqa: E402

from delayed_arm_sim.report.metrics import compute_metrics, write_metrics  # noqa: E402

INTERFACE_KEYS = {"rms_tracking_error", "max_tracking_error", "max_abs_effort",
                  "max_abs_effort_after_1s", "steps", "sim_duration", "wall_time",
                  "real_time_factor"}


def test_hand_computed_run():
    m = compute_metrics(rh.recording())
    assert INTERFACE_KEYS <= set(m)
    for key, value in rh.EXPECTED.items():
        assert m[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    assert isinstance(m["steps"], int)
    json.dumps(m, allow_nan=False)            # plain Python numbers only, no numpy scalars
    # the window's first sample is the first at or after t_end / 2 = 1.25 s: 1.5 s exactly
    assert m["tracking_window_start"] == 1.5
    # a unit for every key that has one, and no key without a value
    assert m["units"]["tracking_window_start"] == m["units"]["sim_duration"] == "s"
    assert m["units"]["rms_tracking_error_joint2"] == m["units"]["max_abs_position"] == "rad"
    assert m["units"]["max_abs_effort_after_1s"] == "N·m"
    assert m["units"]["max_abs_velocity"] == "rad/s"
    assert "steps" not in m["units"] and set(m["units"]) <= set(m)
    assert m["reference_missing"] == 0
    assert m["unmatched_joint_states"] == 0 and m["unmatched_commands"] == 0
    # the last sample's error: (0.6, -0.8) -> 1.0
    assert m["final_tracking_error"] == pytest.approx(1.0)
    # per joint effort: joint 1 max(900, 50, 3, 7, 5, 0.5), after 1 s max(3, 7, 5, 0.5)
    assert m["max_abs_effort_joint1"] == 900.0 and m["max_abs_effort_after_1s_joint1"] == 7.0
    # joint 2 max(10, 60, 4, 2, 1, 6.5) = 60, after 1 s max(4, 2, 1, 6.5) = 6.5
    assert m["max_abs_effort_joint2"] == 60.0 and m["max_abs_effort_after_1s_joint2"] == 6.5
    # |q| largest at k = 0: q1 = 0 + 10
    assert m["max_abs_position"] == pytest.approx(10.0)
    # |q̇| = 0.1 k, largest 0.5
    assert m["max_abs_velocity"] == pytest.approx(0.5)
    assert m["max_W1_norm"] == pytest.approx(0.5) and m["max_W2_norm"] == pytest.approx(1.0)
    assert m["diagnostics_labels"] == ["W1_norm", "W2_norm", "Y"]


def test_sample_without_reference_is_left_out():
    rec = rh.recording()
    rec.y_r[5] = np.nan                       # k = 5 carries e = 1.0
    m = compute_metrics(rec)
    # left: k = 3, 4 -> rms sqrt((0.25 + 0.01) / 2) = sqrt(0.13), max 0.5
    assert m["rms_tracking_error"] == pytest.approx(math.sqrt(0.13))
    assert m["max_tracking_error"] == pytest.approx(0.5)
    assert m["tracking_samples"] == 2
    assert m["reference_missing"] == 1


def test_window_is_second_half_of_joint_state_time():
    # drop the last sample: t_end = 2.0, window t >= 1.0 -> k = 2, 3, 4
    rec = rh.recording()
    keep = slice(0, 5)
    rec = rh.recording(t_ns=rec.t_ns[keep], t=rec.t[keep], q=rec.q[keep], qdot=rec.qdot[keep],
                       effort_held=rec.effort_held[keep], y_r=rec.y_r[keep])
    m = compute_metrics(rec)
    # e = 6, 0.5, 0.1 -> rms sqrt((36 + 0.25 + 0.01) / 3) = sqrt(12.086666...)
    assert m["rms_tracking_error"] == pytest.approx(math.sqrt(36.26 / 3))
    assert m["max_tracking_error"] == pytest.approx(6.0)
    # the command at t = 2.5 s now answers no recorded sample
    assert m["unmatched_commands"] == 1


def test_no_wall_time_gives_no_real_time_factor():
    m = compute_metrics(rh.recording(wall_time=None))
    assert m["wall_time"] is None and m["real_time_factor"] is None
    assert m["sim_duration"] == pytest.approx(3.0)


def test_sim_duration_counts_held_intervals_with_gaps():
    # commands at k = 0, 1, 2, 5 only: 2.5 + 0.5 - 0 = 3.0 s span, 4 steps
    rec = rh.recording()
    idx = [0, 1, 2, 5]
    rec = rh.recording(t_u_ns=rec.t_u_ns[idx], t_u=rec.t_u[idx], u=rec.u[idx])
    m = compute_metrics(rec)
    assert m["steps"] == 4
    assert m["sim_duration"] == pytest.approx(3.0)
    assert m["real_time_factor"] == pytest.approx(2.0)
    assert m["unmatched_joint_states"] == 2


def test_after_1s_boundary_is_inclusive():
    # the command at exactly t = 1.0 s (k = 2, |u| up to 4) counts as "after 1 s"
    rec = rh.recording()
    rec.u[3:] = 0.0
    m = compute_metrics(rec)
    assert m["max_abs_effort_after_1s"] == 4.0


def test_diverged_run_writes_null(tmp_path):
    rec = rh.recording()
    rec.q[4] = np.inf
    rec.u[4] = np.nan
    m = compute_metrics(rec)
    assert m["rms_tracking_error"] is None
    path = write_metrics(tmp_path / "metrics.json", m)
    data = json.loads(path.read_text())           # strict JSON: no NaN/Infinity tokens
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()
    assert data["rms_tracking_error"] is None
    assert data["max_abs_effort"] is None


def test_write_metrics_sorted_and_indented(tmp_path):
    m = compute_metrics(rh.recording())
    path = write_metrics(tmp_path / "metrics.json", m)
    text = path.read_text()
    data = json.loads(text)
    for key, value in rh.EXPECTED.items():
        assert data[key] == pytest.approx(value), key
    top_keys = [line.strip().split('"')[1] for line in text.splitlines()
                if line.startswith('  "')]
    assert top_keys == sorted(top_keys) and len(top_keys) == len(data)
    assert text.startswith('{\n  "') and text.endswith("}\n")
    assert data["topic_counts"] == {"/effort_command": 6, "/joint_states": 6}

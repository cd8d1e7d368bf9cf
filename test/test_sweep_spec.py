"""The sweep spec: what is refused before anything runs, and the points in spec order."""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from delayed_arm_sim import cli
from delayed_arm_sim.core.params import DEFAULTS, load_parameter_file
from delayed_arm_sim.sweep.results import columns, read_rows, row_for, write_sorted
from delayed_arm_sim.sweep.spec import SpecError, load_spec

REPO = Path(__file__).resolve().parents[1]


def write_spec(tmp_path, doc, name="spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return path


def refusal(tmp_path, doc) -> str:
    with pytest.raises(SpecError) as info:
        load_spec(write_spec(tmp_path, doc))
    text = str(info.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------- refused


@pytest.mark.parametrize("doc, words", [
    ({"grid": {"controller.k9": [[1.0, 1.0]]}}, ["controller.k9", "unknown parameter"]),
    ({"grid": {"planet.gravity": [9.0]}}, ["planet.gravity", "unknown section"]),
    ({"grid": {"k3": [[1.0, 1.0]]}}, ["k3", "<section>.<parameter>"]),
    ({"grid": {"plant.delay": [1.0]}}, ["plant.delay", "group", "plant.delay.amplitude"]),
    ({"grid": {"plant.control_period": [0.0001]}}, ["plant.control_period",
                                                     "/**.control_period"]),
    ({"grid": {"controller.k3": [[1.0, 2.0, 3.0]]}}, ["controller.k3", "list of 2"]),
    ({"grid": {"controller.k3": [[-1.0, 2.0]]}}, ["controller.k3", "> 0"]),
    ({"grid": {"controller.nn.nodes": [10, 2.5]}}, ["controller.nn.nodes", "2.5", "integer"]),
    ({"grid": {"/**.control_period": [0.0002, "fast"]}}, ["control_period", "fast"]),
    ({"grid": {"controller.k3": [20.0, 20.0]}}, ["controller.k3", "20.0"]),
    ({"grid": {"/**.control_period": 0.0002}}, ["grid./**.control_period", "list of values"]),
    ({"grid": {"/**.control_period": []}}, ["grid./**.control_period", "no values"]),
    ({"grid": {}}, ["no points"]),
    ({"duration": 1.0}, ["no points"]),
    ({"random": {"count": 0, "seed": 1, "uniform": {"controller.k3": [[1, 1], [2, 2]]}}},
     ["no points"]),
    ({"grids": {"controller.k3": [[1.0, 1.0]]}}, ["grids", "unknown key"]),
    ({"duration": -1, "grid": {"controller.k3": [[1.0, 1.0]]}}, ["duration", "> 0"]),
    ({"duration": 0.0001, "grid": {"controller.k3": [[1.0, 1.0]]}},
     ["duration", "control period"]),
    ({"base": "missing.yaml", "grid": {"controller.k3": [[1.0, 1.0]]}},
     ["base", "missing.yaml", "cannot read"]),
    ({"random": {"count": 2, "seed": 1, "uniform": {"controller.k3": [[1.0], [2.0]]}}},
     ["random.uniform.controller.k3", "list of 2"]),
    ({"random": {"count": 2, "seed": 1, "uniform": {"controller.k3": [[3, 3], [2, 2]]}}},
     ["random.uniform.controller.k3", "low must not exceed high"]),
    ({"random": {"count": 2, "seeds": 1}}, ["random.seeds", "unknown key"]),
    ({"random": {"count": -1, "uniform": {"controller.rho": [0.01, 0.03]}}},
     ["random.count", ">= 0"]),
    ({"grid": {"controller.rho": [0.01]},
      "random": {"count": 2, "uniform": {"controller.rho": [0.01, 0.03]}}},
     ["controller.rho", "both"]),
    # each value passes alone, but not together: the point is named
    ({"grid": {"/**.control_period": [0.0002, 0.000001], "plant.delay.max": [1.5, 20.0]}},
     ["point 3", "/**.control_period=1e-06, plant.delay.max=20.0", "delay.max"]),
])
def test_refused_with_one_line_naming_it(tmp_path, doc, words):
    text = refusal(tmp_path, doc)
    for word in words:
        assert word in text, text


def test_not_yaml_and_not_a_mapping(tmp_path):
    assert "not valid YAML at line" in refusal(tmp_path, "grid: [unclosed\n  x: 1\n")
    assert "a mapping" in refusal(tmp_path, "- 1\n- 2\n")


def test_bad_spec_is_refused_by_the_command_before_anything_runs(tmp_path, capsys):
    spec = write_spec(tmp_path, {"grid": {"controller.k3": [[20.0, 20.0], [0.0, 1.0]]}})
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("delayed-arm sweep: ") and "controller.k3" in err
    assert not out.exists()


def test_an_existing_directory_is_refused_without_force(tmp_path, capsys):
    spec = write_spec(tmp_path, {"duration": 0.01, "grid": {"controller.k3": [[20.0, 20.0]]}})
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("point\n")
    assert cli.main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    (out / "notes.txt").write_text("mine")
    assert cli.main(["sweep", str(spec), "--out", str(out), "--force"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


def test_resume_refuses_another_sweep(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    first = write_spec(tmp_path, {"duration": 0.01, "grid": {"controller.k3": [[20.0, 20.0]]}},
                       "first.yaml")
    (out / "base.yaml").write_text((REPO / "config" / "paper.yaml").read_text())
    (out / "spec.yaml").write_text(yaml.safe_dump({"base": "base.yaml",
                                                   **yaml.safe_load(first.read_text())}))
    other = write_spec(tmp_path, {"duration": 0.02, "grid": {"controller.k3": [[20.0, 20.0]]}},
                       "other.yaml")
    assert cli.main(["sweep", str(other), "--out", str(out), "--resume"]) == 2
    assert "holds another sweep" in capsys.readouterr().err


# ---------------------------------------------------------------- points


def test_grid_points_in_product_order_of_the_keys_as_written(tmp_path):
    amplitudes = [[0.5, 0.2], [1.5, 0.7], [3.0, 1.4]]
    periods = [0.0001, 0.0002, 0.0004]
    spec = load_spec(write_spec(tmp_path, {
        "base": str(REPO / "config" / "paper.yaml"), "duration": 1.0,
        "grid": {"plant.delay.amplitude": amplitudes, "/**.control_period": periods}}))
    assert spec.keys == ["plant.delay.amplitude", "/**.control_period"]
    points = spec.points()
    assert [p.index for p in points] == list(range(9))
    assert [(p.values["plant.delay.amplitude"], p.values["/**.control_period"])
            for p in points] == list(itertools.product(amplitudes, periods))
    p5 = points[5]                                          # [1.5, 0.7] x 0.0004
    assert p5.tree["plant"]["delay"]["amplitude"] == [1.5, 0.7]
    assert p5.tree["/**"]["control_period"] == 0.0004
    # everything else is the base's
    assert p5.tree["plant"]["delay"]["frequency"] == DEFAULTS["plant"]["delay"]["frequency"]
    assert p5.tree["controller"] == load_parameter_file(REPO / "config" / "paper.yaml")["controller"]


def test_base_is_relative_to_the_spec_and_its_values_are_kept(tmp_path):
    (tmp_path / "params").mkdir()
    (tmp_path / "params" / "mine.yaml").write_text(
        "controller:\n  ros__parameters:\n    rho: 0.05\n")
    (tmp_path / "sweeps").mkdir()
    spec = load_spec(write_spec(tmp_path / "sweeps", {
        "base": "../params/mine.yaml", "grid": {"controller.beta": [5.0, 20.0]}}))
    assert spec.duration == 20.0                            # the default
    assert [p.tree["controller"]["rho"] for p in spec.points()] == [0.05, 0.05]
    assert [p.tree["controller"]["beta"] for p in spec.points()] == [5.0, 20.0]


def test_random_points_seeded_within_bounds_and_crossed_with_the_grid(tmp_path):
    doc = {"duration": 1.0,
           "grid": {"controller.beta": [5.0, 20.0]},
           "random": {"count": 3, "seed": 7, "uniform": {
               "controller.k3": [[20.0, 30.0], [40.0, 31.0]],
               "controller.rho": [0.01, 0.03]}}}
    points = load_spec(write_spec(tmp_path, doc)).points()
    assert len(points) == 6
    assert [p.values["controller.beta"] for p in points] == [5.0] * 3 + [20.0] * 3
    draws = [{k: p.values[k] for k in ("controller.k3", "controller.rho")} for p in points]
    assert draws[:3] == draws[3:]                 # the same draws in every grid cell
    assert len({json.dumps(d) for d in draws[:3]}) == 3
    for d in draws:
        assert 20.0 <= d["controller.k3"][0] <= 40.0 and 30.0 <= d["controller.k3"][1] <= 31.0
        assert 0.01 <= d["controller.rho"] <= 0.03
    # the documented draw order: key after key, draw after draw, from default_rng(seed)
    rng = np.random.default_rng(7)
    first_k3 = rng.uniform([20.0, 30.0], [40.0, 31.0]).tolist()
    first_rho = float(rng.uniform(0.01, 0.03))
    assert draws[0] == {"controller.k3": first_k3, "controller.rho": first_rho}
    again = load_spec(write_spec(tmp_path, doc, "again.yaml")).points()
    assert [p.values for p in again] == [p.values for p in points]
    other_seed = load_spec(write_spec(tmp_path, {**doc, "random": {**doc["random"], "seed": 8}},
                                      "seed8.yaml")).points()
    assert other_seed[0].values != points[0].values


def test_example_specs_load():
    counts = {}
    for path in sorted((REPO / "config" / "sweeps").glob("*.yaml")):
        counts[path.name] = len(load_spec(path).points())
    assert counts == {"delay_vs_period.yaml": 24, "disturbance_monte_carlo.yaml": 100,
                      "k3_vs_nn.yaml": 20,
                      "network_delay.yaml": 3 * 4 * 14}     # laws × T_s × delays


# ---------------------------------------------------------------- results.csv


def test_results_rows_round_trip_and_a_cut_last_line_is_dropped(tmp_path):
    spec = load_spec(write_spec(tmp_path, {"grid": {"plant.delay.amplitude": [[0.5, 0.2]],
                                                    "plant.delay_term": ["paper", "none"]}}))
    keys = spec.keys
    p0, p1 = spec.points()
    rows = {0: row_for(p0, keys, {"status": "ok", "rms_tracking_error": 0.1 + 0.2,
                                  "steps": 10, "sim_duration": 0.002, "wall_time": 1.5}),
            1: row_for(p1, keys, {"status": "diverged", "error": "plant diverged\nat t",
                                  "rms_tracking_error": float("nan"), "steps": 3})}
    path = tmp_path / "results.csv"
    write_sorted(path, keys, rows)
    with open(path, newline="") as f:
        table = list(csv.reader(f))
    assert table[0] == columns(keys)
    assert table[0][:5] == ["point", "plant.delay.amplitude", "plant.delay_term", "status",
                            "error"]
    assert table[1][:6] == ["0", "[0.5, 0.2]", "paper", "ok", "", repr(0.1 + 0.2)]
    assert table[2][:6] == ["1", "[0.5, 0.2]", "none", "diverged", "plant diverged at t", ""]
    assert read_rows(path, keys) == rows
    path.write_text(path.read_text() + "2,\"[0.5, 0.2]\",paper,o")      # killed mid-row
    assert read_rows(path, keys) == rows


# ---------------------------------------------------------------- figures, one point


def test_the_figure_follows_the_shape_of_the_sweep(tmp_path):
    from matplotlib.image import imread

    from delayed_arm_sim.sweep.figures import write_figures
    shapes = {
        "line": {"grid": {"controller.beta": [5.0, 10.0]}},
        "heatmap": {"grid": {"controller.beta": [5.0, 10.0], "controller.rho": [0.01, 0.02]}},
        "histogram": {"random": {"count": 3, "seed": 1,
                                 "uniform": {"controller.rho": [0.01, 0.03]}}},
        "none": {"grid": {"controller.beta": [5.0], "controller.rho": [0.01],
                          "controller.nn.width": [2.0]}},
        # three keys swept: small multiples (a single-valued key does not count)
        "panels": {"grid": {"controller.beta": [5.0, 10.0], "controller.rho": [0.01, 0.02],
                            "controller.nn.width": [2.0], "controller.filter.a": [0.001, 0.002, 0.003]}},
        # the network-delay map's axes: its own figure
        "delay_map": {"grid": {"controller.law": ["adaptive_nn", "pd_gravity", "computed_torque"],
                               "/**.control_period": [0.0002],
                               "feedback_delay.model": ["constant"],
                               "feedback_delay.delay": [0.0, 0.001]}},
    }
    for name, doc in shapes.items():
        spec = load_spec(write_spec(tmp_path, doc, f"{name}.yaml"))
        points = spec.points()
        rows = {p.index: row_for(p, spec.keys, {"status": "ok", "rms_tracking_error": 1e-3 * (i + 1),
                                                "max_tracking_error": 2e-3 * (i + 1)})
                for i, p in enumerate(points)}
        rows[0] = row_for(points[0], spec.keys, {"status": "diverged", "error": "plant diverged",
                                                 "sim_duration": 0.009})
        out = tmp_path / name
        out.mkdir()
        written = write_figures(spec, points, rows, out)
        if name == "none":
            assert written == []
            continue
        assert [p.name for p in written] == [f"sweep_{name}.png"]
        assert imread(written[0]).ndim == 3


def test_the_histogram_title_fits_and_counts_are_whole():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from delayed_arm_sim.sweep.figures import _Cell, _histogram
    spec = load_spec(REPO / "config" / "sweeps" / "disturbance_monte_carlo.yaml",
                     check_points=False)
    fig = _histogram(spec, _Cell(rms=[1e-3, 2e-3, 2.5e-3]))
    FigureCanvasAgg(fig).draw()
    ax, = fig.axes
    title = ax.title.get_window_extent()
    assert fig.bbox.x0 <= title.x0 and title.x1 <= fig.bbox.x1
    assert fig.bbox.y0 <= title.y0 and title.y1 <= fig.bbox.y1
    assert all(float(t).is_integer() for t in ax.get_yticks())


def test_set_and_duration_narrow_a_shipped_spec():
    """--set: a grid key swept over the one value given, any other key set in the
    base (VALUE as YAML); --duration replaces the spec's; the relative base still
    resolves (the spec stays where it is)."""
    path = REPO / "config" / "sweeps" / "network_delay.yaml"
    spec = load_spec(path, duration=0.5, sets={
        "controller.law": "pd_gravity", "feedback_delay.delay": "1e-3",
        "controller.k3": "[30.0, 31.0]"})
    assert spec.duration == 0.5
    assert spec.grid["controller.law"] == ["pd_gravity"]
    assert spec.grid["feedback_delay.delay"] == [0.001]            # YAML's 1e-3, a number
    points = spec.points()
    assert len(points) == 1 * 4 * 1 * 1
    assert all(p.tree["controller"]["k3"] == [30.0, 31.0] for p in points)
    assert all(p.tree["controller"]["law"] == "pd_gravity" for p in points)


def test_set_narrows_the_point_count_it_is_checked_by(tmp_path):
    """1001 × 1001 points are over the bound; --set of one key leaves 1001."""
    values = [10.0 + i / 1000 for i in range(1001)]
    path = write_spec(tmp_path, {"grid": {"controller.beta": values, "controller.rho": list(values)}})
    with pytest.raises(SpecError, match="1002001 points: at most 1000000"):
        load_spec(path)
    assert len(load_spec(path, sets={"controller.beta": "10.0"}).points()) == 1001


@pytest.mark.parametrize("key, value, needle", [
    ("controller.k9", "1", "--set controller.k9: unknown parameter controller.k9"),
    ("controller.k3", "[1.0, -1.0]", "controller.k3"),
    ("plant.disturbance.amplitude", "[0.1, 0.1]", "drawn at random"),
])
def test_a_bad_set_is_one_line_naming_it(key, value, needle):
    path = REPO / "config" / "sweeps" / "disturbance_monte_carlo.yaml"
    with pytest.raises(SpecError) as err:
        load_spec(path, sets={key: value})
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_run_point_turns_any_failure_into_one_line():
    from delayed_arm_sim.core.params import parameter_tree
    from delayed_arm_sim.sweep.execute import run_point
    tree = parameter_tree()
    del tree["controller"]
    result = run_point(tree, 0.01)
    assert result["status"] == "error"
    assert result["error"] and "\n" not in result["error"]
    assert result["task_seconds"] >= 0


@pytest.mark.processes
def test_a_point_runs_without_ros():
    """What a Dask worker imports to run a point: no rclpy."""
    import subprocess
    import sys
    code = ("import sys\n"
            "from delayed_arm_sim.core.params import parameter_tree\n"
            "from delayed_arm_sim.sweep.execute import run_point\n"
            "result = run_point(parameter_tree(), 0.01)\n"
            "assert result['status'] == 'ok', result\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_the_spec_as_run_is_the_same_sweep(tmp_path):
    """DIR/spec.yaml with DIR/base.yaml reloads to the same points (what --resume compares)."""
    from delayed_arm_sim.run.output import parameter_file_text
    from delayed_arm_sim.sweep.runner import spec_as_run_text
    spec = load_spec(REPO / "config" / "sweeps" / "disturbance_monte_carlo.yaml")
    (tmp_path / "base.yaml").write_text(parameter_file_text(spec.base_tree))
    (tmp_path / "spec.yaml").write_text(spec_as_run_text(spec))
    again = load_spec(tmp_path / "spec.yaml")
    assert again.as_run() == spec.as_run() and again.base_tree == spec.base_tree
    assert [p.values for p in again.points()] == [p.values for p in spec.points()]
    assert [p.tree for p in again.points()] == [p.tree for p in spec.points()]

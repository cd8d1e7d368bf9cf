"""delayed-arm report: a real bag in, hand-known metrics and four PNGs out; errors in one line."""

import json
import sys
from pathlib import Path

import pytest

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS

sys.path.insert(0, str(Path(__file__).parent))
import report_helpers as rh  # noqa: E402

from delayed_arm_sim import cli  # noqa: E402
from delayed_arm_sim.report import report as report_mod  # noqa: E402
from delayed_arm_sim.report.figures import FILES  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(argv):
    return cli.main(["report", *argv])


def assert_one_line_error(capsys, code, *needles):
    out, err = capsys.readouterr()
    assert code != 0
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("delayed-arm report: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def check_outputs(out_dir):
    data = json.loads((out_dir / "metrics.json").read_text())
    for key, value in rh.EXPECTED.items():
        assert data[key] == pytest.approx(value, rel=1e-12), key
    for name in FILES.values():
        assert (out_dir / name).read_bytes()[:8] == PNG_MAGIC, name
    return data


def test_report_into_the_bag_dir(tmp_path):
    bag = tmp_path / "run"
    rh.write_bag(bag)
    metrics = report_mod.report(bag)
    for key, value in rh.EXPECTED.items():
        assert metrics[key] == pytest.approx(value, rel=1e-12), key
    data = check_outputs(bag)
    assert data["topic_counts"] == {"/clock": 6, "/controller/diagnostics": 6,
                                    "/effort_command": 6, "/joint_states": 6, "/reference": 2}
    assert data["truncated"] is False


def test_cli_with_out_dir(tmp_path, capsys):
    bag = tmp_path / "run"
    rh.write_bag(bag)
    out = tmp_path / "report" / "deeper"
    assert run_cli([str(bag), "--out", str(out)]) == 0
    stdout, stderr = capsys.readouterr()
    assert stderr == ""
    assert "rms_tracking_error=0.648074 rad" in stdout       # sqrt(0.42)
    assert "max_abs_effort_after_1s=7 N·m" in stdout
    assert str(out / "metrics.json") in stdout
    check_outputs(out)
    assert not (bag / "metrics.json").exists()


def test_cli_on_the_mcap_file_itself(tmp_path, capsys):
    mcap_path = rh.write_bag(tmp_path / "run")
    assert run_cli([str(mcap_path)]) == 0
    check_outputs(mcap_path.parent)


def test_bag_without_wall_time(tmp_path):
    bag = tmp_path / "run"
    rh.write_bag(bag, wall_time=None)
    metrics = report_mod.report(bag)
    assert metrics["wall_time"] is None and metrics["real_time_factor"] is None
    assert metrics["sim_duration"] == pytest.approx(3.0)


def test_missing_bag(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert_one_line_error(capsys, run_cli([str(missing)]), str(missing), "does not exist")


def test_foreign_file(tmp_path, capsys):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "data.mcap").write_text("this is not a bag\n")
    assert_one_line_error(capsys, run_cli([str(bag)]), "data.mcap", "not an MCAP file")


def test_bag_lacking_a_topic(tmp_path, capsys):
    bag = tmp_path / "run"
    rh.write_bag(bag, skip_topics=("/effort_command",))
    assert_one_line_error(capsys, run_cli([str(bag)]), "/effort_command")
    assert not (bag / "metrics.json").exists()


def truncated_bag(tmp_path):
    bag = tmp_path / "run"
    mcap_path = rh.write_bag(bag, chunk_size=300)
    data = mcap_path.read_bytes()
    mcap_path.write_bytes(data[: len(data) * 6 // 10])   # the summary and footer are gone
    return bag


def test_truncated_bag_is_refused_with_the_count(tmp_path, capsys):
    bag = truncated_bag(tmp_path)
    line = assert_one_line_error(capsys, run_cli([str(bag)]), "truncated", "recovered")
    assert " messages" in line and line.endswith("; --recover reports them")
    assert not (bag / "metrics.json").exists()


def test_truncated_bag_reported_with_recover(tmp_path, capsys):
    bag = truncated_bag(tmp_path)
    assert run_cli([str(bag), "--recover"]) == 0
    _, stderr = capsys.readouterr()
    assert len(stderr.splitlines()) == 1 and "warning" in stderr and "recovered" in stderr
    data = json.loads((bag / "metrics.json").read_text())
    assert data["truncated"] is True
    assert "recovered" in data["bag_note"]


def test_unwritable_out_dir(tmp_path, capsys):
    bag = tmp_path / "run"
    rh.write_bag(bag)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert_one_line_error(capsys, run_cli([str(bag), "--out", str(blocker)]),
                          "cannot write report", str(blocker))


@pytest.mark.processes
def test_report_runs_where_rclpy_cannot_be_imported(tmp_path):
    """report decodes with the project's own CDR readers, no rclpy.  The
    installed ``delayed-arm`` runs with an ``rclpy`` package first on the path whose
    import fails; the metrics are the hand-derived ones."""
    import os
    import subprocess

    blocker = tmp_path / "no_rclpy" / "rclpy"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text(
        'raise ImportError("rclpy is made unimportable by this test")\n')
    bag = tmp_path / "run"
    rh.write_bag(bag)
    env = dict(os.environ, PYTHONPATH=str(blocker.parent))
    probe = subprocess.run([sys.executable, "-c", "import rclpy"], env=env,
                           capture_output=True, text=True)
    assert "made unimportable" in probe.stderr           # the blocker works
    delayed_arm = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "delayed-arm"
    done = subprocess.run([str(delayed_arm), "report", str(bag)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    check_outputs(bag)


def test_recover_reports_a_bag_with_one_damaged_chunk(tmp_path, capsys):
    """report refuses a damaged chunk in one line, and with
    --recover reports every other chunk (metrics: damaged_chunks)."""
    import io

    from mcap.reader import make_reader
    from mcap.records import MessageIndex
    from mcap.stream_reader import StreamReader

    from delayed_arm_sim.bag.headless_bag import write_headless_bag
    from delayed_arm_sim.core.params import experiment_configs, parameter_tree

    bag = tmp_path / "run"
    write_headless_bag(bag, rh.Synthetic(5000, 200_000, 5, DIAGNOSTIC_LABELS),
                       *experiment_configs(parameter_tree()), "", 1.0,
                       chunk_size=64 * 1024)                 # several chunks
    (path,) = bag.glob("*.mcap")
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 3
    data = bytearray(path.read_bytes())
    # the /joint_states samples chunk 2 holds, from its message index (the mcap library)
    states = next(c.id for c in summary.channels.values() if c.topic == "/joint_states")
    start = chunks[2].message_index_offsets[states]
    end = chunks[2].chunk_start_offset + chunks[2].chunk_length + chunks[2].message_index_length
    records = StreamReader(io.BytesIO(bytes(data[start:end])), skip_magic=True).records
    index = next(records)                  # the region ends without a footer: read one
    assert isinstance(index, MessageIndex) and index.channel_id == states
    lost = len(index.records)
    assert lost > 0
    data[chunks[2].chunk_start_offset + chunks[2].chunk_length - 7] ^= 0x55
    path.write_bytes(bytes(data))
    assert_one_line_error(capsys, run_cli([str(bag)]), "damaged chunk at byte")
    assert run_cli([str(bag), "--recover"]) == 0
    _, err = capsys.readouterr()
    assert "warning" in err and "1 damaged chunk skipped" in err
    metrics = json.loads((bag / "metrics.json").read_text())
    assert metrics["damaged_chunks"] == 1
    assert metrics["joint_state_samples"] == 5000 - lost

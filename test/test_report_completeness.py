"""``report`` refuses an incomplete recording in one line naming its first gap,
or, with ``--allow-incomplete``, reports it and says what is missing.

The run is report_helpers' six hand-made steps (T_s = 0.5 s); each case takes
messages out of it and names, by hand, the gap that must be reported.
"""

import json

import numpy as np
import pytest
from rclpy.serialization import serialize_message

import report_helpers as rh
from delayed_arm_sim import cli
from delayed_arm_sim.bag import RUN_METADATA, BagWriter
from delayed_arm_sim.report.completeness import first_gap
from delayed_arm_sim.report.metrics import METRICS_FILE


def write_bag(bag_dir, keep=lambda topic, t: True, run=None):
    writer = BagWriter(bag_dir)
    added = set()
    for topic, type_name, m, t in rh.run_messages():
        if topic not in added:
            writer.add_topic(topic, type_name)
            added.add(topic)
        if keep(topic, t):
            writer.write(topic, bytes(serialize_message(m)), t)
    writer.add_metadata(RUN_METADATA, {"wall_time": "1.5", **(run or {})})
    writer.close()
    return bag_dir


def without(topic, *ks):
    return lambda name, t: not (name == topic and t // rh.T_S_NS in ks)


CASES = {
    "the first commands": (without("/effort_command", 0, 1),
                           "no /effort_command for t = 0.0000 s"),
    "the first samples": (without("/joint_states", 0, 1),
                          "/joint_states starts at t = 1.0000 s, not 0"),
    "a sample in the middle": (without("/joint_states", 3),
                               "/joint_states lacks t = 1.5000 s (the first gap)"),
    # the first message's preview still covers t = 1.5 s
    "the second reference": (without("/reference", 3),
                             "no /reference sample for t = 2.0000 s"),
}


@pytest.mark.parametrize("keep, gap", CASES.values(), ids=CASES.keys())
def test_an_incomplete_bag_is_refused_in_one_line_naming_the_first_gap(tmp_path, capsys,
                                                                        keep, gap):
    bag = write_bag(tmp_path / "bag", keep)
    assert cli.main(["report", str(bag)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and gap in err and "--allow-incomplete" in err, err
    assert not (bag / METRICS_FILE).exists()


def test_allow_incomplete_reports_and_names_the_gap_in_metrics_and_titles(tmp_path, capsys,
                                                                        monkeypatch):
    from matplotlib.figure import Figure
    titles = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig",
                        lambda fig, *a, **k: (titles.append(fig.get_suptitle()),
                                              save(fig, *a, **k)))
    bag = write_bag(tmp_path / "bag", without("/effort_command", 0, 1))
    assert cli.main(["report", str(bag), "--allow-incomplete"]) == 0
    assert "incomplete" in capsys.readouterr().err
    metrics = json.loads((bag / METRICS_FILE).read_text())
    assert metrics["incomplete"] == "no /effort_command for t = 0.0000 s"
    assert metrics["steps"] == 4
    assert len(titles) >= 4
    for title in titles:
        assert "t = 0.0000–2.5000 s shown; no /effort_command for t = 0.0000 s" in title


def test_a_bag_holding_fewer_messages_than_the_run_announced_is_refused(tmp_path, capsys):
    announced = {"announced": json.dumps({"/joint_states": 6, "/controller/diagnostics": 8})}
    bag = write_bag(tmp_path / "bag", run=announced)
    assert cli.main(["report", str(bag)]) == 1
    assert "missed 2 of 8 /controller/diagnostics" in capsys.readouterr().err


def test_a_complete_bag_has_no_gap_and_no_incomplete_key(tmp_path):
    bag = write_bag(tmp_path / "bag", run={"announced": json.dumps({"/joint_states": 6})})
    assert cli.main(["report", str(bag)]) == 0
    assert "incomplete" not in json.loads((bag / METRICS_FILE).read_text())


def test_the_last_sample_may_be_unanswered_and_the_clock_count_must_fit():
    rec = rh.recording(t_u_ns=np.arange(5, dtype=np.int64) * rh.T_S_NS)
    assert first_gap(rec) is None                # the plant stopped waiting for u_5
    config = {"delayed_arm_sim/config": {"text": (
        "/**:\n  ros__parameters:\n    control_period: 0.5\n"
        "plant:\n  ros__parameters:\n    clock_rate: 1.0\n"
        "reference:\n  ros__parameters:\n    lookahead: 2.0\n")}}
    rec = rh.recording(metadata=config, topic_counts={"/clock": 2})
    # one /clock per two samples of 0.5 s: six samples make three
    assert first_gap(rec) == "/clock holds 2 messages, the 6 samples make 3"
    # /clock k goes out before sample k: a fourth (the run cut short after it) is whole
    assert first_gap(rh.recording(metadata=config, topic_counts={"/clock": 4})) is None

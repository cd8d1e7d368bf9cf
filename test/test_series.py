"""Recording.from_messages / load_recording: real CDR bytes in, the table's numbers out."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import report_helpers as rh  # noqa: E402

from delayed_arm_sim.report.recording import (  # noqa: E402
    Recording,
    SeriesError,
    load_recording,
)

JS = "sensor_msgs/msg/JointState"


def _serialize(m):
    from rclpy.serialization import serialize_message

    return bytes(serialize_message(m))


def _check_table(rec):
    k = np.arange(rh.STEPS)
    assert rec.t_ns.tolist() == (k * rh.T_S_NS).tolist()
    assert rec.t == pytest.approx(k * 0.5)
    assert rec.q.tolist() == [list(rh.q_at(i)) for i in k]
    assert rec.qdot.tolist() == [list(v) for v in rh.QDOT]
    assert rec.effort_held.tolist() == [list(v) for v in rh.HELD]
    assert rec.t_u_ns.tolist() == (k * rh.T_S_NS).tolist()
    assert rec.u.tolist() == [list(v) for v in rh.U]
    # y_r: the preview (99, 99) at 1.5 s lost to the second message's points[0]
    assert rec.t_ref_ns.tolist() == (k * rh.T_S_NS).tolist()
    assert rec.y_r.tolist() == [list(v) for v in rh.Y_R]
    assert rec.y_r_dot.tolist() == [[10 * a, 10 * b] for a, b in rh.Y_R]
    assert rec.y_r_ddot.tolist() == [[100 * a, 100 * b] for a, b in rh.Y_R]
    assert sorted(rec.diagnostics) == ["W1_norm", "W2_norm", "Y"]
    assert rec.diagnostics["W1_norm"] == pytest.approx(0.1 * k)
    assert rec.diagnostics["W2_norm"] == pytest.approx(0.2 * k)
    assert rec.diagnostics["Y"].tolist() == [1.0] * rh.STEPS
    assert rec.t_diag_ns.tolist() == (k * rh.T_S_NS).tolist()
    assert rec.control_period_ns == rh.T_S_NS


def test_messages_of_one_layout():
    rec = Recording.from_messages(rh.bag_messages())
    _check_table(rec)
    assert rec.topic_counts == {"/clock": 6, "/reference": 2, "/joint_states": 6,
                                "/effort_command": 6, "/controller/diagnostics": 6}


def test_other_joint_orders_are_not_the_loops():
    """A message naming the joints the other way round, or a third joint, is
    skipped and counted: this package writes JOINT_NAMES in order."""
    messages = rh.bag_messages()
    for i, m in enumerate(messages):
        if m.topic == "/joint_states" and m.log_time_ns == 2 * rh.T_S_NS:
            q, v, e = rh.q_at(2), rh.QDOT[2], rh.HELD[2]
            swapped = rh.joint_state(m.log_time_ns, q[::-1], v[::-1], e[::-1],
                                     names=("joint2", "joint1"))
            messages.insert(i, m._replace(data=_serialize(swapped)))
            break
    extra = rh.joint_state(0, effort=(*rh.U[0], 123.0), names=("joint1", "joint2", "gripper"))
    messages.insert(0, rh.Message("/effort_command", JS, 0, _serialize(extra)))
    rec = Recording.from_messages(messages)
    _check_table(rec)
    assert rec.foreign_messages == {"/joint_states": 1, "/effort_command": 1}


def test_many_messages_of_one_layout():
    """2000 samples through the columnar path: q1 = sin(k/100), q2 = k / 1000."""
    n = 2000
    messages = []
    for k in range(n):
        t = k * 200_000
        m = rh.joint_state(t, (math.sin(k / 100), k / 1000), (k * 1.0, -k * 1.0), (0.5, 0.25))
        messages.append(rh.Message("/joint_states", JS, t, _serialize(m)))
        messages.append(rh.Message("/effort_command", JS, t,
                                   _serialize(rh.joint_state(t, effort=(k * 2.0, 7.0)))))
    rec = Recording.from_messages(messages, required=())
    k = np.arange(n)
    assert rec.t_ns.tolist() == (k * 200_000).tolist()
    assert rec.q[:, 0].tolist() == [math.sin(i / 100) for i in k]
    assert rec.q[:, 1].tolist() == [i / 1000 for i in k]
    assert rec.qdot.tolist() == [[float(i), -float(i)] for i in k]
    assert rec.u.tolist() == [[2.0 * i, 7.0] for i in k]
    assert rec.control_period_ns == 200_000
    # no /reference: y_r is NaN everywhere, nothing is invented
    assert np.isnan(rec.y_r).all()


def test_bytes_from_an_independent_serializer():
    """CDR written by rosbags (zeroed padding, exact length) reads the same."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    messages = []
    for k in range(3):
        t = k * rh.T_S_NS
        sec, nanosec = divmod(t, 1_000_000_000)
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nanosec), frame_id="")
        msg = T[JS](header=header, name=["joint1", "joint2"],
                    position=np.array([k + 0.25, -k - 0.5]), velocity=np.array([1.0, 2.0]),
                    effort=np.array([3.0, 4.0]))
        messages.append(rh.Message("/joint_states", JS, t, bytes(store.serialize_cdr(msg, JS))))
    rec = Recording.from_messages(messages, required=())
    assert rec.q.tolist() == [[0.25, -0.5], [1.25, -1.5], [2.25, -2.5]]
    assert rec.qdot.tolist() == [[1.0, 2.0]] * 3


def test_reference_aligned_by_exact_nanoseconds():
    messages = rh.bag_messages()
    t_odd = 5 * rh.T_S_NS + 1                  # 1 ns after the last reference point
    messages.append(rh.Message("/joint_states", JS, t_odd,
                               _serialize(rh.joint_state(t_odd, (0.0, 0.0), (0, 0), (0, 0)))))
    rec = Recording.from_messages(messages)
    assert rec.t_ns[-1] == t_odd
    assert np.isnan(rec.y_r[-1]).all()
    assert rec.y_r[:-1].tolist() == [list(v) for v in rh.Y_R]


def test_diagnostics_of_another_type_are_refused_in_one_line():
    """No node writes Float64MultiArray diagnostics: such a bag is refused, naming the topic."""
    from std_msgs.msg import Float64MultiArray

    messages = [m for m in rh.bag_messages() if m.topic != "/controller/diagnostics"]
    messages.append(rh.Message("/controller/diagnostics", "std_msgs/msg/Float64MultiArray",
                               7, _serialize(Float64MultiArray(data=[0.5]))))
    with pytest.raises(SeriesError, match="^/controller/diagnostics: recorded as "
                                          "std_msgs/msg/Float64MultiArray, expected "
                                          "sensor_msgs/msg/JointState$"):
        Recording.from_messages(messages)


def test_other_encapsulations_are_refused_in_one_line():
    """A buffer in an encapsulation this package does not write (XCDR2 here)."""
    messages = [m._replace(data=b"\x00\x07" + m.data[2:]) if m.topic == "/reference" else m
                for m in rh.bag_messages()]
    with pytest.raises(SeriesError, match="^/reference: message logged at 0 ns is not valid "
                                          "CDR for trajectory_msgs/msg/JointTrajectory as "
                                          "this package writes it$"):
        Recording.from_messages(messages)


@pytest.mark.parametrize("topic", ["/joint_states", "/effort_command", "/reference"])
def test_missing_topic_is_named(topic):
    messages = [m for m in rh.bag_messages() if m.topic != topic]
    with pytest.raises(SeriesError) as err:
        Recording.from_messages(messages)
    assert str(err.value) == f"{topic}: no messages in the recording"


def test_wrong_type_and_bad_cdr():
    messages = rh.bag_messages()
    wrong = [m._replace(type_name="std_msgs/msg/String") if m.topic == "/joint_states" else m
             for m in messages]
    with pytest.raises(SeriesError, match="^/joint_states: recorded as std_msgs/msg/String, "
                                          "expected sensor_msgs/msg/JointState$"):
        Recording.from_messages(wrong)
    broken = [m._replace(data=m.data[:10]) if m.topic == "/effort_command" else m
              for m in messages]
    with pytest.raises(SeriesError) as err:
        Recording.from_messages(broken)
    assert str(err.value).startswith("/effort_command: message logged at 0 ns is not valid CDR")
    assert "\n" not in str(err.value)


def test_load_recording_from_a_bag(tmp_path):
    rh.write_bag(tmp_path / "bag")
    rec = load_recording(tmp_path / "bag")
    _check_table(rec)
    assert rec.wall_time == rh.WALL_TIME
    assert rec.topic_counts["/clock"] == 6
    assert rec.truncated is False


def test_load_recording_names_a_topic_not_in_the_bag(tmp_path):
    rh.write_bag(tmp_path / "bag", skip_topics=("/reference",))
    with pytest.raises(SeriesError, match=r"^/reference: topic not in bag "):
        load_recording(tmp_path / "bag")


def _rosbags_joint_states(n, *, position=True, velocity=True):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    datas = []
    for k in range(n):
        sec, nanosec = divmod(k * 200_000, 1_000_000_000)
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nanosec), frame_id="")
        empty = np.zeros(0)
        msg = T[JS](header=header, name=["joint1", "joint2"],
                    position=np.array([k * 0.5, 1.0]) if position else empty,
                    velocity=np.array([2.0, k * 0.25]) if velocity else empty,
                    effort=np.array([k * 1.0, -k * 1.0]))
        datas.append(bytes(store.serialize_cdr(msg, JS)))
    return datas


def test_empty_sequences_from_an_exact_length_writer():
    """An /effort_command without position/velocity, written without trailing bytes
    (rclpy's own serializer appends some for empty sequences)."""
    datas = _rosbags_joint_states(50, position=False, velocity=False)
    messages = [rh.Message("/effort_command", JS, k * 200_000, d) for k, d in enumerate(datas)]
    rec = Recording.from_messages(messages, required=())
    assert rec.u.tolist() == [[float(k), -float(k)] for k in range(50)]
    assert rec.t_u_ns.tolist() == [k * 200_000 for k in range(50)]


def test_columns_takes_one_layout_and_refuses_two():
    """The column decoder of interface/cdr.py (formerly experiment/cdr_columns.py)."""
    from delayed_arm_sim.interface import cdr

    def take(datas):
        layout = cdr.layout_of_joint_state(datas[0])
        return layout, layout.decode_column(datas)

    exact = _rosbags_joint_states(20, position=False, velocity=False)
    layout, col = take(exact)
    assert col.values["effort"][:, 0].tolist() == [float(k) for k in range(20)]
    assert layout.sizes == (0, 0, 2)
    assert col.values["nanosec"].tolist() == [k * 200_000 for k in range(20)]
    full = [_serialize(rh.joint_state(k, (k, 1.0), (2.0, 3.0), (4.0, 5.0))) for k in range(20)]
    assert take(full)[1].values["position"][:, 0].tolist() == [float(k) for k in range(20)]
    # one message with another joint name of the same length: not of that layout
    odd = full[:10] + [_serialize(rh.joint_state(10, (1, 1), (2, 3), (4, 5),
                                                 names=("joint1", "jointX")))] + full[11:]
    assert take(odd)[1].rows.tolist() == [k for k in range(20) if k != 10]
    # the report reads the rest and skips the odd message, which lacks joint2,
    # as not the loop's (issue 13 item 6: it used to refuse the whole recording)
    messages = [rh.Message("/joint_states", JS, k, d) for k, d in enumerate(odd)]
    rec = Recording.from_messages(messages, required=())
    assert rec.t_ns.tolist() == [k for k in range(20) if k != 10]
    assert rec.foreign_messages == {"/joint_states": 1}


def test_foreign_loop_messages_are_skipped_and_counted(tmp_path):
    """issue 13 item 6: messages that are not the loop's no longer refuse the bag:
    another joint set, a stamp between two steps, a second message at a taken stamp
    (a NaN one loses to the finite one whichever came first); metrics count them."""
    import json

    from delayed_arm_sim.bag import BagWriter
    from delayed_arm_sim.report.metrics import compute_metrics

    period = rh.T_S_NS
    good = rh.bag_messages()
    foreign = [
        rh.Message("/effort_command", JS, 2 * period, _serialize(
            rh.joint_state(2 * period, effort=(float("nan"), 1.0)))),          # NaN twin, first
        rh.Message("/joint_states", JS, period + 7, _serialize(
            rh.joint_state(period + 7, (1.0, 1.0), (0.0, 0.0), (0.0, 0.0)))),   # off the grid
        rh.Message("/joint_states", JS, 3 * period, _serialize(
            rh.joint_state(3 * period, (9.0, 9.0), (0.0, 0.0), (0.0, 0.0),
                           names=("a", "b")))),                              # other joints
        rh.Message("/effort_command", JS, 4 * period, _serialize(
            rh.joint_state(4 * period, effort=(123.0, 456.0)))),             # later twin
    ]
    messages = sorted(foreign[:1] + good + foreign[1:], key=lambda m: m.log_time_ns)
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        for topic in dict.fromkeys(m.topic for m in messages):
            writer.add_topic(topic, next(m.type_name for m in messages if m.topic == topic))
        writer.add_metadata("delayed_arm_sim/config", {"path": "", "text": json.dumps(
            {"/**": {"ros__parameters": {"control_period": period / 1e9}}})})
        for m in messages:
            writer.write(m.topic, m.data, m.log_time_ns)
    rec = load_recording(bag)
    _check_table(rec)
    assert rec.foreign_messages == {"/joint_states": 2, "/effort_command": 2}
    assert compute_metrics(rec)["foreign_messages"] == rec.foreign_messages
    # without the run's control period (no config in the bag) the grid is not checked
    rec = Recording.from_messages(messages)
    assert rec.foreign_messages == {"/joint_states": 1, "/effort_command": 2}

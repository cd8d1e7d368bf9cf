"""The hand-made CDR layouts against rclpy's own (Fast CDR) serializer.

Byte equality is not the test: Fast CDR leaves alignment padding as it finds
it in memory and may append trailing padding.  The test is that each side
reads what the other wrote: rclpy deserializes our bytes to the intended
message, and our readers take rclpy's bytes to the intended values.
"""

import math

import pytest
from builtin_interfaces.msg import Duration
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from delayed_arm_sim.interface import cdr
from delayed_arm_sim.ros import wire

NAMES = ("joint1", "joint2")
LABELS = tuple(f"signal_{i}.joint{1 + i % 2}" for i in range(17))   # odd lengths: padding


def joint_state(names, stamp=(12, 345), position=(), velocity=(), effort=()):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.name = list(names)
    m.position, m.velocity, m.effort = list(position), list(velocity), list(effort)
    return m


@pytest.mark.parametrize("names, present", [
    (NAMES, (True, True, True)),          # /joint_states
    (NAMES, (False, False, True)),        # /effort_command
    (LABELS, (True, False, False)),       # /controller/diagnostics
    ((), (True, True, True)),
])
def test_joint_state_encoder_is_read_by_rclpy(names, present):
    n = len(names)
    values = [tuple(0.25 * i - j for i in range(n)) if has else () for j, has in
              enumerate(present)]
    ours = cdr.JointStateEncoder(names, *present).encode(
        12 * 10**9 + 345, *(v if has else None for v, has in zip(values, present)))
    assert deserialize_message(ours, JointState) == joint_state(names, (12, 345), *values)


@pytest.mark.parametrize("names, present", [
    (NAMES, (True, True, True)), (NAMES, (False, False, True)), (LABELS, (True, False, False))])
def test_readers_take_rclpy_bytes(names, present):
    n = len(names)
    values = [tuple(1.5 * i + j + 0.125 for i in range(n)) if has else ()
              for j, has in enumerate(present)]
    data = serialize_message(joint_state(names, (7, 999_999_999), *values))
    expected = (7 * 10**9 + 999_999_999, tuple(names), *values)
    assert cdr.read_joint_state(data) == expected
    assert cdr.JointStateReader(names, *present).read(data) == expected


def test_fast_reader_falls_back_for_other_layouts():
    reader = cdr.JointStateReader(NAMES)                       # expects 2+2+2 values
    swapped = serialize_message(joint_state(("joint2", "joint1"), position=(1.0, 2.0)))
    assert reader.read(swapped) == (12 * 10**9 + 345, ("joint2", "joint1"), (1.0, 2.0), (), ())
    longer = serialize_message(joint_state(NAMES, position=(1.0, 2.0, 3.0),
                                           velocity=(0.0, 0.0), effort=(0.0, 0.0)))
    assert reader.read(longer)[2] == (1.0, 2.0, 3.0)


def test_non_finite_values_survive():
    data = cdr.JointStateEncoder(NAMES, False, False, True).encode(0, effort=(math.nan, -math.inf))
    m = deserialize_message(data, JointState)
    assert math.isnan(m.effort[0]) and m.effort[1] == -math.inf


def test_clock_both_ways():
    c = Clock()
    c.clock.sec, c.clock.nanosec = 3, 7
    assert deserialize_message(cdr.ClockEncoder().encode(3 * 10**9 + 7), Clock) == c
    assert cdr.stamp_ns(serialize_message(c)) == 3 * 10**9 + 7


def test_joint_trajectory_both_ways():
    offsets = [j * 200_000 for j in range(5)] + [1_500_000_000]   # one offset past a second
    samples = [((0.1 * j, -0.2), (0.3, 0.4 * j), (0.5, -0.6 * j)) for j in range(6)]
    m = JointTrajectory()
    m.header.stamp.sec = 1
    m.joint_names = list(NAMES)
    for (y, yd, ydd), offset in zip(samples, offsets):
        p = JointTrajectoryPoint(positions=list(y), velocities=list(yd), accelerations=list(ydd))
        p.time_from_start = Duration(sec=offset // 10**9, nanosec=offset % 10**9)
        m.points.append(p)
    ours = cdr.JointTrajectoryEncoder(NAMES, offsets).encode(10**9, samples)
    assert deserialize_message(ours, JointTrajectory) == m
    t, names, points = cdr.read_joint_trajectory(serialize_message(m))
    assert (t, names) == (10**9, NAMES)
    assert points == [(o, y, yd, ydd) for (y, yd, ydd), o in zip(samples, offsets)]


def test_trajectory_reader_fast_path_reads_the_values_sent():
    """The reader that learns the reference's layout gives, for the first buffer
    (generic reader) and the next ones (fast path), the samples that were encoded;
    a buffer whose names or time_from_start differ is read as what it says."""
    offsets = [j * 200_000 for j in range(4)] + [1_500_000_000]
    reader = cdr.JointTrajectoryReader()
    for k in range(3):
        samples = [((0.1 * j + k, -0.2), (0.3, 0.4 * j - k), (0.5 * k, -0.6 * j))
                   for j in range(5)]
        data = cdr.JointTrajectoryEncoder(NAMES, offsets).encode(k * 10**9 + 7, samples)
        assert wire.joint_trajectory(data, reader) == (
            k * 10**9 + 7, NAMES, [(o, y, yd, ydd) for (y, yd, ydd), o in zip(samples, offsets)])
    samples = [((1.0, 2.0), (3.0, 4.0), (5.0, 6.0))] * 5
    shifted = [o + 100 for o in offsets]                 # same length, other durations
    data = cdr.JointTrajectoryEncoder(NAMES, shifted).encode(5, samples)
    assert [p[0] for p in wire.joint_trajectory(data, reader)[2]] == shifted
    swapped = cdr.JointTrajectoryEncoder(NAMES[::-1], offsets).encode(5, samples)
    assert wire.joint_trajectory(swapped, reader)[1] == NAMES[::-1]
    # a buffer of the learnt length with a broken count is not taken for the layout
    wire.joint_trajectory(data, reader)                  # learnt again
    broken = bytearray(data)
    broken[12:16] = (999).to_bytes(4, "little")          # frame_id's length
    with pytest.raises(wire.MalformedMessage):
        wire.joint_trajectory(bytes(broken), reader)


def test_big_endian_buffer_is_read():
    # CDR_BE by hand: offsets from the end of the 4-byte encapsulation header
    be = lambda v: v.to_bytes(4, "big")                               # noqa: E731
    data = (b"\x00\x00\x00\x00"
            + be(5) + be(6)                       # 0: stamp sec, nanosec
            + be(1) + b"\x00" + b"\x00" * 3       # 8: frame_id "" (length 1), pad to 16
            + be(0)                               # 16: no names
            + be(1) + bytes.fromhex("4004000000000000")   # 20: position [2.5] at 24
            + be(0) + be(0))                      # 32, 36: no velocity, no effort
    assert cdr.read_joint_state(data) == (5 * 10**9 + 6, (), (2.5,), (), ())


def test_malformed_and_foreign_buffers():
    reader = cdr.JointStateReader(NAMES)
    with pytest.raises(wire.MalformedMessage):
        wire.joint_state(reader, b"\x00\x01\x00\x00\x01")
    # XCDR2 encapsulation (0x0007... not plain CDR): handed to rclpy, which rejects junk
    assert cdr.read_joint_state(b"\x00\x07\x00\x00" + b"\x00" * 8) is None


# ---------------------------------------------------------------- columns


def test_encoded_column_rows_are_read_by_rclpy():
    import numpy as np

    t = np.array([0, 1, 999_999_999, 10**9, 12 * 10**9 + 345], dtype=np.int64)
    q = np.arange(10, dtype=float).reshape(5, 2) * 0.5
    qd, e = -q, q + 0.25
    rows = cdr.JointStateEncoder(NAMES).encode_column(t, q, qd, e)
    for k in range(5):
        m = deserialize_message(rows[k].tobytes(), JointState)
        assert m == joint_state(NAMES, divmod(int(t[k]), 10**9), q[k], qd[k], e[k])
    diag = np.arange(5 * 17, dtype=float).reshape(5, 17)
    rows = cdr.JointStateEncoder(LABELS, True, False, False).encode_column(t, position=diag)
    assert deserialize_message(rows[3].tobytes(), JointState) == joint_state(
        LABELS, (1, 0), diag[3])
    offsets = [0, 200_000, 1_500_000_000]
    y = np.arange(5 * 3 * 2, dtype=float).reshape(5, 3, 2)
    rows = cdr.JointTrajectoryEncoder(NAMES, offsets).encode_column(t, y, 2 * y, 3 * y)
    m = deserialize_message(rows[4].tobytes(), JointTrajectory)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345)
    assert [list(p.positions) for p in m.points] == y[4].tolist()
    assert [list(p.accelerations) for p in m.points] == (3 * y[4]).tolist()
    assert [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
            for p in m.points] == offsets
    clocks = cdr.ClockEncoder().encode_column(t)
    assert [cdr.stamp_ns(r.tobytes()) for r in clocks] == t.tolist()


def test_decode_column_takes_rclpy_bytes_and_leaves_other_layouts():
    import numpy as np

    datas = [serialize_message(joint_state(NAMES, (k, 7), (k, -k), (), (0.5 * k, 1.0)))
             for k in range(30)]
    datas[4] = serialize_message(joint_state(("joint2", "joint1"), (4, 7), (4, -4), (),
                                             (2.0, 1.0)))
    datas[9] = serialize_message(joint_state(NAMES, (9, 7), (9, -9), (1.0, 1.0), (4.5, 1.0)))
    layout = cdr.layout_of_joint_state(datas[0])
    assert layout.sizes == (2, 0, 2) and layout.names == NAMES
    column = layout.decode_column(datas)
    rows = [k for k in range(30) if k not in (4, 9)]
    assert column.rows.tolist() == rows
    assert cdr.stamps_ns(column.values).tolist() == [k * 10**9 + 7 for k in rows]
    assert column.values["position"].tolist() == [[k, -k] for k in rows]
    assert column.values["effort"][:, 0].tolist() == [0.5 * k for k in rows]
    # the same numbers as one message at a time
    for i, k in enumerate(rows):
        t, names, p, v, e = cdr.read_joint_state(datas[k])
        assert (t, names, p, e) == (int(cdr.stamps_ns(column.values)[i]), NAMES,
                                    tuple(column.values["position"][i]),
                                    tuple(column.values["effort"][i]))
        assert v == ()
    assert np.isfinite(column.values["effort"]).all()


def test_trajectory_layout_from_rclpy_bytes():
    m = JointTrajectory()
    m.header.stamp.sec = 3
    m.joint_names = list(NAMES)
    for j in range(4):
        p = JointTrajectoryPoint(positions=[j, -j], velocities=[2.0 * j, 0.0],
                                 accelerations=[0.0, 3.0 * j])
        p.time_from_start = Duration(sec=0, nanosec=j * 200_000)
        m.points.append(p)
    data = serialize_message(m)
    layout = cdr.layout_of_joint_trajectory(data)
    column = layout.decode_column([data, data])
    assert column.rows.tolist() == [0, 1]
    assert column.values["p3.positions"].tolist() == [[3.0, -3.0]] * 2
    assert cdr.stamps_ns(column.values, "p2.").tolist() == [400_000] * 2
    ours = layout.encode(3 * 10**9, [((j, -j), (2.0 * j, 0.0), (0.0, 3.0 * j))
                                     for j in range(4)])
    assert deserialize_message(ours, JointTrajectory) == m   # padding aside, the same


@pytest.mark.processes
def test_cdr_module_imports_no_ros(tmp_path):
    """interface/cdr.py, the interfaces, the bag code and the report's decoding import no rclpy."""
    import subprocess
    import sys

    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('rclpy', 'rosgraph_msgs', 'sensor_msgs'):\n"
            "            raise ImportError('no ROS here: ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import delayed_arm_sim.interface.cdr, delayed_arm_sim.interface.topics\n"
            "import delayed_arm_sim.bag.headless_bag, delayed_arm_sim.report.recording\n"
            "import delayed_arm_sim.report.report\n"
            "print(sorted(m for m in sys.modules if m.startswith(('rclpy', 'sensor_msgs'))))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=str(tmp_path.parent), env={"PYTHONPATH": str(
                              __import__("pathlib").Path(__file__).resolve().parents[1])})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"

"""Bags that are cut short, foreign, missing or in the way (issue 6).

A killed recorder leaves an MCAP file without its summary and footer; what
complete chunks hold must come back, and the error must say how much.  The
expected count is taken from the intact file's chunk index, read with the
``mcap`` library.
"""

from __future__ import annotations

import shutil

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import breakup_chunk
from mcap.records import Chunk, Message
from mcap.data_stream import ReadDataStream
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from delayed_arm_sim.bag import BagError, BagWriteError, BagWriter, open_bag

T_S = 200_000
N = 400


def clock(t_ns):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


@pytest.fixture
def full_bag(tmp_path):
    writer = BagWriter(tmp_path / "full", chunk_size=1024)       # many small chunks
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for k in range(N):
        writer.write("/clock", serialize_message(clock(k * T_S)), k * T_S)
    writer.close()
    return tmp_path / "full"


def chunk_layout(mcap_file):
    """[(end offset of the chunk record, messages in it)], via the mcap library."""
    layout = []
    with open(mcap_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            count = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            layout.append((index.chunk_start_offset + index.chunk_length, count))
    return layout


def truncated_copy(full_bag, tmp_path, size):
    bag = tmp_path / "cut"
    bag.mkdir()
    data = (full_bag / "full_0.mcap").read_bytes()
    (bag / "cut_0.mcap").write_bytes(data[:size])       # no metadata.yaml: killed before close
    return bag


@pytest.mark.parametrize("whole_chunks", [0, 1, 5])
def test_truncated_file_recovers_complete_chunks(full_bag, tmp_path, whole_chunks):
    layout = chunk_layout(full_bag / "full_0.mcap")
    assert len(layout) > 6
    # Cut 10 bytes into the chunk after the first ``whole_chunks`` ones.
    cut = (layout[whole_chunks - 1][0] if whole_chunks else layout[0][0] - 300) + 10
    expected = sum(count for _, count in layout[:whole_chunks])
    bag = truncated_copy(full_bag, tmp_path, cut)

    with pytest.raises(BagError) as err:
        open_bag(bag)
    text = str(err.value)
    assert "\n" not in text
    assert f"truncated: recovered {expected} messages" in text
    assert err.value.recovered == expected
    if expected:
        last = (expected - 1) * T_S
        assert err.value.end_time_ns == last
        assert f"up to t={last / 1e9:.3f} s" in text

    recovered = open_bag(bag, recover=True)
    assert recovered.truncated
    assert recovered.note.startswith(f"truncated: recovered {expected} messages")
    assert [m.log_time_ns for m in recovered.messages()] == [k * T_S for k in range(expected)]
    assert recovered.topics == {"/clock": ("rosgraph_msgs/msg/Clock", expected)} or expected == 0


def test_truncated_in_summary_keeps_every_message(full_bag, tmp_path):
    """Cut after the data section: all chunks are whole, only the index is lost."""
    layout = chunk_layout(full_bag / "full_0.mcap")
    bag = truncated_copy(full_bag, tmp_path, layout[-1][0] + 40)
    with pytest.raises(BagError, match=f"recovered {N} messages"):
        open_bag(bag).messages()
    assert len(list(open_bag(bag, recover=True).messages())) == N


def test_finished_bag_is_not_truncated(full_bag):
    bag = open_bag(full_bag)
    assert not bag.truncated and bag.note is None
    assert bag.message_count == N


def test_foreign_file_is_one_line_error(tmp_path):
    bag = tmp_path / "foreign"
    bag.mkdir()
    (bag / "foreign_0.mcap").write_bytes(b"SQLite format 3\x00" + bytes(200))
    with pytest.raises(BagError) as err:
        open_bag(bag)
    assert str(err.value) == f"{bag / 'foreign_0.mcap'} is not an MCAP file"


def test_empty_mcap_file(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="is empty"):
        open_bag(tmp_path / "e.mcap")


@pytest.mark.parametrize("setup, message", [
    (lambda p: None, "does not exist"),
    (lambda p: p.mkdir(), "has no metadata.yaml and no .mcap file"),
    (lambda p: (p.mkdir(), (p / "metadata.yaml").write_text(":::\n- [")),
     "not a rosbag2 metadata file"),
    (lambda p: (p.mkdir(), (p / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  storage_identifier: mcap\n"
        "  relative_file_paths: [gone_0.mcap]\n")),
     "listed file gone_0.mcap is missing"),
    (lambda p: (p.mkdir(), (p / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n"
        "  relative_file_paths: [x_0.db3]\n")),
     "storage 'sqlite3' is not supported"),
])
def test_unreadable_bags_are_one_line_errors(tmp_path, setup, message):
    bag = tmp_path / "bag"
    setup(bag)
    with pytest.raises(BagError) as err:
        open_bag(bag)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_unknown_topic_is_refused(full_bag):
    with pytest.raises(BagError, match="topic /nope is not in bag"):
        open_bag(full_bag).messages(["/nope"])


def test_writer_refuses_non_empty_or_unwritable_output(tmp_path, full_bag):
    with pytest.raises(BagWriteError, match="exists and is not an empty directory"):
        BagWriter(full_bag)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(BagWriteError) as err:
        BagWriter(blocker / "bag")
    assert "cannot write bag" in str(err.value) and "\n" not in str(err.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    BagWriter(empty).close()                      # an existing empty directory is fine
    assert open_bag(empty).message_count == 0


def test_unknown_type_is_refused_by_writer(tmp_path):
    writer = BagWriter(tmp_path / "b")
    with pytest.raises(BagWriteError, match="no definition of no_pkg/msg/X"):
        writer.add_topic("/x", "no_pkg/msg/X")
    writer.close()
    shutil.rmtree(tmp_path / "b")


def test_damaged_chunk_in_finished_file_is_one_line_error(full_bag):
    layout = chunk_layout(full_bag / "full_0.mcap")
    path = full_bag / "full_0.mcap"
    data = bytearray(path.read_bytes())
    middle = layout[2][0] - 20                     # inside chunk 2's compressed records
    data[middle:middle + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    bag = open_bag(full_bag)                       # the summary is intact
    with pytest.raises(BagError) as err:
        list(bag.messages())
    assert str(err.value).startswith(f"{path}: damaged chunk at byte ")


def _flip(path, offset):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("which", [0, 3, -1])
def test_recover_reads_every_intact_chunk_of_a_finished_file(full_bag, which):
    """issue 13 item 12: one flipped byte inside one chunk loses that chunk only."""
    path = full_bag / "full_0.mcap"
    layout = chunk_layout(path)
    end, lost = layout[which]
    _flip(path, end - 5)                           # inside that chunk's compressed records
    starts = [0] + [sum(c for _, c in layout[:i + 1]) for i in range(len(layout))]
    first = starts[which if which >= 0 else len(layout) - 1]
    expected = [k * T_S for k in range(N) if not first <= k < first + lost]
    bag = open_bag(full_bag, recover=True)
    assert [m.log_time_ns for m in bag.messages()] == expected
    assert len(bag.damaged) == 1
    assert bag.note.startswith(f"damaged: recovered {N - lost} messages")
    assert "1 damaged chunk skipped (at byte " in bag.note
    assert bag.topics == {"/clock": ("rosgraph_msgs/msg/Clock", N - lost)}


def test_truncated_file_with_a_damaged_chunk_keeps_the_others(full_bag, tmp_path):
    path = full_bag / "full_0.mcap"
    layout = chunk_layout(path)
    _flip(path, layout[1][0] - 5)                  # chunk 1 damaged
    bag_dir = truncated_copy(full_bag, tmp_path, layout[4][0] + 10)   # cut inside chunk 5
    bag = open_bag(bag_dir, recover=True)
    kept = sum(c for _, c in layout[:5]) - layout[1][1]
    assert bag.truncated and bag.note.startswith(f"truncated: recovered {kept} messages")
    assert "1 damaged chunk skipped" in bag.note
    assert len(list(bag.messages())) == kept

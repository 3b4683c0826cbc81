"""Bags split over files (rosbag2's folder layout): nothing lost or written twice at a split, each
file a bag of its own, the folder read as one bag (here and by rosbags), bad targets and folders
refused naming the problem, and a run's split bag (and its 1 kHz streams thinned to 200 Hz)
reported as its one-file bag is."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from hrp2_suspension.bags.folder import METADATA, BagFolder, BagTarget, open_bag
from hrp2_suspension.bags.mcap_io import BagError, BagReader, BagWriter, Decimator
from hrp2_suspension.wire.convert import stamp, zmp_msg
from hrp2_suspension.wire.schema import MessageEncoder

MS = 1_000_000


def _clock_bytes(encoder: MessageEncoder, t_ns: int) -> bytes:
    from rosgraph_msgs.msg import Clock

    return encoder.encode("rosgraph_msgs/msg/Clock", Clock(clock=stamp(t_ns * 1e-9)))


def _write_walk(target: BagTarget, n: int = 1000) -> list[tuple[str, int]]:
    """``n`` ms of /clock and /zmp, plus a /zmp message stamped 3 ms back after the ticks at
    201, 401, 601 and 801 ms (a late one, as a stamped message reaching the recorder late: split
    every 0.2 s, it goes to the file after its stamp's): the (topic, log time) written."""
    encoder = MessageEncoder()
    written: list[tuple[str, int]] = []
    writer = target.writer()
    with writer:
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        writer.add_topic("zmp", "geometry_msgs/msg/PointStamped")
        for i in range(1, n + 1):
            t = i * MS
            writer.write("/clock", t, _clock_bytes(encoder, t))
            writer.write("/zmp", t, encoder.encode("geometry_msgs/msg/PointStamped",
                                                   zmp_msg(t * 1e-9, [0.01 * i, 0.0])))
            written += [("/clock", t), ("/zmp", t)]
            if i % 200 == 1 and i > 1:
                late = t - 3 * MS
                writer.write("/zmp", late, encoder.encode(
                    "geometry_msgs/msg/PointStamped", zmp_msg(late * 1e-9, [-1.0, 0.0])))
                written.append(("/zmp", late))
    return written


def _sequences(folder: Path) -> dict[str, list[int]]:
    """Every file's messages' sequence numbers per topic, files in the metadata's order."""
    names = yaml.safe_load((folder / METADATA).read_text())[
        "rosbag2_bagfile_information"]["relative_file_paths"]
    seqs: dict[str, list[int]] = {}
    for name in names:
        with open(folder / name, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                seqs.setdefault(channel.topic, []).append(message.sequence)
    return seqs


def test_a_bag_split_by_duration_holds_every_message_once(tmp_path: Path) -> None:
    folder = tmp_path / "walk"
    written = _write_walk(BagTarget(folder, max_duration_s=0.2))
    names = sorted(p.name for p in folder.iterdir())
    assert names == [METADATA] + [f"walk_{k}.mcap" for k in range(5)]
    info = yaml.safe_load((folder / METADATA).read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f"walk_{k}.mcap" for k in range(5)]
    assert info["message_count"] == len(written)
    assert sum(f["message_count"] for f in info["files"]) == len(written)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {"/clock": 1000, "/zmp": 1004}
    # each file a complete bag: both topics, 0.2 s of log time from its first message (and a
    # late one's 3 ms before it), readable alone
    for entry in info["files"]:
        with BagReader(folder / entry["path"]) as one:
            assert set(one.topics()) == {"/clock", "/zmp"}
            assert one.message_count == entry["message_count"]
            assert one.duration_ns <= 203 * MS
    # numbered on across the files: none lost, none twice
    assert {t: sorted(s) for t, s in _sequences(folder).items()} == {
        "/clock": list(range(1, 1001)), "/zmp": list(range(1, 1005))}
    with open_bag(folder) as bag:
        assert isinstance(bag, BagFolder)
        assert bag.message_count == len(written)
        assert (bag.start_ns, bag.end_ns) == (MS, 1000 * MS)
        assert bag.topics() == {"/clock": ("rosgraph_msgs/msg/Clock", 1000),
                                "/zmp": ("geometry_msgs/msg/PointStamped", 1004)}
        read = [(topic, t) for topic, _, t, _ in bag.messages()]
        assert sorted(read) == sorted(written)
        assert [t for _, t in read] == sorted(t for _, t in read)  # the late ones in place
        at_798 = [bag.decode(m, d) for _, m, _, d in bag.messages(["zmp"], 798 * MS, 799 * MS)]
        assert sorted(m.point.x for m in at_798) == [-1.0, 7.98]
    with BagReader(folder / "walk_4.mcap") as last:  # the late one: after the split at 801 ms
        assert last.start_ns == 798 * MS
    with AnyReader([folder]) as reader:  # rosbags reads the folder by its metadata
        assert reader.message_count == len(written)
        assert sum(1 for _ in reader.messages()) == len(written)


def test_a_bag_split_by_size(tmp_path: Path) -> None:
    folder = tmp_path / "sized"
    written = _write_walk(BagTarget(folder, max_bytes=40_000), n=4000)
    info = yaml.safe_load((folder / METADATA).read_text())["rosbag2_bagfile_information"]
    sizes = [(folder / name).stat().st_size for name in info["relative_file_paths"]]
    assert len(sizes) >= 2
    # a file ends at the first message that finds it full: over by one chunk at most (an
    # eighth) and its summary (indexes, statistics: ~2 kB here)
    assert all(40_000 <= size <= 45_000 + 2_000 for size in sizes[:-1])
    with open_bag(folder) as bag:
        assert bag.message_count == len(written)


def test_bad_split_targets_and_folders_are_refused_naming_the_problem(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="max bag size"):
        BagTarget(tmp_path / "b", max_bytes=-1)
    with pytest.raises(BagError, match="max bag duration"):
        BagTarget(tmp_path / "b", max_duration_s=float("nan"))
    with pytest.raises(BagError, match="a split bag is a folder"):
        BagTarget(tmp_path / "b.mcap", max_duration_s=1.0)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("")
    with pytest.raises(BagError, match="not an empty folder"):
        BagTarget(busy, max_duration_s=1.0).writer()
    with pytest.raises(BagError, match="needs metadata.yaml"):
        open_bag(busy)
    folder = tmp_path / "walk"
    _write_walk(BagTarget(folder, max_duration_s=0.5))
    meta = folder / METADATA
    text = meta.read_text()
    meta.write_text(text.replace("message_count: 1000", "message_count: 999", 1))
    with pytest.raises(BagError, match="/clock has 1000 messages in the files, "
                                       "metadata.yaml says 999"):
        open_bag(folder)
    meta.write_text(text)
    os.remove(folder / "walk_1.mcap")
    with pytest.raises(BagError, match="walk_1.mcap: no such bag file"):
        open_bag(folder)
    meta.write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagError, match="not rosbag2 bag metadata"):
        open_bag(folder)


def test_a_runs_split_or_thinned_bag_reports_as_its_one_file_bag(tmp_path: Path) -> None:
    from hrp2_suspension.cli import main

    one, folder = tmp_path / "one.mcap", tmp_path / "split"
    walk = ["run", "walk", "--speed-kmh", "1.35", "--duration", "2.5"]
    assert main([*walk, "--bag", str(one)]) == 0
    assert main([*walk, "--bag", str(folder), "--max-bag-duration", "1"]) == 0
    assert len(list(folder.glob("split_*.mcap"))) == 3
    # the 1 kHz streams at 200 Hz (record --max-rate 200): what report needs is all there
    thin = tmp_path / "thin.mcap"
    decimator = Decimator(200.0)
    with BagReader(one) as full, BagWriter(thin) as out:
        for topic, (msgtype, _) in full.topics().items():
            out.add_topic(topic, msgtype)
        for topic, _, t_ns, data in full.messages():
            if decimator.keep(topic, t_ns):
                out.write(topic, t_ns, data)
    assert decimator.left_out["/joint_states"] == 2000  # 2.5 s of 1 kHz, 500 kept
    assert thin.stat().st_size < 0.6 * one.stat().st_size
    records = []
    for bag in (one, folder, thin):
        out = tmp_path / f"{bag.stem}.json"
        assert main(["report", str(bag), "--json", str(out)]) == 0
        records.append({k: v for k, v in json.loads(out.read_text()).items() if k != "bag"})
    assert records[0] == records[1] == records[2]
    assert main([*walk, "--bag", str(tmp_path / "x"), "--max-bag-size", "-5"]) == 2

"""`vservo track --mcap` read back with readers vservo did not write: Foxglove's `mcap`
reader (channels, schemas, message counts and times) and Foxglove's own schema package
`foxglove-schemas-protobuf` (every protobuf message of every channel decoded), the JSON
numbers against track.csv, and every PNG frame against the Y4M it came from."""

import csv
import io
import json
import subprocess

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="pip install mcap")
pytest.importorskip("foxglove_schemas_protobuf", reason="pip install foxglove-schemas-protobuf")

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration  # noqa: E402
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage  # noqa: E402
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations  # noqa: E402
from google.protobuf import descriptor_pb2  # noqa: E402

FRAMES = 40
WIDTH, HEIGHT = 320, 240
PROTOBUF = {
    "/vservo/image": ("foxglove.CompressedImage", CompressedImage),
    "/vservo/annotations": ("foxglove.ImageAnnotations", ImageAnnotations),
    "/vservo/camera_info": ("foxglove.CameraCalibration", CameraCalibration),
}


def y4m_frames(path):
    """The luma planes of a Y4M file."""
    data = open(path, "rb").read()
    end = data.index(b"\n")
    tokens = data[:end].split()
    assert tokens[0] == b"YUV4MPEG2"
    w = int(next(t[1:] for t in tokens if t.startswith(b"W")))
    h = int(next(t[1:] for t in tokens if t.startswith(b"H")))
    colour = next((t[1:] for t in tokens if t.startswith(b"C")), b"420")
    size = w * h if colour.startswith(b"mono") else w * h * 3 // 2
    frames, at = [], end + 1
    while at < len(data):
        at = data.index(b"\n", at) + 1  # FRAME[ params]\n
        frames.append(data[at : at + w * h])
        at += size
    return w, h, frames


@pytest.fixture(scope="module")
def run(vservo_bin, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("foxglove")
    subprocess.run(
        [vservo_bin, "synth-video", "translate", "--out", str(tmp / "video"), "--frames", str(FRAMES),
         "--size", f"{WIDTH}x{HEIGHT}"],
        check=True, capture_output=True,
    )
    out = tmp / "track"
    subprocess.run(
        [vservo_bin, "track", str(tmp / "video" / "video.y4m"), "--out", str(out), "--no-video", "--quiet",
         "--mcap", str(out / "run.mcap")],
        check=True, capture_output=True,
    )
    with open(out / "track.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    summary = json.loads((out / "summary.json").read_text())
    return out / "run.mcap", rows, summary, y4m_frames(tmp / "video" / "video.y4m")


def test_channels_schemas_counts_and_times(run):
    path, rows, summary, _ = run
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        s = reader.get_summary()
        topics = {c.topic: c for c in s.channels.values()}
        assert set(topics) == {"/vservo/image", "/vservo/annotations", "/vservo/track", "/vservo/camera_info"}
        for topic, (name, _) in PROTOBUF.items():
            schema = s.schemas[topics[topic].schema_id]
            assert (schema.name, schema.encoding, topics[topic].message_encoding) == (name, "protobuf", "protobuf")
            # The schema record is a FileDescriptorSet that defines the message it names.
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            assert any(f"{fd.package}.{m.name}" == name for fd in fds.file for m in fd.message_type)
        track = s.schemas[topics["/vservo/track"].schema_id]
        assert (track.name, track.encoding, topics["/vservo/track"].message_encoding) == (
            "vservo.FrameNumbers", "jsonschema", "json")
        assert json.loads(track.data)["type"] == "object"
        # One message a processed frame on every channel.
        counts = s.statistics.channel_message_counts
        assert len(rows) == FRAMES
        for c in topics.values():
            assert counts[c.id] == FRAMES, c.topic
        fps = summary["frame_rate"]
        times = {t: [] for t in topics}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            times[channel.topic].append(message.log_time)
        for topic, list_ in times.items():
            assert list_ == [round(int(r["frame"]) / fps * 1e9) for r in rows], topic
        assert s.statistics.message_start_time == 0
        assert s.statistics.message_end_time == round((FRAMES - 1) / fps * 1e9)


def test_every_message_decodes_with_foxgloves_schemas(run):
    path, rows, _, (w, h, frames) = run
    from PIL import Image

    decoded = {t: 0 for t in [*PROTOBUF, "/vservo/track"]}
    with open(path, "rb") as f:
        for _, channel, message in mcap_reader.make_reader(f).iter_messages(log_time_order=True):
            topic = channel.topic
            k = decoded[topic]
            row = rows[k]
            decoded[topic] += 1
            if topic == "/vservo/track":
                numbers = json.loads(message.data)
                assert numbers["frame"] == int(row["frame"])
                assert numbers["state"] == row["state"]
                assert numbers["support_area"] == int(row["support_area"])
                if row["x"]:
                    assert numbers["centre"]["x"] == float(row["x"]) and numbers["centre"]["y"] == float(row["y"])
                else:
                    assert "centre" not in numbers
                if row["c1"]:
                    assert numbers["motion"]["c1"] == float(row["c1"]) and numbers["motion"]["a4"] == float(row["a4"])
                else:
                    assert "motion" not in numbers
                continue
            msg = PROTOBUF[topic][1].FromString(message.data)
            stamp = msg.timestamp.seconds * 10**9 + msg.timestamp.nanos
            assert stamp == message.log_time, topic
            if topic == "/vservo/image":
                assert msg.format == "png" and msg.frame_id == "camera"
                image = Image.open(io.BytesIO(msg.data))
                assert image.size == (w, h) and image.mode == "L"
                assert image.tobytes() == frames[int(row["frame"])], f"frame {row['frame']}"
            elif topic == "/vservo/annotations":
                if row["x"]:
                    # Foxglove's pixel origin is the corner: vservo's centres move by ½.
                    c = msg.circles[0].position
                    assert (c.x, c.y) == pytest.approx((float(row["x"]) + 0.5, float(row["y"]) + 0.5))
                if row["state"] == "tracking":
                    outline = msg.points[0].points
                    assert len(outline) > 0
                    xs = [p.x for p in outline]
                    assert min(xs) <= float(row["x"]) + 0.5 <= max(xs)
                assert msg.texts[0].text.startswith(row["state"])
            else:
                assert (msg.width, msg.height) == (w, h)
                assert list(msg.K)[2] == pytest.approx((w - 1) / 2) and list(msg.K)[5] == pytest.approx((h - 1) / 2)
                assert len(msg.P) == 12 and msg.distortion_model == "plumb_bob"
    assert all(n == FRAMES for n in decoded.values()), decoded
    assert any(r["state"] == "tracking" for r in rows), "the object was tracked"

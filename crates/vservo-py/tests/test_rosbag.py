"""ROS 2 bags vservo did not write: a generated video (`vservo synth-video`) written as a bag
(mcap storage) of `sensor_msgs/msg/Image` (mono8, rgb8) and `sensor_msgs/msg/CompressedImage`
(jpeg) by the `rosbags` package; `vservo track` on the bag must give the track.csv it gives on
the Y4M of the same gray frames: byte-identical for the raw encodings, within the JPEG loss
for jpeg."""

import csv
import io
import subprocess
from pathlib import Path

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

FRAMES = 40
# Stamps 40 ms apart (25 Hz, the Y4M's rate) from an epoch start, as a robot's clock.
START_NS = 1_766_000_000_123_456_789
PERIOD_NS = 40_000_000


def read_y4m_mono(path):
    """The luma planes of a Y4M file (vservo's synth-video writes Cmono)."""
    data = Path(path).read_bytes()
    header, rest = data.split(b"\n", 1)
    fields = {t[:1]: t[1:] for t in header.split(b" ")[1:]}
    width, height = int(fields[b"W"]), int(fields[b"H"])
    assert fields.get(b"C", b"mono").startswith(b"mono"), header
    frames = []
    while rest:
        line, rest = rest.split(b"\n", 1)
        assert line.startswith(b"FRAME"), line[:16]
        frames.append(np.frombuffer(rest[: width * height], np.uint8).reshape(height, width))
        rest = rest[width * height :]
    return frames


@pytest.fixture(scope="module")
def video(vservo_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    subprocess.run(
        [vservo_bin, "synth-video", "translate", "--out", str(out), "--frames", str(FRAMES), "--size", "320x240"],
        check=True,
    )
    return out / "video.y4m", read_y4m_mono(out / "video.y4m")


def write_bag(path, frames, kind):
    store = get_typestore(Stores.ROS2_HUMBLE)
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    msgtype = "sensor_msgs/msg/CompressedImage" if kind == "jpeg" else "sensor_msgs/msg/Image"
    Msg = store.types[msgtype]
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        topic = writer.add_connection("/camera/image_raw", msgtype, typestore=store)
        # A second, non-image topic: the image topic is still the only candidate.
        other = writer.add_connection("/rosout_count", "std_msgs/msg/UInt32", typestore=store)
        UInt32 = store.types["std_msgs/msg/UInt32"]
        for i, gray in enumerate(frames):
            t = START_NS + i * PERIOD_NS
            header = Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="camera")
            h, w = gray.shape
            if kind == "mono8":
                msg = Msg(header=header, height=h, width=w, encoding="mono8", is_bigendian=0, step=w,
                          data=gray.reshape(-1).copy())
            elif kind == "rgb8":
                rgb = np.repeat(gray[:, :, None], 3, axis=2)
                msg = Msg(header=header, height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w,
                          data=rgb.reshape(-1).copy())
            else:
                from PIL import Image

                buffer = io.BytesIO()
                Image.fromarray(gray, mode="L").save(buffer, format="JPEG", quality=95)
                msg = Msg(header=header, format="jpeg", data=np.frombuffer(buffer.getvalue(), np.uint8).copy())
            # Log time 5 ms after the stamp: the frame times must come from the stamps.
            writer.write(topic, t + 5_000_000, store.serialize_cdr(msg, msgtype))
            writer.write(other, t + 6_000_000, store.serialize_cdr(UInt32(data=i), "std_msgs/msg/UInt32"))


def track(vservo_bin, input_path, out, *extra):
    subprocess.run([vservo_bin, "track", str(input_path), "--out", str(out), "--quiet", "--no-video", *extra],
                   check=True)
    return (out / "track.csv").read_bytes()


@pytest.mark.parametrize("kind", ["mono8", "rgb8"])
def test_raw_image_bag_tracks_as_the_y4m(vservo_bin, video, tmp_path, kind):
    y4m, frames = video
    bag = tmp_path / f"bag_{kind}"
    write_bag(bag, frames, kind)
    reference = track(vservo_bin, y4m, tmp_path / "y4m")
    got = track(vservo_bin, bag, tmp_path / "bag")
    rows = list(csv.DictReader(io.StringIO(reference.decode())))
    assert sum(r["state"] == "tracking" for r in rows) > FRAMES // 2, "the reference run must track"
    assert got == reference
    # The topic by name gives the same; a wrong name lists the image topics.
    assert track(vservo_bin, bag, tmp_path / "bag2", "--topic", "/camera/image_raw") == reference
    wrong = subprocess.run([vservo_bin, "track", str(bag), "--out", str(tmp_path / "w"), "--topic", "/nope"],
                           capture_output=True, text=True)
    assert wrong.returncode != 0 and "/camera/image_raw" in wrong.stderr


def test_compressed_jpeg_bag_tracks_within_jpeg_loss(vservo_bin, video, tmp_path):
    y4m, frames = video
    bag = tmp_path / "bag_jpeg"
    write_bag(bag, frames, "jpeg")
    reference = list(csv.DictReader(io.StringIO(track(vservo_bin, y4m, tmp_path / "y4m").decode())))
    got = list(csv.DictReader(io.StringIO(track(vservo_bin, bag, tmp_path / "bag").decode())))
    assert len(got) == len(reference) == FRAMES
    both = [(r, g) for r, g in zip(reference, got) if r["state"] == g["state"] == "tracking"]
    assert len(both) >= sum(r["state"] == "tracking" for r in reference) - 2
    # JPEG at quality 95 changes gray levels by about one: the detected region and the first
    # supports can differ by a pixel at their edge (measured: 0.22 and 0.62 px on the first two
    # tracked frames), then, the support grown to the object, the centres agree to a few
    # hundredths of a pixel (measured at most 0.07 px from the third tracked frame on).
    gaps = [max(abs(float(r["x"]) - float(g["x"])), abs(float(r["y"]) - float(g["y"]))) for r, g in both]
    assert max(gaps) < 1.0, gaps
    assert max(gaps[2:]) < 0.15, gaps
    assert sorted(gaps)[len(gaps) // 2] < 0.05, gaps

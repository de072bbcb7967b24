#!/usr/bin/env python3
"""`vservo track`'s frames per second WITH its annotated video, beside OpenCV's CSRT, on one
video in the same run (issue 21: at least 5x CSRT's frames/s, and 200 frames/s at 640x480).

Not run in CI. Needs numpy and opencv-contrib-python-headless (see tracker_presets.py), and
ffmpeg for the MP4 (without it `vservo track` writes its annotated video as Y4M).

    cargo build --release -p vservo-cli
    /tmp/peers-venv/bin/python scripts/peers/track_speed.py --repeats 5 \
        --vservo /tmp/old/vservo --vservo target/release/vservo

The video is `vservo synth-video translate --size 640x480 --frames 300` (or `--video DIR` with
DIR/video.y4m and DIR/truth.csv). Each round runs, in this order: CSRT from the true box of
frame 0 (one OpenCV thread; the whole loop: Y4M reading, conversion, update), then each
`--vservo` binary twice, `vservo track --start-box BOX` with its annotated video and with
`--no-video`. Binaries alternate within every round, so a change of the machine's load hits
them alike. vservo's figure is `frames_per_second` of its summary.json (the whole command:
reading, tracking, annotation, the video's writing and the encoder's end, the CSV); the
script also times the process from start to exit. Printed: medians and mins (of frames/s,
the max) over the rounds, each vservo figure also as a multiple of CSRT's median.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent))
from opencv_trackers import int_box  # noqa: E402
from tracker_presets import read_truth, run_opencv  # noqa: E402


def run_track(binary: Path, video: Path, out: Path, box, with_video: bool):
    command = [str(binary), "track", str(video), "--out", str(out), "--quiet",
               "--start-box", ",".join(str(v) for v in int_box(box))]
    if not with_video:
        command.append("--no-video")
    started = time.perf_counter()
    subprocess.run(command, check=True)
    wall = time.perf_counter() - started
    summary = json.loads((out / "summary.json").read_text())
    frames = summary["frames_processed"]
    return {"fps": summary["frames_per_second"], "process_fps": frames / wall, "video": summary["video"]}


def describe(values):
    return f"median {statistics.median(values):.0f}, best {max(values):.0f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vservo", type=Path, action="append",
                        help="a vservo binary (repeat to alternate several; default target/release/vservo)")
    parser.add_argument("--video", type=Path, help="DIR with video.y4m and truth.csv")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--keep", type=Path, help="work directory (default: a new temporary one)")
    args = parser.parse_args()
    binaries = args.vservo or [Path("target/release/vservo")]
    cv2.setNumThreads(1)
    work = args.keep or Path(tempfile.mkdtemp(prefix="vservo-track-speed-"))
    work.mkdir(parents=True, exist_ok=True)
    folder = args.video
    if folder is None:
        folder = work / "translate"
        subprocess.run([str(binaries[0]), "synth-video", "translate", "--size", "640x480", "--frames", "300",
                        "--out", str(folder)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    video, truth = folder / "video.y4m", read_truth(folder / "truth.csv")
    box = truth[0]["box"]
    csrt, results = [], {}
    for round_ in range(args.repeats):
        csrt.append(run_opencv("CSRT", video, box, 0, work / "csrt.csv")["fps"])
        for k, binary in enumerate(binaries):
            for with_video in (True, False):
                out = work / f"vservo-{k}-{'video' if with_video else 'no-video'}"
                r = run_track(binary, video, out, box, with_video)
                results.setdefault((k, with_video), []).append(r)
        print(f"round {round_ + 1}: done", file=sys.stderr)
    base = statistics.median(csrt)
    print(f"video {video} ({len(truth)} frames); load {os.getloadavg()[0]:.2f} at the end; "
          f"OpenCV {cv2.__version__}, one thread; {args.repeats} rounds")
    print(f"CSRT, true box, whole loop: {describe(csrt)} frames/s")
    for (k, with_video), rs in sorted(results.items()):
        fps = [r["fps"] for r in rs]
        process = [r["process_fps"] for r in rs]
        what = f"annotated video {rs[0]['video']}" if with_video else "--no-video"
        print(f"vservo {binaries[k]} ({what}): summary {describe(fps)} frames/s "
              f"= {statistics.median(fps) / base:.1f}x CSRT; process start to exit {describe(process)}")


if __name__ == "__main__":
    main()

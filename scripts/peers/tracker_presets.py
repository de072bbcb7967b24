#!/usr/bin/env python3
"""OpenCV-contrib's CSRT and KCF against `vservo track` on the hard scene presets (issue 21).

Not run in CI. Needs numpy and opencv-contrib-python-headless, e.g.

    python3 -m venv /tmp/peers-venv && /tmp/peers-venv/bin/pip install numpy opencv-contrib-python-headless
    cargo build --release -p vservo-cli
    /tmp/peers-venv/bin/python scripts/peers/tracker_presets.py --out /tmp/presets.md

For each preset (`walker crossing post enter`) it writes the video with `vservo synth-video`
(default size and frame count; or takes DIR/PRESET/ from `--videos`), and runs, all from the same
start frame S (0, or for `enter` the first frame where the torso is wholly in the image and seen):

- CSRT and KCF, initialised on frame S with the true torso box (the bounding box of the truth
  corners, rounded to whole pixels);
- `vservo track --no-video` with `--start S --start-box` = the same box;
- `vservo track --no-video --start S` from its own detection.

Every tracker's output is a CSV `frame,x,y,state` (`state` = `tracking` when OpenCV's update
reports success, `lost` otherwise; frame S is the given box, `tracking`), scored by
`vservo score TRUTH TRACK --from S`, so the figures have one definition (vservo_video::score):
on target = tracking, target in sight, centre inside the true torso outline; false = tracking and
not on target; reacquire = frames to get back on target after each return into sight (max, with
the count of returns never recovered); error = centre error median over on-target frames.

Frames per second: for OpenCV the whole loop (Y4M reading, conversion, update) and the update
alone; for vservo the `frames_per_second` of its summary.json (the whole command's processing).
The `--vservo` binary both writes the videos and tracks; `--tracker` may name another binary for
the tracking only (e.g. main's, to score its tracker on presets it does not have).
"""
import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent))
from opencv_trackers import int_box, make_tracker, read_y4m  # noqa: E402

PRESETS = ["walker", "crossing", "post", "enter"]


def read_truth(path: Path):
    """Per frame: the truth row as a dict of floats/strings, with `box` (x, y, w, h)."""
    with path.open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    for row in rows:
        xs = [float(row[f"x{i}"]) for i in range(1, 5)]
        ys = [float(row[f"y{i}"]) for i in range(1, 5)]
        row["box"] = (min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys))
    return rows


def start_frame(truth):
    """The first frame where the torso is wholly in the image and seen."""
    for k, row in enumerate(truth):
        if float(row["in_image_share"]) >= 0.999 and float(row["visible_share"]) >= 0.999:
            return k
    raise ValueError("the target is never wholly in view")


def run_opencv(name: str, video: Path, box, start: int, out_csv: Path):
    tracker = None
    update_seconds, updates = 0.0, 0
    loop_start = time.perf_counter()
    with out_csv.open("w") as f:
        f.write("frame,x,y,state\n")
        for index, luma in enumerate(read_y4m(video)):
            if index < start:
                f.write(f"{index},,,waiting\n")
                continue
            image = cv2.cvtColor(luma, cv2.COLOR_GRAY2BGR)
            if tracker is None:
                tracker = make_tracker(name)
                b = int_box(box)
                tracker.init(image, b)
                f.write(f"{index},{b[0] + b[2] / 2.0},{b[1] + b[3] / 2.0},tracking\n")
                continue
            t0 = time.perf_counter()
            ok, (x, y, w, h) = tracker.update(image)
            update_seconds += time.perf_counter() - t0
            updates += 1
            if ok:
                f.write(f"{index},{x + w / 2.0},{y + h / 2.0},tracking\n")
            else:
                f.write(f"{index},,,lost\n")
    loop_seconds = time.perf_counter() - loop_start
    return {"fps": updates / loop_seconds, "fps_update": updates / max(update_seconds, 1e-9)}


def run_vservo(tracker: Path, video: Path, out: Path, start: int, box=None):
    command = [str(tracker), "track", str(video), "--out", str(out), "--no-video", "--quiet",
               "--start", str(start)]
    if box is not None:
        command += ["--start-box", ",".join(str(v) for v in int_box(box))]
    subprocess.run(command, check=True)
    summary = json.loads((out / "summary.json").read_text())
    return {"fps": summary["frames_per_second"], "fps_update": None}


def score(vservo: Path, truth: Path, track: Path, start: int):
    result = subprocess.run([str(vservo), "score", str(truth), str(track), "--from", str(start)],
                            check=True, capture_output=True, text=True)
    return json.loads(result.stdout)


def row_cells(s, speed):
    share = s["on_target_share"]
    reacq = "–" if s["reacquire_max"] is None else str(s["reacquire_max"])
    if s["reacquire_missed"]:
        reacq += f" ({s['reacquire_missed']} missed)"
    err = "–" if s["centre_error_median"] is None else f"{s['centre_error_median']:.2f}"
    return (f"{s['on_target']} ({100 * share:.0f} %)" if share is not None else "–",
            f"{s['false_tracking']} ({s['false_off_outline']} + {s['false_out_of_sight']})",
            reacq, err, str(s["lost_episodes"]), f"{speed['fps']:.0f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vservo", type=Path, default=Path("target/release/vservo"))
    parser.add_argument("--tracker", type=Path, help="the vservo binary that tracks (default: --vservo)")
    parser.add_argument("--videos", type=Path, help="take DIR/PRESET/video.y4m + truth.csv")
    parser.add_argument("--presets", nargs="*", default=PRESETS)
    parser.add_argument("--out", type=Path, help="also write the Markdown table here")
    parser.add_argument("--keep", type=Path, help="work directory (default: a new temporary one)")
    args = parser.parse_args()
    tracker_bin = args.tracker or args.vservo
    # One thread, as `vservo track` uses one core: frames per second compare like with like.
    cv2.setNumThreads(1)
    work = args.keep or Path(tempfile.mkdtemp(prefix="vservo-presets-"))
    work.mkdir(parents=True, exist_ok=True)
    lines = [
        "| preset (frames scored, in sight) | tracker | on target (of in-sight) | false tracking "
        "(off outline + out of sight) | reacquire max, frames | error median, px | lost episodes | frames/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for preset in args.presets:
        folder = (args.videos or work) / preset
        if not args.videos:
            subprocess.run([str(args.vservo), "synth-video", preset, "--out", str(folder)],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        video, truth_csv = folder / "video.y4m", folder / "truth.csv"
        truth = read_truth(truth_csv)
        start = start_frame(truth)
        box = truth[start]["box"]
        results = []
        for name in ["CSRT", "KCF"]:
            track = work / f"{preset}-{name.lower()}.csv"
            speed = run_opencv(name, video, box, start, track)
            results.append((f"OpenCV {name}, true box", score(args.vservo, truth_csv, track, start), speed))
        for label, b, tag in [("vservo, true box", box, "box"), ("vservo, detection", None, "detect")]:
            out = work / f"{preset}-vservo-{tag}"
            speed = run_vservo(tracker_bin, video, out, start, b)
            results.append((label, score(args.vservo, truth_csv, out / "track.csv", start), speed))
        for k, (label, s, speed) in enumerate(results):
            head = f"`{preset}` (from {start}: {s['frames']}, {s['in_sight_frames']})" if k == 0 else ""
            lines.append(f"| {head} | {label} | " + " | ".join(row_cells(s, speed)) + " |")
        print(f"{preset}: done", file=sys.stderr)
    lines += ["", f"OpenCV {cv2.__version__}, one thread (`cv2.setNumThreads(1)`); "
              f"tracker `{tracker_bin}`; videos and scores by `{args.vservo}`; work directory `{work}`."]
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        args.out.write_text(table)


if __name__ == "__main__":
    main()

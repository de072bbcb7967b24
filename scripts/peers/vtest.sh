#!/bin/sh
# The lost episodes of `vservo track` on OpenCV's pedestrians clip `vtest.avi` (Debian package
# opencv-doc, read through ffmpeg), counted by kind (summary.json's lost_episodes[].reason):
# issue 21's baseline (53 episodes in 795 frames when it was filed). Not part of .ci/run: it
# needs opencv-doc and ffmpeg, and says "skipped: ..." (exit 0) when either is missing.
#
#   scripts/peers/vtest.sh [OUT_DIR] [-- EXTRA TRACK FLAGS]
#
# OUT_DIR defaults to a new temporary directory; the run is OUT_DIR/track. VSERVO names the
# binary (default: target/release/vservo, built when absent). It also prints a proxy for a false
# lock: the longest run of `tracking` frames whose centre stays within 2 px of the run's first.
set -eu

. "$(dirname "$0")/vtest-clip.sh"

out=$(mktemp -d /tmp/vservo-vtest-XXXXXX)
if [ $# -gt 0 ] && [ "$1" != "--" ]; then out=$1; shift; fi
if [ $# -gt 0 ] && [ "$1" = "--" ]; then shift; fi
rm -rf "$out/track"
"$vservo" track "$clip" --out "$out/track" --quiet --no-video "$@"
python3 - "$out/track/summary.json" <<'PY'
import collections, csv, json, math, sys
s = json.load(open(sys.argv[1]))
episodes = s["lost_episodes"]
print(f"{s['input']}: {s['frames_processed']} frames processed, {s['frames_tracked']} tracked, "
      f"{len(episodes)} lost episodes, {s['frames_per_second']:.0f} frames/s "
      f"(model {s['model']}, support growth {s['support_growth']})")
for reason, n in collections.Counter(e["reason"] for e in episodes).most_common():
    print(f"  {n:3d}  {reason}")
# A proxy for a false lock: the longest run of frames reported `tracking` whose centre stays
# within 2 px of the run's first (a person walks; a support left on the background does not).
rows = list(csv.DictReader(open(sys.argv[1].replace("summary.json", "track.csv"))))
best, run, anchor = (0, None), 0, None
for row in rows:
    if row["state"] != "tracking":
        run, anchor = 0, None
        continue
    c = (float(row["x"]), float(row["y"]))
    if anchor is None or math.dist(c, anchor) > 2.0:
        run, anchor, first = 0, c, int(row["frame"])
    run += 1
    best = max(best, (run, first))
states = collections.Counter(row["state"] for row in rows)
print(f"  longest still run while tracking: {best[0]} frames (from frame {best[1]}); "
      f"states: {dict(states)}")
PY
echo "summary: $out/track/summary.json"

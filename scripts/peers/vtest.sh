#!/bin/sh
# The lost episodes of `vservo track` on OpenCV's pedestrians clip `vtest.avi` (Debian package
# opencv-doc, read through ffmpeg), counted by kind (summary.json's lost_episodes[].reason):
# issue 21's baseline (53 episodes in 795 frames when it was filed). Not part of .ci/run: it
# needs opencv-doc and ffmpeg, and says "skipped: ..." (exit 0) when either is missing.
#
#   scripts/peers/vtest.sh [OUT_DIR] [-- EXTRA TRACK FLAGS]
#
# OUT_DIR defaults to a new temporary directory; the run is OUT_DIR/track. VSERVO names the
# binary (default: target/release/vservo, built when absent).
set -eu

. "$(dirname "$0")/vtest-clip.sh"

out=$(mktemp -d /tmp/vservo-vtest-XXXXXX)
if [ $# -gt 0 ] && [ "$1" != "--" ]; then out=$1; shift; fi
if [ $# -gt 0 ] && [ "$1" = "--" ]; then shift; fi
rm -rf "$out/track"
"$vservo" track "$clip" --out "$out/track" --quiet --no-video "$@"
python3 - "$out/track/summary.json" <<'PY'
import collections, json, sys
s = json.load(open(sys.argv[1]))
episodes = s["lost_episodes"]
print(f"{s['input']}: {s['frames_processed']} frames processed, {s['frames_tracked']} tracked, "
      f"{len(episodes)} lost episodes, {s['frames_per_second']:.0f} frames/s "
      f"(model {s['model']}, support growth {s['support_growth']})")
for reason, n in collections.Counter(e["reason"] for e in episodes).most_common():
    print(f"  {n:3d}  {reason}")
PY
echo "summary: $out/track/summary.json"

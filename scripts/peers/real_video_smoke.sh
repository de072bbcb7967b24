#!/bin/sh
# `vservo track` end to end on a real clip no one here made: OpenCV's pedestrians sample
# `vtest.avi` (Debian package opencv-doc), read through ffmpeg. Prints the summary and writes
# one annotated frame. Not part of .ci/run: it needs opencv-doc and ffmpeg, and says
# "skipped: ..." (exit 0) when either is missing.
#
#   scripts/peers/real_video_smoke.sh [OUT_DIR] [FRAME_SECONDS]
#
# OUT_DIR defaults to a new temporary directory; the annotated frame taken at FRAME_SECONDS
# (default 20) of track.mp4, scaled to 480 px wide, is OUT_DIR/track-vtest.png.
set -eu

. "$(dirname "$0")/vtest-clip.sh"

out=${1:-$(mktemp -d /tmp/vservo-vtest-XXXXXX)}
at=${2:-20}
rm -rf "$out/track"
"$vservo" track "$clip" --out "$out/track" --quiet
cat "$out/track/summary.json"

if [ -f "$out/track/track.mp4" ]; then
    ffmpeg -v error -y -ss "$at" -i "$out/track/track.mp4" -frames:v 1 -vf scale=480:-2 \
        "$out/track-vtest.png"
    echo "annotated frame at ${at} s: $out/track-vtest.png"
else
    echo "no track.mp4 written (see $out/track)" >&2
    exit 1
fi

# Sourced by vtest.sh and real_video_smoke.sh: sets `clip` (OpenCV's vtest.avi, Debian package
# opencv-doc) and `vservo` (VSERVO, or target/release/vservo built when absent), or prints
# "skipped: ..." and exits 0 when the clip or ffmpeg (which reads it) is missing.
clip=
for candidate in /usr/share/doc/opencv-doc/examples/data/vtest.avi \
    /usr/share/opencv4/samples/data/vtest.avi; do
    if [ -f "$candidate" ]; then clip=$candidate; break; fi
done
if [ -z "$clip" ]; then
    echo "skipped: vtest.avi not found (apt-get install opencv-doc)"
    exit 0
fi
if ! command -v ffmpeg >/dev/null 2>&1; then
    echo "skipped: ffmpeg is not installed (vservo reads .avi through it)"
    exit 0
fi

root=$(cd "$(dirname "$0")/../.." && pwd)
vservo=${VSERVO:-$root/target/release/vservo}
if [ ! -x "$vservo" ]; then
    echo "building $vservo"
    (cd "$root" && cargo build --release -p vservo-cli)
fi

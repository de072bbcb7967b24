#!/usr/bin/env bash
# The `vservo follow` loopback demo: the camera emulator renders examples/follow/scene.toml
# from its head's angles as a Y4M stream, `vservo follow` tracks the object on it and turns
# the head over VISCA over IP. Writes follow-demo/ (track.csv, summary.json, the stream as
# frames.y4m) and, with ffmpeg installed, the README's frame strip docs/follow-strip.png
# (every 40th frame). Uses target/release/vservo (`cargo build --release -p vservo-cli`).
set -euo pipefail
cd "$(dirname "$0")/.."
vservo=target/release/vservo
out=follow-demo
rm -rf "$out" && mkdir -p "$out"
mkfifo "$out/stream.y4m"
# The emulator's first line (on stderr, the video being on stdout) gives its port.
"$vservo" ptz emulate visca --port 0 --scene examples/follow/scene.toml --video - --frames 200 \
  2>"$out/emulator.log" | tee "$out/frames.y4m" > "$out/stream.y4m" &
for _ in $(seq 50); do grep -q "listening on" "$out/emulator.log" 2>/dev/null && break; sleep 0.1; done
port=$(grep -o '127.0.0.1:[0-9]*' "$out/emulator.log")
"$vservo" follow "$out/stream.y4m" --head "visca-udp://$port" --out "$out" --quiet
wait
cat "$out/emulator.log"
grep -E '"(max|median|mean)"|frames_per_second|detected_at_s|stopped' "$out/summary.json"
if command -v ffmpeg >/dev/null 2>&1; then
  ffmpeg -loglevel error -y -i "$out/frames.y4m" \
    -vf "select='not(mod(n\,40))',scale=192:-1,tile=5x1:padding=4:color=white" -frames:v 1 docs/follow-strip.png
  ls -l docs/follow-strip.png
fi

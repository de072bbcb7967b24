#!/usr/bin/env bash
# Opens report.html in headless Chromium and checks that every image loads; optionally
# writes a screenshot (`scripts/check-report.sh docs/report.png`). Installs Debian's
# chromium when it is missing and apt-get can install it; skips (exit 0, with a note)
# when it cannot. Runs `vservo run --quick` to produce the report.
#
# `scripts/check-report.sh --triangle docs/report-triangle.png` instead runs the default
# `vservo run triangle` (the README's main command's first scenario: its calibration
# pooled over 100 seeds; a release build), checks it the same way, and
# screenshots the triangle section alone: its table and, below it, its figures.
set -euo pipefail
cd "$(dirname "$0")/.."
triangle=""
if [ "${1:-}" = "--triangle" ]; then triangle=1; shift; fi
screenshot="${1:-}"

browser=""
for b in chromium chromium-browser google-chrome; do
  if command -v "$b" >/dev/null 2>&1; then browser="$b"; break; fi
done
if [ -z "$browser" ] && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  echo "installing chromium (Debian package)"
  if (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/tmp/vservo-chromium-install.log 2>&1; then
    browser=chromium
  fi
fi
if [ -z "$browser" ]; then
  echo "check-report: no Chromium and none can be installed here; browser check skipped"
  exit 0
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# The dev profile (dependencies optimised) reuses what the tests built: no release build in CI.
if [ -n "$triangle" ]; then
  # Release, as the README runs it (a docs step, not CI).
  cargo run --locked -q --release -p vservo-cli -- run triangle --quiet --out "$work/out" >/dev/null
else
  cargo run --locked -q -p vservo-cli -- run --quick --quiet --out "$work/out" >/dev/null
fi

flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run
       --disable-background-networking --disable-component-update --disable-sync
       --user-data-dir="$work/profile")
# A copy of the report with a probe that counts the images that failed to load.
probe="$work/out/probe.html"
sed 's|</body></html>|<script>window.addEventListener("load",()=>{const all=[...document.images];const bad=all.filter(i=>!(i.complete\&\&i.naturalWidth>0));document.body.setAttribute("data-probe","images="+all.length+" broken="+bad.length);});</script></body></html>|' \
  "$work/out/report.html" > "$probe"
dom="$("$browser" "${flags[@]}" --virtual-time-budget=10000 --dump-dom "file://$probe" 2>/dev/null)"
result="$(printf '%s' "$dom" | grep -o 'data-probe="[^"]*"' | head -n 1 || true)"
echo "report in $browser: ${result:-no probe result}"
case "$result" in
  *"images=0 "*|"") echo "check-report: the report shows no image"; exit 1 ;;
  *"broken=0"*) ;;
  *) echo "check-report: some images did not load"; exit 1 ;;
esac

if [ -n "$screenshot" ]; then
  mkdir -p "$(dirname "$screenshot")"
  page="$work/out/report.html"
  size=1200,1800
  if [ -n "$triangle" ]; then
    # The triangle section alone, from its heading: the page header and navigation hidden.
    page="$work/out/triangle-only.html"
    sed 's|</style>|body>h1,body>p,nav{display:none}section:not(#triangle){display:none}h2{margin-top:0}</style>|' \
      "$work/out/report.html" > "$page"
    size=1200,2600
  fi
  "$browser" "${flags[@]}" --hide-scrollbars --window-size="$size" --screenshot="$screenshot" \
    "file://$page" >/dev/null 2>&1
  test -s "$screenshot" || { echo "check-report: no screenshot written"; exit 1; }
  echo "screenshot: $screenshot"
fi

#!/usr/bin/env bash
# Render a run's report.html in headless Chromium and save a screenshot.
#
#   scripts/screenshot_report.sh RUN_DIR [OUT.png] [WIDTH,HEIGHT]
#
# Writes RUN_DIR/report.html first if it is missing (needs mobman importable: installed,
# or PYTHONPATH=src). Needs Debian's chromium: apt-get install -y chromium.
# No network is used: every image of the report is a data: URI.
set -euo pipefail
dir="${1:?usage: $0 RUN_DIR [OUT.png] [WIDTH,HEIGHT]}"
out="${2:-$dir/report.png}"
size="${3:-1280,4000}"
browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
    echo "screenshot_report.sh: chromium not found (apt-get install -y chromium)" >&2
    exit 2
fi
if [ ! -f "$dir/report.html" ]; then
    python3 -m mobman.cli report "$dir" --quiet
fi
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --hide-scrollbars --window-size="$size" \
    --screenshot="$(realpath -m "$out")" "file://$(realpath "$dir/report.html")" >/dev/null 2>&1
test -s "$out"
echo "wrote $out"

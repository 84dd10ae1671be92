#!/usr/bin/env bash
# A screenshot of the rerun viewer showing a recording, made headless: the viewer itself in a
# virtual X screen (Debian's xvfb; the viewer renders through Vulkan, Mesa's lavapipe on a CPU:
# mesa-vulkan-drivers), taking the picture and quitting (`rerun --screenshot-to`).
#   repro/probes/recording_screenshot.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT]
# The screen is larger than the window so that the pointer, which starts at the screen's
# centre, is off the window and no hover tooltip is in the picture.
set -euo pipefail
rrd=${1:?usage: $0 RECORDING.rrd OUT.png [WIDTHxHEIGHT]}
out=${2:?usage: $0 RECORDING.rrd OUT.png [WIDTHxHEIGHT]}
size=${3:-1600x1000}
w=${size%x*}; h=${size#*x}
here=$(cd "$(dirname "$0")/../.." && pwd)
rerun=${RERUN:-$here/.venv/bin/rerun}
command -v xvfb-run >/dev/null || { echo "needs xvfb-run (apt-get install xvfb mesa-vulkan-drivers)" >&2; exit 2; }
xvfb-run -a -s "-screen 0 $((2 * w + 200))x$((2 * h + 200))x24" \
  "$rerun" "$rrd" --screenshot-to "$out" --window-size "$size"
echo "$out"

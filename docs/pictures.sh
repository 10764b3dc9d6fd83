#!/usr/bin/env bash
# Regenerates the README's pictures from fresh runs: the report's figures and index
# (docs/report/) and the viewer screenshot (viz/viewer.jpg). Needs the installed project
# (.venv) and, for the screenshot, Debian's xvfb, xauth and mesa-vulkan-drivers.
set -euo pipefail
cd "$(dirname "$0")/.."
sim=.venv/bin/emrac-sim
$sim robustness --quiet                 # runs/<case>/ for the three actuator cases
$sim run --quiet                        # runs/gaydon/ again, with its recording
$sim report --scenario gaydon --scenario gaydon-no-actuator --scenario gaydon-slow-actuator \
    --out docs/report --experiments
xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/rerun runs/gaydon/run.rrd \
    --window-size 1600x1000 --screenshot-to runs/viewer.png
.venv/bin/python - <<'PY'
from PIL import Image

Image.open("runs/viewer.png").convert("RGB").resize((1600, 1000)).save(
    "viz/viewer.jpg", quality=85)
PY
echo "pictures: docs/report/*.png, viz/viewer.jpg"

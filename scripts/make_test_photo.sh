#!/usr/bin/env bash
# Makes tests/data/structured_light_8bit.png: a stand-in for a real 8-bit depth photo of boxes
# on a shelf from a structured-light camera (640 x 480, fx = fy = 570 like a Kinect v1 or Xtion),
# with that kind of sensor's noise (depth noise growing with distance, dropouts, no return along
# depth edges) and stored the way the paper authors published theirs (8-bit, bright = near).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${SHELFPICK:-build/shelfpick}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cat > "$tmp/settings.json" <<'JSON'
{
  "camera": {"width": 640, "height": 480, "fx": 570, "fy": 570, "cx": 319.5, "cy": 239.5},
  "pile": {"depth_spread_m": 0.1}
}
JSON
"$bin" scene --objects configs/objects/various.json --seed 42 --config "$tmp/settings.json" \
  --out tests/data/structured_light_scene.json
"$bin" render --scene tests/data/structured_light_scene.json --config "$tmp/settings.json" \
  --noise "gaussian=3,dropout=0.01,scale=0.003,edge=2,edge_jump=15" --seed 42 \
  --depth-range 400,1000 --depth tests/data/structured_light_8bit.png \
  --camera-json tests/data/structured_light_camera.json \
  --instance tests/data/structured_light_instance.png

#!/usr/bin/env bash
# Installs every Debian package shelfpick needs (idempotent; skips apt when all are present).
set -euo pipefail
packages=(
  cmake g++ make pkg-config
  libmujoco-dev libqhull-dev      # physics (MuJoCo's CMake config names qhull's include dir)
  libopencv-dev                   # images (PNG I/O, drawing)
  libtorch-dev                    # the network (LibTorch 1.13, CPU, oneDNN)
  libpcl-dev                      # point clouds, normals, region growing (perception)
  nlohmann-json3-dev libcli11-dev libspdlog-dev
  libgtest-dev                    # tests
  python3-jsonschema              # tests: plan JSON against docs/plan.schema.json
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"

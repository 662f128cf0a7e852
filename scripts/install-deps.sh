#!/usr/bin/env bash
# Installs every Debian package shelfpick needs (idempotent; skips apt when all are present).
set -euo pipefail
packages=(
  cmake g++ make pkg-config
  libmujoco-dev libqhull-dev      # physics (MuJoCo's CMake config names qhull's include dir)
  libopencv-dev                   # images (PNG I/O, drawing)
  libtorch-dev                    # the network (LibTorch 1.13, CPU, oneDNN)
  libopenblas0-openmp             # a fast BLAS for LibTorch (see below)
  libpcl-dev                      # point clouds, normals, region growing (perception)
  nlohmann-json3-dev libcli11-dev libspdlog-dev
  libcpp-httplib-dev              # serve: the HTTP/JSON planning service
  libzip-dev                      # serve: a kept plan downloaded as a zip
  libjs-three                     # serve: three.js for the page's 3D view (served by serve)
  pybind11-dev python3-dev python3-numpy   # import shelfpick (the Python module)
  python3-pytest                  # tests: the Python module's tests (tests/python)
  python3-pil curl                # tests: the docs check's fixture files, and its curl commands
  zlib1g-dev                      # model file checksums (crc32)
  libgtest-dev                    # tests
  python3-jsonschema              # tests: plan JSON against docs/plan.schema.json
  slurm-wlm munge                 # tests: generate --shard auto on a local one-node SLURM
  chromium                        # tests: serve's page in headless Chromium (ServicePage.*;
                                  # installed with its recommended packages, as tested)
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
else
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  rest=()
  for p in "${missing[@]}"; do [ "$p" = chromium ] || rest+=("$p"); done
  if [ ${#rest[@]} -gt 0 ]; then
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${rest[@]}"
  fi
  if [ ${#rest[@]} -lt ${#missing[@]} ]; then  # chromium: with its fonts and helpers
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium
  fi
fi
# Debian's LibTorch calls whichever libblas.so.3 the alternatives system selects. The reference
# (netlib) BLAS makes every BLAS-backed layer (transposed convolutions, small convolutions) 5-10x
# slower; OpenBLAS's pthread build oversubscribes the cores next to LibTorch's OpenMP threads.
# So select the OpenMP build explicitly (it shares LibTorch's OpenMP thread pool).
multiarch=$(gcc -print-multiarch 2>/dev/null || echo x86_64-linux-gnu)
for lib in libblas.so.3 liblapack.so.3; do
  target="/usr/lib/$multiarch/openblas-openmp/$lib"
  current=$(readlink -f "/usr/lib/$multiarch/$lib" 2>/dev/null || true)
  if [ -e "$target" ] && [ "$current" != "$(readlink -f "$target")" ]; then
    $SUDO update-alternatives --set "$lib-$multiarch" "$target"
  fi
done

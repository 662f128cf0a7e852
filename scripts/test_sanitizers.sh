#!/usr/bin/env bash
# The sanitizer part of the README's test command (scripts/test.sh runs it after the release
# suite): builds ./build-asan with -fsanitize=address,undefined (LeakSanitizer included) and
# runs the unit tests and the fuzz corpus under it. Any report fails the test that caused it.
#
# Left out, to keep CI within its hour on 2 cores (each is also run in the release suite):
#   Interrupt.*, SlurmLocal.*   kill -9 / SIGINT of whole CLI runs, a SLURM cluster (minutes of
#                               process start-up; the SLURM daemons are not our code)
#   Trial.*, TrialCli.*, TrialRunner.*, RealSensorTrial.*, Demo.*
#                               closed-loop trials: hundreds of MuJoCo + LibTorch runs
#   Training.*, Model.LossFalls*, BadInputModel.*
#                               training loops, nearly all of their time inside LibTorch
#   ServicePage.*               serve's page in headless Chromium (a browser process; the
#                               service's C++ paths are Service.*'s)
#   RealPhotos.Segment*, RealPhotos.Scoring*, RealPhotosCli.*
#                               96 segmentations and 51 plans of 1280 x 1024 photos (the pose
#                               estimator's own tests, RealPhotos.Pose* and .APose*, and the
#                               view warp's Reproject.* do run)
# Everything else runs: physics, scene, camera, dataset, the readers' hostile and fuzz tests
# (Hostile*, Fuzz.*, Pack.*, BadInput.*), model files, perception, planner, plan CLI.
set -euo pipefail
cd "$(dirname "$0")/.."
here=$(pwd)
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
  -DSHELFPICK_SANITIZE=ON -DSHELFPICK_BUILD_BENCH=OFF > /dev/null
cmake --build build-asan -j"$(nproc)"
# Reports are errors (exit code 1 from the test process): ASan aborts at the first one, UBSan
# too (-fno-sanitize-recover), LeakSanitizer at exit. Suppressions: tests/sanitizers/lsan.supp
# (third-party code only, each with its reason).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$here/tests/sanitizers/lsan.supp:print_suppressions=0"
cd build-asan
ctest --output-on-failure -j"$(nproc)" --timeout 900 \
  -E '^(Interrupt\.|SlurmLocal\.|Trial\.|RealSensorTrial\.|TrialCli\.|TrialRunner\.|Demo\.|ServicePage\.|Training\.|Model\.LossFalls|BadInputModel\.|RealPhotos\.Segment|RealPhotos\.Scoring|RealPhotosCli\.)'

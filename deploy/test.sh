#!/usr/bin/env bash
# The project's test command: set-up, release build, every ctest label, clang-tidy on the
# changed files, the unit tests again in an address + undefined-behaviour sanitizer build, then
# each libFuzzer target for 60 s (deploy/fuzz.sh). Fails on any failure. The trees are
# CMakePresets.json's: `release` (build/) and `asan` (build-asan/, Debug, DEM_SANITIZE).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
bash deploy/build.sh
jobs=$(nproc 2>/dev/null || echo 2)
echo "== tests (release): unit, physics, service"
ctest --preset release -j"$jobs"
echo "== clang-tidy (.clang-tidy) on the C++ files changed in the last commits"
bash deploy/tidy.sh
echo "== unit tests under -fsanitize=address,undefined"
cmake --preset asan >/dev/null
cmake --build --preset asan -j"$jobs"
ctest --preset asan-unit -j"$jobs" # ASAN_OPTIONS=detect_leaks=1, UBSAN_OPTIONS=print_stacktrace=1
echo "== fuzzing (libFuzzer, address + undefined): each target for 60 s"
bash deploy/fuzz.sh 60

#!/usr/bin/env bash
# The project's test command: set-up, release build, every ctest label, clang-tidy on the
# changed files, the unit tests again in an address + undefined-behaviour sanitizer build, then
# each libFuzzer target for 60 s (deploy/fuzz.sh). Fails on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
bash deploy/build.sh
jobs=$(nproc 2>/dev/null || echo 2)
echo "== tests (release): unit, physics, service"
ctest --test-dir build --output-on-failure -j"$jobs"
echo "== clang-tidy (.clang-tidy) on the C++ files changed in the last commits"
bash deploy/tidy.sh
echo "== unit tests under -fsanitize=address,undefined"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=Debug -DDEM_SANITIZE=ON -DDEM_BUILD_BENCH=OFF >/dev/null
cmake --build build-asan -j"$jobs"
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --test-dir build-asan -L unit --output-on-failure -j"$jobs"
echo "== fuzzing (libFuzzer, address + undefined): each target for 60 s"
bash deploy/fuzz.sh 60

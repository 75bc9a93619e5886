#!/usr/bin/env bash
# Configures and builds the release tree in build/ (after deploy/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DDEM_BUILD_TESTS=ON >/dev/null
cmake --build build -j"$jobs"

#!/usr/bin/env bash
# Configures and builds the release tree in build/ (after deploy/setup.sh): CMakePresets.json's
# `release` preset (Release, tests on).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc 2>/dev/null || echo 2)
cmake --preset release >/dev/null
cmake --build --preset release -j"$jobs"

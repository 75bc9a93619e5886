#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang-16 (AddressSanitizer + UBSan) in
# build-fuzz/ and runs each for SECONDS (default 60) from its seed corpus tests/fuzz/corpus/NAME.
# New inputs go to build-fuzz/corpus/NAME (not committed). A crash, leak, timeout or sanitizer
# report fails the script and leaves the input in build-fuzz/artifacts/: add it to the seed
# corpus as a regression case once fixed.
#   bash deploy/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
targets=("$@")
((${#targets[@]})) || targets=(jsonrpc_line http_request job_spec packing_text)
jobs=$(nproc 2>/dev/null || echo 2)
CC=clang-16 CXX=clang++-16 cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DDEM_FUZZ=ON >/dev/null
cmake --build build-fuzz -j"$jobs"
mkdir -p build-fuzz/artifacts
status=0
for t in "${targets[@]}"; do
  mkdir -p "build-fuzz/corpus/$t"
  echo "== fuzz_$t for ${seconds} s"
  if ! ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
      "build-fuzz/tests/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 \
      -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="build-fuzz/artifacts/$t-" \
      "build-fuzz/corpus/$t" "tests/fuzz/corpus/$t" 2> "build-fuzz/fuzz_$t.log"; then
    echo "fuzz_$t FAILED: $(ls build-fuzz/artifacts/ | grep "^$t-" | tr '\n' ' ')"
    tail -40 "build-fuzz/fuzz_$t.log"
    status=1
  else
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|^#[0-9]+.*DONE" \
      "build-fuzz/fuzz_$t.log" | tr '\n' ' '
    echo
  fi
done
exit $status

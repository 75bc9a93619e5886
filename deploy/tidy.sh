#!/usr/bin/env bash
# clang-tidy (the checks in .clang-tidy) on the project's C++ files changed since BASE (default:
# $DEM_TIDY_BASE, else 20 commits back; every file when the history is shorter), or on every
# file with --all.
# A changed header brings in the .cpp of the same name. Needs build/compile_commands.json
# (deploy/build.sh). Fails on any finding.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f build/compile_commands.json ] || { echo "tidy: run deploy/build.sh first" >&2; exit 2; }
pattern='^(engine|proto|server|client)/.*\.(cpp|hpp)$'
if [ "${1:-}" = "--all" ]; then
  changed=$(git ls-files | grep -E "$pattern" || true)
else
  base=${1:-${DEM_TIDY_BASE:-}}
  [ -n "$base" ] || base=$(git rev-parse -q --verify HEAD~20 || true)
  if [ -z "$base" ]; then
    echo "tidy: fewer than 20 commits here (a shallow clone?): checking every file"
    changed=$(git ls-files | grep -E "$pattern" || true)
  else
    changed=$( (git diff --name-only "$base" -- ; git ls-files --others --exclude-standard) |
      grep -E "$pattern" | sort -u || true)
  fi
fi
files=()
for f in $changed; do
  case "$f" in
    *.hpp) f="${f%.hpp}.cpp" ;;
  esac
  [ -f "$f" ] && grep -q "\"file\": \"$PWD/$f\"" build/compile_commands.json && files+=("$PWD/$f")
done
if ((${#files[@]} == 0)); then
  echo "tidy: no changed C++ sources"
  exit 0
fi
mapfile -t files < <(printf '%s\n' "${files[@]}" | sort -u)
echo "tidy: ${#files[@]} file(s)"
jobs=$(nproc 2>/dev/null || echo 2)
printf '%s\n' "${files[@]}" |
  xargs -P "$jobs" -n 1 clang-tidy -p build --quiet 2> >(grep -v "warnings generated" >&2)

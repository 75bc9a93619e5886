#!/usr/bin/env bash
# Runs the commands of README.md's "The service" block as written, in a scratch folder that
# holds build/ and examples/ as links: the data folder is swapped for a temporary one, demd's
# ports for 0 (it picks free ones) and the later commands' for those it wrote to demd.json,
# JOB_ID and SWEEP_ID for the ids the commands before them printed, and demd runs in the
# background. Checks what each command should have left behind.
#   readme_commands.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$(cd "$1" && pwd)
build=$(cd "$2" && pwd)
work=$(mktemp -d /tmp/readme-commands.XXXXXX)
demd_pid=
cleanup() {
  if [ -n "$demd_pid" ]; then
    kill -TERM "$demd_pid" 2>/dev/null || true
    wait "$demd_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT
ln -s "$build" "$work/build"
ln -s "$src/examples" "$work/examples"
cd "$work"

# The block: the indented lines after "## The service", continuation lines joined.
mapfile -t commands < <(python3 - "$src/README.md" <<'PY'
import sys
lines = open(sys.argv[1]).read().split("\n")
start = lines.index("## The service") + 1
block, seen = [], False
for line in lines[start:]:
    if line.startswith("    "):
        block.append(line[4:])
        seen = True
    elif seen and line.strip() == "":
        break
    elif seen:
        break
joined, cur = [], ""
for line in block:
    if line.rstrip().endswith("\\"):
        cur += line.rstrip()[:-1] + " "
    else:
        joined.append((cur + line.strip()).strip())
        cur = ""
print("\n".join(joined))
PY
)
[ "${#commands[@]}" -ge 5 ] || { echo "README.md: the service block has ${#commands[@]} commands"; exit 1; }
rpc=0 # until demd has written the ports it bound to demd.json
http=0
job_id= sweep_id=
for cmd in "${commands[@]}"; do
  cmd=${cmd//\/var\/lib\/demd/$work/data}
  cmd=${cmd//127.0.0.1:7400/127.0.0.1:$rpc}
  cmd=${cmd//127.0.0.1:7401/127.0.0.1:$http}
  cmd=${cmd//JOB_ID/$job_id}
  cmd=${cmd//SWEEP_ID/$sweep_id}
  echo "\$ $cmd"
  case "$cmd" in
  build/server/daemon/demd*)
    mkdir -p "$work/data"
    eval "exec $cmd" >demd.out 2>demd.log & # exec: $! is demd itself
    demd_pid=$!
    for _ in $(seq 1 200); do
      [ -s "$work/data/demd.json" ] && break
      kill -0 "$demd_pid" 2>/dev/null || { cat demd.log; exit 1; }
      sleep 0.05
    done
    [ -s "$work/data/demd.json" ] || { echo "demd did not start"; cat demd.log; exit 1; }
    read -r rpc http < <(python3 -c 'import json, sys; d = json.load(open(sys.argv[1]))
print(d["rpc"]["port"], d["http"]["port"])' "$work/data/demd.json")
    ;;
  export*)
    eval "$cmd"
    ;;
  *" submit "*)
    job_id=$(eval "$cmd" | tail -n 1)
    [ -n "$job_id" ] || { echo "submit printed no job id"; exit 1; }
    echo "  -> job $job_id"
    ;;
  *" sweep "*)
    output=$(eval "$cmd")
    echo "$output" | sed 's/^/  /'
    sweep_id=$(echo "$output" | head -n 1 | cut -d' ' -f1)
    [ -n "$sweep_id" ] || { echo "sweep printed no sweep id"; exit 1; }
    echo "  -> sweep $sweep_id"
    ;;
  *)
    eval "$cmd"
    ;;
  esac
done

# What the commands left: the fetched files, the sweep's table, the deleted job; and demd stops
# cleanly.
for f in result.h5 summary.json result.xdmf series.csv log.txt spec.json; do
  [ -s "results/$f" ] || { echo "fetch -o results/ left no results/$f"; ls -la results; exit 1; }
done
python3 - "$work" "$job_id" <<'PY'
import csv, json, sys, os
work, job = sys.argv[1], sys.argv[2]
s = json.load(open(os.path.join(work, "results/summary.json")))
assert s["stop_reason"] == "converged", s["stop_reason"]
assert s["job_id"] == job, (s["job_id"], job)
series = json.load(open(os.path.join(work, "results/series.json")))
assert sorted(series) == ["kinetic_energy", "step"], sorted(series)
assert len(series["step"]) == len(series["kinetic_energy"]) > 100, len(series["step"])
assert series["step"][-1] == s["steps"], (series["step"][-1], s["steps"])
rows = list(csv.DictReader(open(os.path.join(work, "results/table.csv"))))
assert len(rows) == 3, rows
assert sorted(float(r["model.mu"]) for r in rows) == [0.2, 0.4, 0.5], rows
assert all(r["state"] == "succeeded" and int(r["steps"]) > 0 for r in rows), rows
assert not os.path.exists(os.path.join(work, "data/jobs", job)), "the deleted job's folder stays"
print("README commands: fetched", len(os.listdir(os.path.join(work, "results"))), "files,",
      len(rows), "sweep rows, job", job, "deleted")
PY
kill -TERM "$demd_pid"
code=0
wait "$demd_pid" || code=$?
demd_pid=
[ "$code" -eq 0 ] || { echo "demd exited $code after SIGTERM"; tail -5 demd.log; exit 1; }

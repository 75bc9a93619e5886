#!/usr/bin/env bash
# The main job: set-up, build, then relax the shipped 2k example the paper's way through the
# service: demd on 127.0.0.1 (free ports, read from DIR/demd.json), dem-client submit (which
# uploads the packing file), watch, fetch, and a summary of the result files.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
bash deploy/build.sh
out=${1:-out/cylinder-2k}
data=out/demd-data
rm -rf "$out" "$data"
mkdir -p "$out"

echo "== demd: data $data"
./build/server/daemon/demd --data-dir "$data" --rpc-listen 127.0.0.1:0 \
  --http-listen 127.0.0.1:0 --workers 1 >"$out/demd.out" 2>"$out/demd.log" &
demd_pid=$!
trap 'kill -TERM "$demd_pid" 2>/dev/null || true; wait "$demd_pid" 2>/dev/null || true' EXIT
for _ in $(seq 1 200); do
  [ -s "$data/demd.json" ] && break
  kill -0 "$demd_pid" 2>/dev/null || { cat "$out/demd.log"; exit 1; }
  sleep 0.05
done
read -r rpc_port http_port < <(python3 -c '
import json, sys
j = json.load(open(sys.argv[1]))
print(j["rpc"]["port"], j["http"]["port"])' "$data/demd.json")
export DEM_SERVER=127.0.0.1:$rpc_port
echo "== demd pid $demd_pid: JSON-RPC $DEM_SERVER, HTTP http://127.0.0.1:$http_port"
client=./build/client/dem-client

id=$("$client" submit examples/cylinder-2k/spec.json)
echo "== job $id submitted (examples/cylinder-2k/spec.json); watching"
set +e
"$client" watch "$id"
code=$?
set -e
echo "== job $id ended: dem-client exit code $code"
"$client" status "$id" | sed -n '3p;7,10p'
"$client" fetch "$id" result.h5 summary.json -o "$out"

echo "== demd: SIGTERM"
kill -TERM "$demd_pid"
set +e
wait "$demd_pid"
demd_code=$?
set -e
trap - EXIT
echo "== demd exit code $demd_code (log: $out/demd.log)"

python3 - "$out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print("stop reason         ", s["stop_reason"], "-", s["stop_message"])
print("steps, time         ", s["steps"], s["time"])
print("spheres             ", s["spheres"], "mobile", s["mobile"], "fixed", s["fixed"])
print("mean height change   %+.3f %%" % (100 * (s["final_mean_height_normalised"] - 1)))
print("peak mean height     %+.3f %%" % (100 * (s["max_mean_height_normalised"] - 1)))
print("mean displacement    %.4f d (max %.3f d)" % (s["mean_displacement"], s["max_displacement"]))
print("contact number       %.3f per mobile sphere" % s["contact_number_mobile"])
print("wall time            %.1f s on %d threads (%.0f steps/s)" % (
    s["wall_seconds"], s["threads"], s["steps_per_second"]))
PY
ls -l "$out"
command -v h5ls >/dev/null && h5ls -r "$out/result.h5" | head -40
exit "$code"

#!/usr/bin/env bash
# The main job: set-up, build, relax the shipped 2k example the paper's way with dem-worker,
# then summarise the result files. (Until the daemon exists the worker runs it directly.)
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
bash deploy/build.sh
out=${1:-out/cylinder-2k}
rm -rf "$out"
echo "== dem-worker: examples/cylinder-2k/spec.json -> $out"
set +e
./build/server/dem-worker --spec examples/cylinder-2k/spec.json --out "$out" |
  python3 -c '
import json, sys
for line in sys.stdin:
    e = json.loads(line)
    if e["event"] == "progress" and e["step"] % 10000 < 100:
        print("step %7d  t %7.1f  E/N %.3e  h/h0 %.5f  eta %5.0f s" % (
            e["step"], e["time"], e["kinetic_energy"], e["mean_height_normalised"], e["eta_seconds"]))
    elif e["event"] == "error":
        print("error:", e["message"])
'
code=${PIPESTATUS[0]}
set -e
echo "== dem-worker exit code $code"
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

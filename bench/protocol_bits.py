#!/usr/bin/env python3
"""Runs the 2k example's protocols with two dem-worker builds and compares their result.h5
files bit for bit (bench/same_bits.py): the check behind "same bits" in the commit messages of a
change to the drivers or the stage records. The cases: the 2k example to rest on each vector
path; relax + tilt, relax + compress (target stress, unload) and relax + tap on avx2 and avx512
(2 threads each). Exit 0 when every case has the same bits.

    /usr/bin/python3 bench/protocol_bits.py BASELINE_WORKER [NEW_WORKER] [--work DIR]

NEW_WORKER defaults to build/server/worker/dem-worker; a baseline is a worktree of an earlier
commit built with deploy/build.sh.
"""
import argparse
import copy
import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def specs():
    base = json.loads((ROOT / "examples/cylinder-2k/spec.json").read_text())
    base["packing"]["path"] = str(ROOT / "examples/cylinder-2k/cylinder-2k.txt")
    base["run"]["threads"] = 2
    yield "rest", base, ["portable", "avx2", "avx512"]
    stages = {
        "tilt": {"kind": "tilt", "rate": 3, "max_angle": 40, "after_avalanche": 2},
        "compress": {"kind": "compress", "strain_rate": 5e-4, "target_stress": 30,
                     "unload": True},
        "tap": {"kind": "tap", "taps": 2, "gamma": 2, "frequency": 0.5},
    }
    for name, stage in stages.items():
        s = copy.deepcopy(base)
        s["name"] = name
        s["run"]["stop"] = {"kinetic_energy_per_sphere": 1e-6, "check_every": 100,
                            "consecutive": 3}
        s["protocol"] = [{"kind": "relax", "name": "settle"}, stage]
        yield name, s, ["avx2", "avx512"]


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("baseline")
    ap.add_argument("new", nargs="?", default=str(ROOT / "build/server/worker/dem-worker"))
    ap.add_argument("--work", default="/tmp/dem-protocol-bits")
    args = ap.parse_args()
    work = pathlib.Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    failed = 0
    for name, spec, isas in specs():
        spec_path = work / f"{name}.json"
        spec_path.write_text(json.dumps(spec, indent=1))
        for isa in isas:
            outs = []
            for label, worker in (("baseline", args.baseline), ("new", args.new)):
                out = work / f"{name}-{isa}-{label}"
                env = dict(os.environ, DEM_ISA=isa)
                code = subprocess.run([worker, "--spec", str(spec_path), "--out", str(out),
                                       "--quiet"], env=env,
                                      stdout=subprocess.DEVNULL).returncode
                if code != 0:
                    print(f"{name} {isa} {label}: exit {code}")
                    failed += 1
                outs.append(out / "result.h5")
            same = subprocess.run([sys.executable, str(ROOT / "bench/same_bits.py"),
                                   str(outs[0]), str(outs[1])], capture_output=True, text=True)
            print(f"{name} {isa}: {same.stdout.strip().splitlines()[-1]}")
            failed += same.returncode != 0
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

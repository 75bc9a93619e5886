#!/usr/bin/env python3
"""The portable build on x86-64 CPUs older than this one, emulated by qemu-x86_64 (user mode):
Nehalem (SSE4.2, no AVX: the portable path) and Haswell (AVX2 and FMA, no AVX-512: the AVX2
path). On each, dem-worker runs 1,000 steps of the 2k example (its fixed shell 1 d thick, so
that most spheres move), with viscous and with hertzian tangential damping, on 2 threads:
without an illegal instruction, on the path that CPU has (log.txt, summary.json "isa"), to the
bits of the run on this machine's own best path.
The pair-kernel and candidate-scan unit tests run under Haswell too (every path the emulated CPU
has against the portable one), demd and dem-client start under Nehalem, and a DEM_ISA the CPU
lacks is a clear error.

  test_older_cpus.py BUILD_DIR SOURCE_DIR      (exit 77: no qemu-x86_64 here, skipped)
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile

import h5py
import numpy as np

BUILD, SOURCE = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
WORKER = os.path.join(BUILD, "server", "worker", "dem-worker")
QEMU = shutil.which("qemu-x86_64")
# name, qemu CPU model, the path the worker must take there
CPUS = [("Nehalem", "Nehalem", "portable"), ("Haswell", "Haswell-v4", "avx2")]


def qemu(cpu, argv, **kw):
    return subprocess.run([QEMU, "-cpu", cpu] + argv, capture_output=True, text=True, **kw)


def final_bits(out):
    with h5py.File(os.path.join(out, "result.h5")) as h:
        return {k: h["/particles/final/" + k][:].view(np.uint64)
                for k in ("position", "velocity", "angular_velocity")}


def summary(out):
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def main():
    if os.uname().machine != "x86_64" or QEMU is None:
        print("skipped: needs x86-64 and qemu-x86_64 (Debian qemu-user)")
        return 77
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what, flush=True)
        if not ok:
            failures.append(what)

    work = tempfile.mkdtemp(prefix="dem-older-cpus-")
    try:
        with open(os.path.join(SOURCE, "examples", "cylinder-2k", "spec.json")) as f:
            example = json.load(f)
        example["packing"]["path"] = os.path.join(SOURCE, "examples", "cylinder-2k",
                                                  "cylinder-2k.txt")
        example["run"].update(max_steps=1000, stop=None, threads=2, sample_every=500)
        example["fixed"]["boundary_distance"] = 1.0
        hertzian = json.loads(json.dumps(example))
        hertzian["model"].update(gamma_t=50, tangential_damping="hertzian")
        for law, spec in (("viscous", example), ("hertzian", hertzian)):
            path = os.path.join(work, law + ".json")
            with open(path, "w") as f:
                json.dump(spec, f)
            host_out = os.path.join(work, law + "-host")
            subprocess.run([WORKER, "--spec", path, "--out", host_out, "--quiet"], check=True,
                           stdout=subprocess.DEVNULL)
            reference = final_bits(host_out)
            for name, cpu, isa in CPUS:
                out = os.path.join(work, "%s-%s" % (law, name))
                env = dict(os.environ)
                env.pop("DEM_ISA", None)
                r = qemu(cpu, [WORKER, "--spec", path, "--out", out, "--quiet"], env=env)
                check(r.returncode == 0, "%s, %s: dem-worker exits 0 (got %d%s)" % (
                    law, name, r.returncode, "" if r.returncode == 0 else
                    "; " + r.stderr.strip()[-300:]))
                if r.returncode != 0:
                    continue
                with open(os.path.join(out, "log.txt")) as f:
                    log = f.read()
                check(("vector path %s " % isa) in log and summary(out)["isa"] == isa,
                      "%s, %s: takes the %s path" % (law, name, isa))
                bits = final_bits(out)
                check(all(np.array_equal(bits[k], reference[k]) for k in reference),
                      "%s, %s: the same final positions, velocities and spins, to the bit, as "
                      "the %s path here" % (law, name, summary(host_out)["isa"]))

        for test in ("test_pair_geometry", "test_candidate_scan"):
            r = qemu("Haswell-v4", [os.path.join(BUILD, "tests", "unit", test)])
            last = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-300:]
            check(r.returncode == 0, "Haswell: %s passes (%s)" % (test, last))
        for binary in (["server", "daemon", "demd"], ["client", "dem-client"]):
            r = qemu("Nehalem", [os.path.join(BUILD, *binary), "--help"])
            check(r.returncode == 0 and "usage" in (r.stdout + r.stderr).lower(),
                  "Nehalem: %s --help runs (exit %d)" % (binary[-1], r.returncode))
        for name, cpu, lacking in (("Nehalem", "Nehalem", "avx2"),
                                   ("Haswell", "Haswell-v4", "avx512")):
            forced = os.path.join(work, "forced-" + name)
            r = qemu(cpu, [WORKER, "--spec", os.path.join(work, "viscous.json"), "--out", forced,
                           "--quiet"], env=dict(os.environ, DEM_ISA=lacking))
            check(r.returncode == 2 and "DEM_ISA" in r.stdout + r.stderr,
                  "%s: DEM_ISA=%s is bad input naming DEM_ISA (exit %d)"
                  % (name, lacking, r.returncode))
            check(not os.path.exists(os.path.join(forced, "result.h5")),
                  "%s: DEM_ISA=%s writes no result" % (name, lacking))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if failures:
        print("%d check(s) failed" % len(failures))
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())

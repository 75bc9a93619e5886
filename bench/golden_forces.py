#!/usr/bin/env python3
"""Writes the golden forces of tests/physics/data/: one packing run by LAMMPS's
gran/hertz/history for a fixed number of steps (bench/lammps_case.py: the same law, dt and skin
as dem-worker's spec), and each sphere's force and torque at the end.

The packing: the spheres of examples/paper-36k below z = --cut (their input lines as they are),
every d = 1 (the spec's `monodisperse`, which turns the tomography's spread of diameters into
overlaps, so that the springs load from the first step), the cylinder's radius 15.2 with no
wall, the spheres within --shell of the side or the bottom fixed (a fixed layer that holds the
rest), the top open, gravity, mu 0.4, tangential springs, normal damping, no tangential damping
(so that both codes run exactly the same law: bench/lammps_case.py). The default cut (about
5,000 spheres) and skin (0.3 d) list enough pairs, all through the run, that the engine's force
loop splits over 2 threads (more than engine::parallel_threshold), so that the test's 2-thread
run is one; the skin changes no force. LAMMPS puts gravity on the fixed spheres too
(`--gravity-on-fixed`), so that their forces are demd's (their weight plus their pairs).

Writes into --out (default tests/physics/data/):
  golden-forces-packing.txt  the cut packing (x y z d)
  golden-forces.spec.json    dem-worker's spec for the same run (run.max_steps = --steps)
  golden-forces.h5           LAMMPS's result, by id (0-based, the packing's order): /id, /fixed,
                             /force, /torque (N x 3, reduced units: m g and m g d), attributes
                             lammps_version, steps, command

With --compare, also runs this build's dem-worker on the spec (1 and 2 threads) and prints the
largest difference of its forces from LAMMPS's (the ctest tests/physics/test_golden_forces.cpp
checks them, and the torques, at its tolerance).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
from vs_lammps import DATA36, WORKER, demd_spec  # noqa: E402

RADIUS = 15.2  # examples/paper-36k's cylinder


def cut_packing(cut):
    """The input lines of examples/paper-36k with z < cut, in their order."""
    lines = []
    with open(DATA36) as f:
        for line in f:
            values = line.split("#", 1)[0].split()
            if values and float(values[2]) < cut:
                lines.append(" ".join(values))
    return lines


def read_dump(path):
    """LAMMPS's write_dump custom file: {column: [values]} sorted by id."""
    with open(path) as f:
        text = f.read().splitlines()
    start = next(i for i, line in enumerate(text) if line.startswith("ITEM: ATOMS"))
    names = text[start].split()[2:]
    rows = [line.split() for line in text[start + 1:] if line.strip()]
    return {n: [float(r[k]) for r in rows] for k, n in enumerate(names)}


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--cut", type=float, default=6.0, help="keep the spheres below this z (d)")
    ap.add_argument("--shell", type=float, default=1.0, help="fixed layer's thickness (d)")
    ap.add_argument("--skin", type=float, default=0.3,
                    help="Verlet skin (d); it changes no force, only how many pairs are listed")
    ap.add_argument("--out", default=os.path.join(ROOT, "tests", "physics", "data"))
    ap.add_argument("--compare", action="store_true",
                    help="run this build's dem-worker too and print the differences")
    a = ap.parse_args()

    os.makedirs(a.out, exist_ok=True)
    packing = os.path.join(a.out, "golden-forces-packing.txt")
    lines = cut_packing(a.cut)
    with open(packing, "w") as f:
        f.write("# examples/paper-36k/cylinder-36k.txt, the spheres with z < %g (bench/"
                "golden_forces.py)\n# columns: x y z d\n" % a.cut)
        f.write("\n".join(lines) + "\n")
    spec = demd_spec("golden-forces-packing.txt", a.steps, 1, a.skin,
                     container={"type": "cylinder", "axis": "z", "center": [0, 0],
                                "radius": RADIUS, "bottom": 0.0, "walls": False},
                     fixed=a.shell)
    spec["name"] = "golden-forces"
    with open(os.path.join(a.out, "golden-forces.spec.json"), "w") as f:
        json.dump(spec, f, indent=1)
        f.write("\n")

    with tempfile.TemporaryDirectory(prefix="dem-golden-") as tmp:
        dump = os.path.join(tmp, "final.txt")
        subprocess.run([sys.executable, os.path.join(ROOT, "bench", "lammps_case.py"), packing,
                        "--out", tmp, "--radius", str(RADIUS), "--shell", str(a.shell),
                        "--steps", str(a.steps), "--skin", str(a.skin), "--gravity-on-fixed",
                        "--dump-forces", dump], check=True)
        subprocess.run(["lmp", "-in", "in.relax", "-log", "log.lammps", "-screen", "none"],
                       cwd=tmp, env=dict(os.environ, OMP_NUM_THREADS="1"), check=True)
        lam = read_dump(dump)
        version = subprocess.run(["lmp", "-h"], capture_output=True,
                                 text=True).stdout.splitlines()[1].split(" - ", 1)[1].strip()
    n = len(lam["id"])
    if n != len(lines):
        sys.exit("LAMMPS lost spheres: %d of %d left" % (n, len(lines)))
    import h5py
    import numpy as np
    command = "bench/golden_forces.py --steps %d --cut %g --shell %g --skin %g" % (
        a.steps, a.cut, a.shell, a.skin)
    with h5py.File(os.path.join(a.out, "golden-forces.h5"), "w") as h:
        h["id"] = np.array(lam["id"], dtype=np.int64) - 1
        h["fixed"] = (np.array(lam["type"]) == 2).astype(np.int64)
        h["force"] = np.array([lam["fx"], lam["fy"], lam["fz"]]).T
        h["torque"] = np.array([lam["tqx"], lam["tqy"], lam["tqz"]]).T
        h.attrs["lammps_version"] = "LAMMPS " + version
        h.attrs["steps"] = a.steps
        h.attrs["command"] = command
        h.attrs["what"] = ("gran/hertz/history on golden-forces.spec.json (golden-forces-packing"
                           ".txt): force and torque on each sphere at step %d, after the last "
                           "force computation; reduced units d = m = g = 1" % a.steps)
    print("wrote %s: %d spheres (%d fixed), %d steps, LAMMPS %s"
          % (a.out, n, sum(t == 2 for t in lam["type"]), a.steps, version))
    if a.compare:
        compare(a.out, lam)


def compare(folder, lam):
    """dem-worker on the spec at 1 and 2 threads: the largest differences from LAMMPS."""
    import h5py
    import numpy as np
    f_l = np.array([lam["fx"], lam["fy"], lam["fz"]]).T
    for threads in (1, 2):
        with tempfile.TemporaryDirectory(prefix="dem-golden-") as tmp:
            subprocess.run([WORKER, "--spec", os.path.join(folder, "golden-forces.spec.json"),
                            "--out", tmp, "--threads", str(threads), "--quiet"], check=True,
                           stdout=subprocess.DEVNULL)
            with h5py.File(os.path.join(tmp, "result.h5")) as h:
                f = h["/particles/final/force"][:]
        df = np.linalg.norm(f - f_l, axis=1)
        scale = np.maximum(np.linalg.norm(f_l, axis=1), 1.0)
        print("dem-worker %d thread(s): largest |F - F_lammps| = %.3e m g (largest |F| %.3g m g),"
              " largest |F - F_lammps| / max(|F_lammps|, m g) = %.3e"
              % (threads, df.max(), np.linalg.norm(f_l, axis=1).max(), (df / scale).max()))


if __name__ == "__main__":
    main()

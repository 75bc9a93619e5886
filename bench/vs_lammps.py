#!/usr/bin/env python3
"""demd vs LAMMPS on the same packing, same law, same dt and skin, same machine, one invocation.

Sections (all by default; pick with --only):
  check       100 steps from the same start: largest position difference between the codes
  throughput  fixed number of steps after a warm-up, LAMMPS 1 and 2 MPI ranks vs demd 1 and 2
              threads, A B A B alternation, --reps repetitions: wall s, steps/s, mobile
              particle-steps/s, ratio demd / LAMMPS (median and spread), peak memory
  scaling     demd on 2k, 36k and copies of one settled periodic cell (~4.5k, ~289k, ~1.16M
              spheres): time per particle-step, memory per sphere, 2-thread efficiency and
              its ceiling on this machine (two 1-thread runs at once)
  quiet       throughput in the quiet phase of the relaxation to rest: both codes from their own
              state at step --quiet-start (demd's checkpoint, LAMMPS's restart file), as
              throughput times it
  rest        the whole 36k relaxation to the kinetic-energy stop with tangential damping, both
              codes, same stop rule: wall s, steps, contact number, mean height
"""
import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORKER = os.path.join(ROOT, "build", "server", "worker", "dem-worker")
DATA36 = os.path.join(ROOT, "examples", "paper-36k", "cylinder-36k.txt")
DATA2 = os.path.join(ROOT, "examples", "cylinder-2k", "cylinder-2k.txt")


# The CPU that every run with one thread or one rank is pinned to (None: not pinned), so that a
# 1 thread vs 1 rank pairing compares the two codes on the same core: a VM may run one vCPU
# slower than the other (the core probe in the header shows how much).
SINGLE_CPU = None


def pinned(workers):
    """The command prefix that pins a run of this many threads or ranks (none for several)."""
    return ["taskset", "-c", str(SINGLE_CPU)] if workers == 1 and SINGLE_CPU is not None else []


def timed(cmd, cwd=None, env=None, ok=(0, 3)):
    """Runs cmd under GNU time; returns (stdout, stderr, peak RSS in KiB). ok: the exit codes
    that are not a failure (dem-worker: done, cap reached; 6 when it is told to suspend)."""
    r = subprocess.run(["/usr/bin/time", "-v"] + cmd, cwd=cwd, env=env, capture_output=True,
                       text=True)
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
    if r.returncode not in ok:
        sys.exit("failed (%d): %s\n%s" % (r.returncode, " ".join(cmd), r.stderr[-3000:]))
    return r.stdout, r.stderr, int(m.group(1)) if m else 0


def demd_spec(packing, steps, threads, skin, gamma_t=0.0, damping="viscous", stop=None,
              container=None, fixed=4.0, sample_every=None):
    return {
        "name": "bench",
        "packing": {"path": packing},
        "length_unit": 1.0,
        "monodisperse": True,
        "model": {"kn": 1e5, "kt_over_kn": 0.4, "mu": 0.4, "gamma_n": 50, "gamma_t": gamma_t,
                  "tangential_damping": damping},
        "container": container or {"type": "cylinder", "axis": "z", "center": [0, 0],
                                   "radius": 15.2, "bottom": 0.0, "walls": False},
        "fixed": {"boundary_distance": fixed},
        "run": {"dt": 1e-3, "max_steps": steps, "threads": threads, "skin": skin,
                "stop": stop, "sample_every": sample_every or steps,
                "max_wall_seconds": 86400, "checkpoint_every_seconds": 1e9},
        "analysis": {"contacts": False, "stress": False},
    }


def write_run(work, spec):
    """Writes spec to work/spec.json and empties work/out; returns (spec path, out folder)."""
    os.makedirs(work, exist_ok=True)
    path = os.path.join(work, "spec.json")
    with open(path, "w") as f:
        json.dump(spec, f)
    out = os.path.join(work, "out")
    shutil.rmtree(out, ignore_errors=True)
    return path, out


def seconds_after(out, warmup):
    """Wall seconds of a finished run's steps after the warm-up, from its series."""
    import h5py
    with h5py.File(os.path.join(out, "result.h5")) as h:
        steps = list(h["/series/step"][:])
        wall = h["/series/wall_seconds"][:]
    return wall[-1] - wall[steps.index(warmup)]


def run_worker(worker, args, threads, isa=None, ok=(0, 3)):
    """dem-worker with args and --quiet, on `threads` threads (pinned when 1), on vector path isa
    (DEM_ISA; None: the worker's own choice); returns (stdout, peak KiB)."""
    env = dict(os.environ)
    env.pop("DEM_ISA", None)
    if isa:
        env["DEM_ISA"] = isa
    stdout, _, rss = timed(pinned(threads) + [worker] + args + ["--quiet"], env=env, ok=ok)
    return stdout, rss


def run_demd(work, spec, warmup, worker=WORKER, isa=None):
    """Returns (seconds for the steps after warm-up, summary, peak KiB, h5 path). isa: the vector
    path (DEM_ISA) to run; None: the worker's own choice (the best the CPU has)."""
    path, out = write_run(work, spec)
    stdout, rss = run_worker(worker, ["--spec", path, "--out", out], spec["run"]["threads"], isa)
    summary = json.loads(stdout.strip().splitlines()[-1])["summary"]
    seconds = seconds_after(out, warmup) if warmup else summary["wall_seconds"]
    return seconds, summary, rss, os.path.join(out, "result.h5")


def run_lammps(work, ranks, steps, warmup, skin, gamma_t=0.0, halt=0.0, dump="",
               write_restart="", read_restart=""):
    """LAMMPS on the 36k packing (bench/lammps_case.py), from rest or from read_restart; returns
    (seconds of the last run's loop, its steps, peak KiB of all ranks, time shares, the log)."""
    os.makedirs(work, exist_ok=True)
    cmd = [sys.executable, os.path.join(ROOT, "bench", "lammps_case.py"), DATA36, "--out", work,
           "--steps", str(steps), "--warmup", str(warmup), "--skin", str(skin),
           "--gamma-t", str(gamma_t), "--halt", str(halt)]
    if dump:
        cmd += ["--dump", dump]
    if write_restart:
        cmd += ["--write-restart", write_restart]
    if read_restart:
        cmd += ["--read-restart", read_restart]
    subprocess.run(cmd, check=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    mpi = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)] if ranks > 1 \
        else []
    _, _, rss = timed(mpi + pinned(ranks) +
                      ["lmp", "-in", "in.relax", "-log", "log.lammps", "-screen", "none"],
                      cwd=work, env=env)
    log = open(os.path.join(work, "log.lammps")).read()
    loops = re.findall(r"Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps", log)
    seconds, nsteps = float(loops[-1][0]), int(loops[-1][1])
    shares = dict(re.findall(r"^(Pair|Neigh|Comm|Output|Modify|Other)\s*\|.*\|\s*([\d.]+)\s*$",
                             log, re.M))
    return seconds, nsteps, rss * ranks, shares, log


def run_demd_pair(work, spec, warmup):
    """Two 1-thread runs of spec at once, pinned to CPUs 0 and 1: the speed each core keeps while
    the other is busy too (shared caches, memory, a host's other tenants). Returns the two
    seconds for the steps after warm-up."""
    spec = dict(spec, run=dict(spec["run"], threads=1))
    procs, outs = [], []
    for cpu in (0, 1):
        path, out = write_run(os.path.join(work, "cpu%d" % cpu), spec)
        outs.append(out)
        procs.append(subprocess.Popen(["taskset", "-c", str(cpu), WORKER, "--spec", path,
                                       "--out", out, "--quiet"], stdout=subprocess.DEVNULL))
    for p in procs:
        if p.wait() not in (0, 3):
            sys.exit("failed: two 1-thread runs at once (%s)" % work)
    return [seconds_after(out, warmup) for out in outs]


def spread(v):
    return "%.3f [%.3f..%.3f]" % (statistics.median(v), min(v), max(v))


def section_check(tmp, skin):
    print("\n== check: positions after 100 steps from the same start (gamma_t = 0)")
    dump = os.path.join(tmp, "lmp-check", "final.txt")
    run_lammps(os.path.join(tmp, "lmp-check"), 1, 100, 0, skin, dump=dump)
    _, _, _, h5 = run_demd(os.path.join(tmp, "demd-check"),
                           demd_spec(DATA36, 100, 1, skin), 0)
    import h5py
    import numpy as np
    with h5py.File(h5) as f:
        x = f["/particles/final/position"][:]
        x0 = f["/particles/initial/position"][:]
    lam = np.loadtxt(dump, skiprows=9)
    lam = lam[np.argsort(lam[:, 0])]
    d = np.linalg.norm(x - lam[:, 1:4], axis=1)
    moved = np.linalg.norm(x - x0, axis=1)
    print("largest |x_demd - x_lammps| = %.3e d (mean %.3e d); largest displacement in the "
          "100 steps %.3f d" % (d.max(), d.mean(), moved.max()))
    return d.max()


def section_throughput(tmp, steps, warmup, reps, skins, baseline=None, isas=None):
    """LAMMPS and demd interleaved (A B A B), and with `baseline` (another build's dem-worker)
    a third run of each pairing: the speed of this build against that one, same machine, same
    invocation. isas: demd's rows once per vector path (DEM_ISA), in the same interleaving."""
    isas = isas or [None]
    print("\n== throughput: 36k paper relaxation, %d steps after %d warm-up, %d reps, "
          "A B A B%s%s" % (steps, warmup, reps, ", baseline " + baseline if baseline else "",
                          ", vector paths " + " ".join(isas) if isas != [None] else ""))
    mobile = None
    rows = {}
    lammps = shutil.which("lmp") is not None
    for skin in skins:
        for rep in range(reps):
            for threads in (1, 2):
                line = "  skin %g rep %d:" % (skin, rep + 1)
                if lammps:
                    t, nsteps, rss, shares, _ = run_lammps(
                        os.path.join(tmp, "lmp-%g-%d" % (skin, threads)), threads, steps, warmup,
                        skin)
                    rows.setdefault(("lammps", threads, skin), []).append((t, rss, shares))
                    line += " LAMMPS %d rank(s) %.2f s," % (threads, t)
                spec = demd_spec(DATA36, warmup + steps, threads, skin, sample_every=warmup)
                for isa in isas:
                    s, summary, rss2, _ = run_demd(
                        os.path.join(tmp, "demd-%g-%d" % (skin, threads)), spec, warmup, isa=isa)
                    mobile = summary["mobile"]
                    rows.setdefault((demd_row(isa), threads, skin), []).append((s, rss2, {}))
                    line += " %s (%s) %d thread(s) %.2f s" % (
                        demd_row(isa), summary.get("isa", "?"), threads, s)
                if baseline:
                    b, _, rss3, _ = run_demd(os.path.join(tmp, "base-%g-%d" % (skin, threads)),
                                             spec, warmup, worker=baseline)
                    rows.setdefault(("demd-baseline", threads, skin), []).append((b, rss3, {}))
                    line += ", baseline %.2f s" % b
                print(line, flush=True)
    print_runs(rows, steps, mobile)
    if lammps:
        print_pairings(rows, isas, skins, "")
        for skin in skins:
            sh = rows[("lammps", 1, skin)][0][2]
            print("LAMMPS 1 rank, skin %g, time shares %%: %s" % (skin, sh))
    else:
        print("no LAMMPS (lmp) on this machine: its rows are left out")
    if baseline:
        print("\n| this build | threads | skin | this build / baseline speed (median [min..max] "
              "over reps) |")
        print("|---|---|---|---|")
        for isa in isas:
            for skin in skins:
                for th in (1, 2):
                    base = [x[0] for x in rows[("demd-baseline", th, skin)]]
                    dem = [x[0] for x in rows[(demd_row(isa), th, skin)]]
                    print("| %s | %d | %g | %s |" % (demd_row(isa), th, skin,
                                                    spread([a / b for a, b in zip(base, dem)])))
    return rows


def demd_row(isa):
    """The name of demd's rows for a vector path (None: the worker's own choice)."""
    return "demd" if isa is None else "demd " + isa


def print_runs(rows, steps, mobile):
    """The table of runs: rows[(code, threads, skin)] = [(seconds, peak KiB, shares), ...]."""
    print("\n| code | ranks/threads | skin | wall s (median) | steps/s | mobile particle-steps/s"
          " | peak memory MiB |")
    print("|---|---|---|---|---|---|---|")
    for (code, th, skin), v in sorted(rows.items()):
        w = [x[0] for x in v]
        med = statistics.median(w)
        print("| %s | %d | %g | %s | %.0f | %.2f M | %.0f |" % (
            code, th, skin, spread(w), steps / med, steps * mobile / med / 1e6,
            max(x[1] for x in v) / 1024))


def print_pairings(rows, isas, skins, phase):
    """demd's speed over LAMMPS's, 1 thread vs 1 rank and 2 vs 2, per repetition."""
    print("\n| pairing | skin | demd / LAMMPS speed%s (median [min..max] over reps) |" % phase)
    print("|---|---|---|")
    for isa in isas:
        for skin in skins:
            for th in (1, 2):
                lam = [x[0] for x in rows[("lammps", th, skin)]]
                dem = [x[0] for x in rows[(demd_row(isa), th, skin)]]
                print("| %s %d thread(s) vs %d rank(s) | %g | %s |" % (
                    demd_row(isa), th, th, skin, spread([a / b for a, b in zip(lam, dem)])))


def cpu_header():
    """The CPU model, family and the flags that pick the vector paths, from /proc/cpuinfo."""
    info = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if ":" in line:
                    k, v = line.split(":", 1)
                    info.setdefault(k.strip(), v.strip())
    except OSError:
        return "cpu: unknown (no /proc/cpuinfo)"
    flags = set(info.get("flags", "").split())
    have = " ".join("%s=%s" % (f, "yes" if f in flags else "no")
                    for f in ("avx2", "fma", "avx512f", "avx512vl"))
    return "cpu: %s, family %s, model %s; %s" % (info.get("model name", "?"),
                                                info.get("cpu family", "?"),
                                                info.get("model", "?"), have)


CELL = 16.0  # side of the periodic cell, d


def periodic_cell(tmp, settle_steps=2000):
    """A 16 d square cell cut from the 36k interior (a 16 d tall slab), made periodic in x and y:
    spheres near its + faces are dropped so that images do not overlap, then the cell settles
    for settle_steps in a box periodic in x and y (bottom wall, fixed bottom layer), which closes
    the gaps at its faces. Returns the settled centres wrapped into the cell."""
    import h5py
    import numpy as np
    pts = np.loadtxt(DATA36)[:, :3]
    lo = np.array([-8.0, -8.0, 6.0])
    inside = np.all((pts >= lo) & (pts < lo + CELL - 0.55), axis=1)
    cube = pts[inside] - lo + np.array([0, 0, 0.5])
    path = os.path.join(tmp, "cell-raw.txt")
    np.savetxt(path, cube, fmt="%.6f")
    _, _, _, h5 = run_demd(os.path.join(tmp, "cell-settle"),
                           demd_spec(path, settle_steps, 2, 0.1, container=cell_box(1, 1),
                                     fixed=2.0), 0)
    with h5py.File(h5) as h:
        x = h["/particles/final/position"][:]
    x[:, :2] = np.mod(x[:, :2], CELL)
    return x


def cell_box(nx, ny):
    return {"type": "box", "lo": [0, 0, 0], "hi": [CELL * nx, CELL * ny, CELL + 20],
            "periodic": [True, True, False], "walls": True}


def replicate_cell(tmp, cell, nx, ny):
    """nx x ny copies of the settled periodic cell side by side: a seamless periodic bed, in which
    every sphere has the surroundings it has in one cell."""
    import numpy as np
    out = [cell + CELL * np.array([i, j, 0]) for i in range(nx) for j in range(ny)]
    allp = np.concatenate(out)
    path = os.path.join(tmp, "periodic-%d.txt" % len(allp))
    np.savetxt(path, allp, fmt="%.9f")
    return path, len(allp), cell_box(nx, ny)


PROBE = os.path.join(ROOT, "build", "bench", "core-probe")


def line_transfer_ns():
    """core-probe's time for a cache line from CPU 0 to CPU 1 (ns), or None."""
    if not os.path.exists(PROBE) or os.cpu_count() < 2:
        return None
    out = subprocess.run([PROBE, "--line"], capture_output=True, text=True).stdout.strip()
    try:
        return float(out)
    except ValueError:
        return None


def ns_or_unknown(ns):
    return "%.0f" % ns if ns is not None else "?"


def efficiency(t1, t2):
    """2-thread efficiency t1 / (2 t2), in per cent."""
    return 100 * t1 / (2 * t2)


def section_scaling(tmp, steps, warmup, cells=(1, 8, 16), rounds=1, pair_max=400000):
    print("\n== scaling: demd, %d steps after %d warm-up, best of %d round(s)"
          % (steps, warmup, rounds))
    cases = [("2k cylinder", DATA2, 2500, {"type": "cylinder", "axis": "z", "center": [0, 0],
                                          "radius": 6.0, "bottom": 0.0, "walls": False}, 4.0),
             ("36k cylinder", DATA36, 36461, None, 4.0)]
    # Copies of one settled periodic cell (~4.5k spheres): the same motion per sphere whatever the
    # number of copies, so only N changes along this series (1 copy, 8x8 ~ 289k, 16x16 ~ 1.16M).
    cell = periodic_cell(tmp)
    for nx in cells:
        path, n, box = replicate_cell(tmp, cell, nx, nx)
        cases.append(("periodic %dx%d cells" % (nx, nx), path, n, box, 2.0))
    # Each round runs every case once, so that a slow spell of the machine hits one round of
    # every case rather than all rounds of one; the table takes each case's fastest round (the
    # cost of the work itself; the spells only add).
    best = {}
    per_round = []  # (line transfer ns, {case: (1-thread s, 2-thread s)})
    for rnd in range(rounds):
        # The 2-thread efficiency depends on how long a cache line takes between the two CPUs,
        # which the host can change from one minute to the next: read it with each round.
        line = line_transfer_ns()
        print("  round %d: a cache line from CPU 0 to CPU 1: %s ns"
              % (rnd + 1, ns_or_unknown(line)), flush=True)
        times = {}
        per_round.append((line, times))
        for name, path, n, box, shell in cases:
            for threads in (1, 2):
                s, summary, rss, _ = run_demd(os.path.join(tmp, "scale-%d-%d" % (n, threads)),
                                              demd_spec(path, warmup + steps, threads, 0.1,
                                                        container=box, fixed=shell,
                                                        sample_every=warmup), warmup)
                print("  round %d: %s, %d thread(s): %.2f s" % (rnd + 1, name, threads, s),
                      flush=True)
                times.setdefault(name, {})[threads] = s
                key = (name, threads)
                peak = max(rss, best[key][2]) if key in best else rss  # the largest of the rounds
                fastest = min(s, best[key][0]) if key in best else s
                best[key] = (fastest, summary["mobile"], peak)
            # The ceiling of the 2-thread efficiency on this machine: two 1-thread runs at once.
            # Work split in proportion to the two cores' speeds then, 2 threads would take
            # 1 / (1/t0 + 1/t1) and reach an efficiency of t_alone (1/t0 + 1/t1) / 2.
            if n <= pair_max and os.cpu_count() >= 2 and shutil.which("taskset"):
                t0, t1 = run_demd_pair(os.path.join(tmp, "scale-%d-pair" % n),
                                       demd_spec(path, warmup + steps, 1, 0.1, container=box,
                                                 fixed=shell, sample_every=warmup), warmup)
                print("  round %d: %s, two 1-thread runs at once: %.2f s, %.2f s"
                      % (rnd + 1, name, t0, t1), flush=True)
                rate = 1 / t0 + 1 / t1  # the pair's speed: the round with the fastest counts
                if (name, "pair") not in best or rate > best[(name, "pair")]:
                    best[(name, "pair")] = rate
    print("| case | spheres | mobile | threads | s | ns per particle-step | ns per mobile "
          "particle-step | memory per sphere (B) | 2-thread efficiency | its ceiling here |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, path, n, box, shell in cases:
        for threads in (1, 2):
            s, mobile, rss = best[(name, threads)]
            eff = "" if threads == 1 else "%.0f %%" % efficiency(best[(name, 1)][0], s)
            ceiling = ""
            if threads == 2 and (name, "pair") in best:
                ceiling = "%.0f %%" % (100 * best[(name, 1)][0] * best[(name, "pair")] / 2)
            print("| %s | %d | %d | %d | %.2f | %.1f | %.1f | %.0f | %s | %s |" % (
                name, n, mobile, threads, s, 1e9 * s / (steps * n), 1e9 * s / (steps * mobile),
                rss * 1024 / n, eff, ceiling), flush=True)
    print("(its ceiling here: the efficiency two 1-thread runs at once, pinned to CPUs 0 and 1, "
          "would give if they were one program's two halves; the fastest round of each; cases "
          "up to %d spheres)" % pair_max)
    print("\n2-thread efficiency of each round (its own 1- and 2-thread runs) with the line "
          "transfer time read before it:")
    print("| round | line CPU 0 -> 1 (ns) | " + " | ".join(c[0] for c in cases) + " |")
    print("|---|---|" + "---|" * len(cases))
    for rnd, (line, times) in enumerate(per_round):
        effs = ["%.0f %%" % efficiency(times[c[0]][1], times[c[0]][2])
                if c[0] in times and 2 in times[c[0]] else "" for c in cases]
        print("| %d | %s | %s |" % (rnd + 1, ns_or_unknown(line),
                                    " | ".join(effs)), flush=True)


REST_STOP = {"kinetic_energy_per_sphere": 1e-8, "check_every": 100, "consecutive": 1}
# demd keeps the cylinder's wall so that a sphere thrown over the rim cannot fall forever (LAMMPS
# drops such a sphere instead); the wall touches no sphere of the packing itself.
WALLED = {"type": "cylinder", "axis": "z", "center": [0, 0], "radius": 15.2, "bottom": 0.0,
          "walls": True}


def rest_spec(threads, skin, sample_every=None):
    """The 36k relaxation to rest with tangential damping (demd 'hertzian' gamma_t 50 = LAMMPS
    gt 100), as the rest and quiet sections run it."""
    return demd_spec(DATA36, 400000, threads, skin, gamma_t=50, damping="hertzian",
                     stop=REST_STOP, container=WALLED, sample_every=sample_every)


def series_csv(out):
    """A run's series.csv as {column: [values]}."""
    import csv
    with open(os.path.join(out, "series.csv")) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]} if rows else {}


def section_quiet(tmp, start, steps, warmup, reps, skin, isas=None):
    """Throughput in the quiet phase of the relaxation to rest: each code runs the 36k relaxation
    (as in the rest section) to step `start` once, 2 ranks / 2 threads, and saves its state
    (demd: --suspend-at-step, a checkpoint; LAMMPS: write_restart); each repetition then runs
    `warmup` + `steps` steps from that state, 1 and 2 ranks / threads, A B A B, and times the
    `steps`. Returns the rows as section_throughput's."""
    isas = isas or [None]
    end = start + warmup + steps
    every = math.gcd(start, warmup, steps)  # a sample at both ends of the timed steps
    print("\n== quiet phase: 36k relaxation to rest (tangential damping, as in the rest section) "
          "from its state at step %d, %d steps after %d warm-up, %d reps, A B A B"
          % (start, steps, warmup, reps))
    spec_path, prefix_out = write_run(os.path.join(tmp, "quiet-demd"), rest_spec(2, skin, every))
    run_worker(WORKER, ["--spec", spec_path, "--out", prefix_out, "--suspend-at-step", str(start)],
               2, ok=(6,))
    energy = series_csv(prefix_out)
    print("  demd at step %d: (KE + Erot) per mobile sphere %.3g m g d"
          % (energy["step"][-1], energy["kinetic_energy"][-1]), flush=True)
    if energy["step"][-1] != start:
        sys.exit("demd did not stop at step %d" % start)
    lammps = shutil.which("lmp") is not None
    restart = os.path.join(tmp, "quiet-lmp", "restart.%d" % start)
    if lammps:
        _, _, _, _, log = run_lammps(os.path.join(tmp, "quiet-lmp"), 2, start, 0, skin,
                                     gamma_t=50, halt=1e-8, write_restart=restart)
        last = re.findall(r"^\s*(\d+)\s+([\d.eE+-]+)\s*$", log, re.M)[-1]
        print("  LAMMPS at step %s: (KE + Erot) per mobile sphere %.3g" % (last[0],
                                                                           float(last[1])))
        if int(last[0]) != start:
            sys.exit("LAMMPS did not run to step %d (came to rest?)" % start)
    rows = {}
    for rep in range(reps):
        for threads in (1, 2):
            line = "  rep %d:" % (rep + 1)
            if lammps:
                t, _, rss, shares, _ = run_lammps(
                    os.path.join(tmp, "quiet-lmp-%d" % threads), threads, steps, warmup, skin,
                    gamma_t=50, halt=1e-8, read_restart=restart)
                rows.setdefault(("lammps", threads, skin), []).append((t, rss, shares))
                line += " LAMMPS %d rank(s) %.2f s," % (threads, t)
            for isa in isas:
                out = os.path.join(tmp, "quiet-demd-%d" % threads, "out")
                shutil.rmtree(out, ignore_errors=True)
                shutil.copytree(prefix_out, out)
                _, rss = run_worker(WORKER, ["--spec", spec_path, "--out", out, "--resume",
                                             "--threads", str(threads), "--suspend-at-step",
                                             str(end)], threads, isa, ok=(6,))
                series = series_csv(out)
                if series["step"][-1] != end:
                    sys.exit("demd came to rest before step %d: choose an earlier start" % end)
                wall = dict(zip(series["step"], series["wall_seconds"]))
                s = wall[end] - wall[start + warmup]
                rows.setdefault((demd_row(isa), threads, skin), []).append((s, rss, {}))
                line += " %s %d thread(s) %.2f s" % (demd_row(isa), threads, s)
            print(line, flush=True)
    print_runs(rows, steps, rest_mobile_count())
    if lammps:
        print_pairings(rows, isas, [skin], " in the quiet phase")
        print("LAMMPS 1 rank, quiet phase, time shares %%: %s" % rows[("lammps", 1, skin)][0][2])
    return rows


def mobile_mask(pts):
    """The mobile spheres of the 36k packing: those outside its 4 d fixed shell."""
    import numpy as np
    return ~((np.hypot(pts[:, 0], pts[:, 1]) > 11.2) | (pts[:, 2] < 4.0))


def rest_mobile_count():
    import numpy as np
    return int(np.sum(mobile_mask(np.loadtxt(DATA36)[:, :3])))


def section_rest(tmp, skin, threads, isas=None, baseline=None):
    """LAMMPS once, then demd once per vector path in isas (None: the best the CPU has), and
    with `baseline` (another build's dem-worker) that build once, on its own choice of path."""
    print("\n== time to rest: 36k, tangential damping 25 xi^1/2 v_t (demd 'hertzian' gamma_t 50 "
          "= LAMMPS gt 100), stop at (KE + Erot) per mobile sphere < 1e-8, checked every 100 steps")
    t, nsteps, _, _, log = run_lammps(os.path.join(tmp, "lmp-rest"), threads, 400000, 0, skin,
                                      gamma_t=50, halt=1e-8,
                                      dump=os.path.join(tmp, "lmp-rest", "final.txt"))
    runs = []
    for isa in isas or [None]:
        s, summary, _, h5 = run_demd(os.path.join(tmp, "demd-rest"), rest_spec(threads, skin), 0,
                                     isa=isa)
        runs.append((summary.get("isa", isa or "?"), s, summary))
    if baseline:
        s, summary, _, _ = run_demd(os.path.join(tmp, "base-rest"), rest_spec(threads, skin), 0,
                                    worker=baseline)
        runs.append(("baseline", s, summary))
    import numpy as np
    lam = np.loadtxt(os.path.join(tmp, "lmp-rest", "final.txt"), skiprows=9)
    lam = lam[np.argsort(lam[:, 0])]
    pts = np.loadtxt(DATA36)[:, :3]
    mobile_all = mobile_mask(pts)
    kept = (lam[:, 0] - 1).astype(int)  # ids of the spheres LAMMPS still has
    mobile = mobile_all[kept]
    h_l = lam[mobile, 3].mean() / pts[kept][mobile, 2].mean()
    z_l = contact_number(lam[:, 1:4], mobile)
    print("| code | %d ranks/threads | steps | wall s | contact number (mobile) | mean height |"
          % threads)
    print("|---|---|---|---|---|---|")
    print("| LAMMPS | %d | %d | %.1f | %.3f | %+.3f %% |" % (threads, nsteps, t, z_l,
                                                           100 * (h_l - 1)))
    for isa, s, summary in runs:
        print("| demd %s | %d | %d | %.1f | %.3f | %+.3f %% |" % (
            isa, threads, summary["steps"], s, summary["contact_number_mobile"],
            100 * (summary["final_mean_height_normalised"] - 1)))
    for isa, s, _ in runs:
        print("demd %s / LAMMPS wall time: %.3f" % (isa, s / t))
    if baseline:
        for isa, s, _ in runs[:-1]:
            print("demd %s / baseline wall time: %.3f" % (isa, s / runs[-1][1]))


def contact_number(x, mobile):
    """Contacts (centre distance < 1) per mobile sphere, by a cell search."""
    import numpy as np
    from collections import defaultdict
    cells = defaultdict(list)
    key = np.floor(x).astype(int)
    for i, k in enumerate(map(tuple, key)):
        cells[k].append(i)
    count = np.zeros(len(x), int)
    for i in np.nonzero(mobile)[0]:
        kx, ky, kz = key[i]
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for j in cells.get((kx + dx, ky + dy, kz + dz), ()):
                        if j != i and np.sum((x[i] - x[j]) ** 2) < 1.0:
                            count[i] += 1
    return count[mobile].mean()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--only", nargs="*",
                    default=["check", "throughput", "quiet", "scaling", "rest"])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--skins", type=float, nargs="*", default=[0.1, 0.3])
    ap.add_argument("--scaling-steps", type=int, default=500)
    ap.add_argument("--scaling-cells", type=int, nargs="*", default=[1, 8, 16],
                    help="copies a side of the settled periodic cell (e.g. 1 2 3 4 6 8: where the "
                         "spheres outgrow the caches)")
    ap.add_argument("--scaling-rounds", type=int, default=2,
                    help="runs of each scaling case, interleaved; the table takes the fastest")
    ap.add_argument("--scaling-pair-max", type=int, default=400000,
                    help="largest scaling case (spheres) that also runs as two 1-thread runs at "
                         "once, for the machine's ceiling of the 2-thread efficiency")
    ap.add_argument("--rest-threads", type=int, default=2)
    ap.add_argument("--quiet-start", type=int, default=30000,
                    help="the step of the relaxation to rest that the quiet section starts from")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    ap.add_argument("--pin-cpu", type=int, default=0, metavar="CPU",
                    help="pin every 1-thread and 1-rank run to this CPU (taskset), so that both "
                         "codes' single runs use the same core; -1: no pinning (default 0)")
    ap.add_argument("--isa", nargs="*", metavar="PATH",
                    help="run demd's throughput rows once per vector path (portable avx2 avx512, "
                         "set as DEM_ISA); default: the best one the CPU has")
    ap.add_argument("--baseline-worker", metavar="DEM_WORKER",
                    help="another build's dem-worker: throughput also runs it, interleaved, and "
                         "gives this build's speed over it (e.g. a worktree of the last release)")
    a = ap.parse_args()
    global SINGLE_CPU
    if a.pin_cpu >= 0 and shutil.which("taskset"):
        SINGLE_CPU = a.pin_cpu
    print("machine: %s, %d cores; %s" % (os.uname().machine, os.cpu_count(),
          subprocess.run(["lmp", "-h"], capture_output=True, text=True).stdout.splitlines()[1]
          if shutil.which("lmp") else "no LAMMPS"))
    print(cpu_header())
    commit = subprocess.run(["git", "-C", ROOT, "describe", "--always", "--dirty"],
                            capture_output=True, text=True).stdout.strip()
    print("commit %s; dem-worker %s; vector path %s; 1-thread and 1-rank runs %s" % (
        commit or "?", WORKER, " ".join(a.isa) if a.isa else "the best the CPU has (DEM_ISA unset)",
        "on CPU %d" % SINGLE_CPU if SINGLE_CPU is not None else "not pinned"))
    if os.path.exists(PROBE):
        print(subprocess.run([PROBE], capture_output=True, text=True).stdout.strip())
    tmp = tempfile.mkdtemp(prefix="dem-bench-")
    try:
        if "check" in a.only:
            section_check(tmp, 0.1)
        if "throughput" in a.only:
            section_throughput(tmp, a.steps, a.warmup, a.reps, a.skins,
                               os.path.abspath(a.baseline_worker) if a.baseline_worker else None,
                               a.isa)
        if "quiet" in a.only:
            section_quiet(tmp, a.quiet_start, a.steps, a.warmup, a.reps, 0.1, a.isa)
        if "scaling" in a.only:
            section_scaling(tmp, a.scaling_steps, 100, a.scaling_cells, a.scaling_rounds,
                            a.scaling_pair_max)
        if "rest" in a.only:
            section_rest(tmp, 0.1, a.rest_threads, a.isa,
                         os.path.abspath(a.baseline_worker) if a.baseline_worker else None)
    finally:
        if a.keep:
            print("work folder:", tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

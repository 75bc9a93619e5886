#!/usr/bin/env python3
"""Writes the LAMMPS data and input files for the paper's relaxation of a packing, with the
paper's parameters mapped onto LAMMPS's gran/hertz/history law.

Mapping (reduced units d = 1, m = 1, g = 1; R_eff = R_i R_j / (R_i + R_j) = 1/4 for d = 1):
  LAMMPS normal force:   F_n = sqrt(R_eff xi) (Kn xi - m_eff gamma_n^L v_n)
  paper / demd:          F_n = k_n xi^{3/2} - gamma_n xi^{1/2} v_n
  => Kn = k_n / sqrt(R_eff) = 2 k_n = 2e5, gamma_n^L = gamma_n / (sqrt(R_eff) m_eff)
     = 50 / (0.5 * 0.5) = 200. m_eff = m_i m_j / (m_i + m_j) = 1/2 for every pair, since the
     fixed spheres are not frozen with `fix freeze` (which would make m_eff = 1 for pairs with a
     fixed sphere) but merely left out of the integration; demd's normal damping has no m_eff.
  LAMMPS tangential:     F_t = -sqrt(R_eff xi) (Kt xi_t + m_eff gamma_t^L v_t)
  paper / demd:          F_t = -k_t xi^{1/2} xi_t - D,  k_t = 0.4 k_n
  => Kt = k_t / sqrt(R_eff) = 8e4; with demd's "hertzian" damping D = gamma_t m_eff xi^{1/2} v_t
     the two agree for gamma_t^L = gamma_t / sqrt(R_eff) = 2 gamma_t (demd gamma_t = 50 <->
     LAMMPS 100: 25 xi^{1/2} v_t for mobile pairs; demd takes m_eff = m for pairs with a fixed
     sphere, LAMMPS 1/2: the only difference, at the shell's surface).
  Both integrate with velocity Verlet (nve/sphere), lever arm R for the torque, Coulomb cap
  mu F_n with the spring rescaled, springs projected on the tangent plane each step, F_n
  clamped at 0 (`limit_damping`). Mass: LAMMPS's `density` is per volume, so density = 6/pi
  gives m = 1 for d = 1.
"""
import argparse
import math


def read_packing(path):
    pts = []
    with open(path) as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if line:
                v = [float(t) for t in line.replace(",", " ").split()]
                pts.append(v[:3])
    return pts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("packing")
    ap.add_argument("--out", required=True, help="folder for data.relax and in.relax")
    ap.add_argument("--radius", type=float, default=15.2, help="cylinder radius (d)")
    ap.add_argument("--shell", type=float, default=4.0, help="fixed shell thickness (d)")
    ap.add_argument("--kn", type=float, default=1e5)
    ap.add_argument("--kt-over-kn", type=float, default=0.4)
    ap.add_argument("--mu", type=float, default=0.4)
    ap.add_argument("--gamma-n", type=float, default=50)
    ap.add_argument("--gamma-t", type=float, default=0,
                    help="demd 'hertzian' gamma_t (0: no tangential damping)")
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--skin", type=float, default=0.1)
    ap.add_argument("--warmup", type=int, default=0)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--halt", type=float, default=0,
                    help="stop when (KE + Erot) per mobile sphere < this (checked every 100)")
    ap.add_argument("--dump", default="", help="write final positions here")
    ap.add_argument("--dump-forces", default="", metavar="FILE",
                    help="write each sphere's id, type, position, velocity, angular velocity, "
                         "force and torque after the run here (sorted by id, 17 digits)")
    ap.add_argument("--gravity-on-fixed", action="store_true",
                    help="gravity on the fixed spheres too (it only adds to their force, as "
                         "demd's does: for comparing forces; they are not integrated either way)")
    ap.add_argument("--write-restart", default="", metavar="FILE",
                    help="write a restart file here after the run (the state, springs included)")
    ap.add_argument("--read-restart", default="", metavar="FILE",
                    help="start from this restart file (written by --write-restart with the same "
                         "law) instead of the packing at rest")
    a = ap.parse_args()

    pts = read_packing(a.packing)
    r_eff = 0.25
    kn = a.kn / math.sqrt(r_eff)
    kt = a.kt_over_kn * a.kn / math.sqrt(r_eff)
    gn = a.gamma_n / (math.sqrt(r_eff) * 0.5)
    gt = a.gamma_t / math.sqrt(r_eff)
    zmax = max(p[2] for p in pts)
    lo = [-a.radius - 2, -a.radius - 2, -2.0]
    hi = [a.radius + 2, a.radius + 2, zmax + 40.0]  # room for spheres thrown off the top
    with open(f"{a.out}/data.relax", "w") as f:
        f.write("paper relaxation of %s\n\n%d atoms\n2 atom types\n\n" % (a.packing, len(pts)))
        for k, name in enumerate("xyz"):
            f.write("%.6f %.6f %slo %shi\n" % (lo[k], hi[k], name, name))
        f.write("\nAtoms # sphere\n\n")
        for i, (x, y, z) in enumerate(pts):
            fixed = math.hypot(x, y) > a.radius - a.shell or z < a.shell
            f.write("%d %d 1.0 %.17g %.17g %.17g %.17g\n" % (
                i + 1, 2 if fixed else 1, 6 / math.pi, x, y, z))
    halt = ""
    if a.halt > 0:
        halt = (
            "compute ke mobile ke\n"
            "compute rot mobile erotate/sphere\n"
            "variable nmob equal count(mobile)\n"
            "variable eper equal (c_ke+c_rot)/v_nmob\n"
            "fix stop mobile halt 100 v_eper < %g error continue\n"
            "thermo_style custom step v_eper\n" % a.halt)
    dump = ""
    if a.dump:
        dump = ("write_dump all custom %s id x y z modify sort id format float %%.17g\n" % a.dump)
    if a.dump_forces:
        dump += ("write_dump all custom %s id type x y z vx vy vz omegax omegay omegaz fx fy fz "
                 "tqx tqy tqz modify sort id format float %%.17g\n" % a.dump_forces)
    weighed = "all" if a.gravity_on_fixed else "mobile"
    warm = "run %d\n" % a.warmup if a.warmup > 0 else ""
    save = "write_restart %s\n" % a.write_restart if a.write_restart else ""
    # The cylinder split across ranks in x and y, never along z (the packing fills the bottom
    # only). From a restart file come back the box, the atoms with their velocities and spins,
    # the groups, the pair style with its coefficients and springs (its history fix's per-atom
    # data), the step and the time step; the fixes, computes and neighbour settings follow below.
    if a.read_restart:
        start = "processors * * 1\nread_restart %s\ncomm_modify vel yes\n" % a.read_restart
    else:
        start = ("units lj\natom_style sphere\nboundary f f f\nprocessors * * 1\n"
                 "comm_modify vel yes\nread_data data.relax\ngroup mobile type 1\n"
                 "group fixed type 2\nvelocity all set 0 0 0\n"
                 "pair_style gran/hertz/history %.17g %.17g %.17g %.17g %s %d limit_damping\n"
                 "pair_coeff * *\n" % (kn, kt, gn, gt, a.mu, 1 if gt > 0 else 0))
    with open(f"{a.out}/in.relax", "w") as f:
        f.write(f"""# generated by bench/lammps_case.py
{start}neighbor {a.skin} bin
neigh_modify delay 0 every 1 check yes exclude type 2 2
fix integrate mobile nve/sphere
fix gravity {weighed} gravity 1.0 vector 0 0 -1
timestep {a.dt}
thermo 1000
{halt}# A sphere thrown over the fixed shell's rim falls off the packing (no walls): drop it.
# (After thermo_style, which resets thermo_modify.)
thermo_modify lost ignore
{warm}run {a.steps}
{dump}{save}""")


if __name__ == "__main__":
    main()

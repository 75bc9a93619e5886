#!/usr/bin/python3
"""Draws the paper's Figures 2, 3 and 4 from a dem-worker result.h5 (Debian's python3-h5py and
python3-matplotlib):

  fig2-mean-height.png   normalised mean height of the mobile sphere centres vs time
  fig3-neighbours.png    n_t(r), r in 0..3 d, input vs relaxed packing
  fig4-rdf.png           g(r), input vs relaxed packing
  tilt-K.png             for each tilt stage K: kinetic energy per mobile sphere and sliding
                         fraction against the tilt angle, the avalanche angle and precursors

usage: plot_figures.py RESULT_H5 [OUT_DIR]
"""
import json
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    path = sys.argv[1]
    out = sys.argv[2] if len(sys.argv) > 2 else os.path.dirname(os.path.abspath(path))
    os.makedirs(out, exist_ok=True)
    with h5py.File(path, "r") as f:
        t = f["/series/time"][:]
        h = f["/series/mean_height_normalised"][:]
        nr = f["/analysis/neighbours/r"][:]
        n0 = f["/analysis/neighbours/initial"][:]
        n1 = f["/analysis/neighbours/final"][:]
        gr = f["/analysis/rdf/r"][:]
        g0 = f["/analysis/rdf/initial"][:]
        g1 = f["/analysis/rdf/final"][:]
        summary = json.loads(f.attrs["summary"])
        protocol = json.loads(f.attrs["spec"]).get("protocol", [])
        stages = {}
        for k in sorted(f["/stages"].keys(), key=int) if "/stages" in f else []:
            g = f["/stages/" + k]
            stages[int(k)] = {"kind": g.attrs["kind"],
                              "series": {name: g["series/" + name][:] for name in g["series"]}}

    plt.figure(figsize=(5, 3.6))
    plt.plot(t, h, "r-")
    plt.axhline(1.0, color="0.6", lw=0.8)
    plt.xlabel("time (sqrt(d/g))")
    plt.ylabel("mean height / initial")
    plt.title("Fig. 2: mean height of the grain centres")
    plt.tight_layout()
    plt.savefig(os.path.join(out, "fig2-mean-height.png"), dpi=130)

    plt.figure(figsize=(5, 3.6))
    plt.plot(nr, n0, "g:", label="input (tomography)")
    plt.plot(nr, n1, "r-", label="relaxed (DEM)")
    plt.xlim(0, 3)
    plt.xlabel("r / d")
    plt.ylabel("n_t(r)")
    plt.title("Fig. 3: sphere centres within r")
    plt.legend(loc="upper left")
    ax = plt.gca().inset_axes([0.58, 0.1, 0.38, 0.38])
    sel = (nr > 0.9) & (nr < 1.1)
    ax.plot(nr[sel], n0[sel], "g:")
    ax.plot(nr[sel], n1[sel], "r-")
    ax.set_title("near r = d", fontsize=7)
    ax.tick_params(labelsize=6)
    plt.tight_layout()
    plt.savefig(os.path.join(out, "fig3-neighbours.png"), dpi=130)

    plt.figure(figsize=(5, 3.6))
    plt.plot(gr, g0, "g:", label="input (tomography)")
    plt.plot(gr, g1, "r-", label="relaxed (DEM)")
    for x in (1.0, 3 ** 0.5, 2.0):
        plt.axvline(x, color="0.7", lw=0.6)
    plt.xlim(0.8, gr[-1])
    # The contact peak at r = d is far higher than the rest: clip it so the peaks at sqrt 3 and 2
    # stay visible, and print its height.
    plt.ylim(0, 4)
    plt.text(1.03, 3.6, "peak at d: g = %.0f (input %.0f)" % (g1.max(), g0.max()), fontsize=8)
    plt.xlabel("r / d")
    plt.ylabel("g(r)")
    plt.title("Fig. 4: radial distribution function")
    plt.legend()
    plt.tight_layout()
    plt.savefig(os.path.join(out, "fig4-rdf.png"), dpi=130)

    for k, stage in stages.items():
        if stage["kind"] == "tilt":
            plot_tilt(k, stage["series"], summary["stages"][k], protocol[k], out)

    a = summary.get("analysis", {})
    print("steps %d, stop %s, mean height %+.3f %% (peak %+.3f %%), mean displacement %.3f d"
          % (summary["steps"], summary["stop_reason"],
             100 * (summary["final_mean_height_normalised"] - 1),
             100 * (summary["max_mean_height_normalised"] - 1), summary["mean_displacement"]))
    if a:
        print("contact number: mobile %.3f, interior %.3f; n_t jump at d (eps 0.01): input %.2f, "
              "relaxed %.2f; g peaks at %s" % (
                  summary["contact_number_mobile"], a["contact_number_interior"],
                  a["neighbour_jump_initial"], a["neighbour_jump_final"],
                  ", ".join("%.3f" % p for p in a["g_peaks"])))
    print("figures in", out)


def plot_tilt(k, series, record, settings, out):
    """Kinetic energy (log) and sliding fraction against the angle of a tilt stage."""
    angle, energy, sliding = series["angle"], series["kinetic_energy"], series["sliding_fraction"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 5.2), sharex=True)
    top.semilogy(angle, energy, "r-", lw=0.8, label="kinetic energy per mobile sphere")
    avalanche = record.get("avalanche_angle")
    if avalanche is not None:
        for ax in (top, bottom):
            ax.axvline(avalanche, color="k", lw=0.8, ls="--")
        top.text(avalanche, top.get_ylim()[1], "avalanche %.2f deg " % avalanche, va="top",
                 ha="right", fontsize=8)
    threshold = settings.get("avalanche", {}).get("kinetic_energy_per_sphere")
    if threshold:
        top.axhline(threshold, color="0.5", lw=0.6, ls=":", label="avalanche threshold")
    precursors = record.get("precursors", [])
    if precursors:
        top.plot([p["angle"] for p in precursors], [p["kinetic_energy"] for p in precursors],
                 "bv", ms=5, label="precursors (%d)" % len(precursors))
    top.set_ylabel("E_k / N (m g d)")
    top.legend(loc="lower right", fontsize=7)
    top.set_title("Tilt (stage %d, %s): toward the avalanche" % (k, record.get("name", "")))
    bottom.plot(angle, sliding, "g-", lw=0.8)
    bottom.set_ylabel("sliding fraction")
    bottom.set_xlabel("tilt angle (degrees)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "tilt-%d.png" % k), dpi=130)
    plt.close(fig)
    print("tilt stage %d: avalanche at %s degrees, %d precursors, sliding fraction before %s"
          % (k, "%.2f" % avalanche if avalanche is not None else "none", len(precursors),
             record.get("sliding_fraction_before")))


if __name__ == "__main__":
    main()

#!/usr/bin/python3
"""Draws the paper's Figures 2, 3 and 4 from a dem-worker result.h5 (Debian's python3-h5py and
python3-matplotlib):

  fig2-mean-height.png   normalised mean height of the mobile sphere centres vs time
  fig3-neighbours.png    n_t(r), r in 0..3 d, input vs relaxed packing
  fig4-rdf.png           g(r), input vs relaxed packing
  tilt-K.png             for each tilt stage K: kinetic energy per mobile sphere and sliding
                         fraction against the tilt angle, the avalanche angle and precursors
  compress-K.png         for each compress stage K: stress against strain (loading, hold,
                         unloading) with the tangent modulus, and the packing fraction
  tap-K.png              for each tap stage K: packing fraction and contact number of the
                         interior against the tap number (0: before the first)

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
        elif stage["kind"] == "compress":
            plot_compress(k, stage["series"], summary["stages"][k], protocol[k], out)
        elif stage["kind"] == "tap":
            plot_tap(k, summary["stages"][k], protocol[k], out)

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


def plot_compress(k, series, record, settings, out):
    """Stress against strain of a compress stage, and its packing fraction."""
    strain, stress = series["strain"], series["stress"]
    # The loading branch ends at the largest strain; what follows is the unloading.
    top_at = int(strain.argmax())
    fig, (upper, lower) = plt.subplots(2, 1, figsize=(6, 5.6), sharex=True)
    upper.plot(100 * strain[:top_at + 1], stress[:top_at + 1], "r-", lw=1, label="loading, hold")
    if top_at + 1 < len(strain):
        upper.plot(100 * strain[top_at:], stress[top_at:], "b-", lw=1, label="unloading")
    target = settings.get("target_stress")
    if target:
        upper.axhline(target, color="0.5", lw=0.6, ls=":", label="target %g" % target)
    modulus = record.get("tangent_modulus")
    loaded = record.get("strain_at_target")
    if modulus and loaded is not None:
        # The tangent at the end of the loading branch, over its last fifth of stress.
        e_end = loaded
        s_end = stress[:top_at + 1][abs(strain[:top_at + 1] - e_end).argmin()]
        de = 0.2 * s_end / modulus
        upper.plot([100 * (e_end - de), 100 * e_end], [s_end - modulus * de, s_end], "k--",
                   lw=0.8, label="tangent modulus %.3g m g/d$^2$" % modulus)
    residual = record.get("residual_strain")
    if residual is not None:
        upper.plot([100 * residual], [0], "bo", ms=5,
                   label="residual strain %.3f %%" % (100 * residual))
    upper.set_ylabel("stress (m g / d$^2$)")
    upper.legend(loc="upper left", fontsize=7)
    upper.set_title("Compression (stage %d '%s', %s)" % (k, record.get("name", ""),
                                                        settings.get("mode", "piston")))
    lower.plot(100 * strain, series["packing_fraction"], "g-", lw=0.8)
    lower.set_ylabel("packing fraction under the piston")
    lower.set_xlabel("strain (%)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "compress-%d.png" % k), dpi=130)
    plt.close(fig)
    print("compress stage %d: loaded to %.4g at strain %.4f %%, tangent modulus %s, residual "
          "strain %s" % (k, record.get("loaded_stress") or float("nan"),
                         100 * (record.get("loaded_strain") or float("nan")),
                         "%.4g" % modulus if modulus else "none",
                         "%.4f %%" % (100 * residual) if residual is not None else "none"))


def plot_tap(k, record, settings, out):
    """Packing fraction and contact number of the interior against the tap number."""
    taps = [record["before_taps"]] + record["taps"]
    n = list(range(len(taps)))
    fig, (upper, lower) = plt.subplots(2, 1, figsize=(5.6, 5), sharex=True)
    upper.plot(n, [t["packing_fraction"] for t in taps], "ro-", ms=4)
    upper.set_ylabel("packing fraction (interior)")
    upper.set_title("Taps (stage %d, %s): gamma %g, f %g sqrt(g/d)" % (
        k, record.get("name", ""), settings.get("gamma", 0), settings.get("frequency", 0)))
    lower.plot(n, [t["contact_number"] for t in taps], "bs-", ms=4)
    lower.set_ylabel("contact number (interior)")
    lower.set_xlabel("tap number (0: before the first)")
    lower.set_xticks(n)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "tap-%d.png" % k), dpi=130)
    plt.close(fig)
    print("tap stage %d: packing fraction %.4f before, %s after each tap" % (
        k, taps[0]["packing_fraction"], ", ".join("%.4f" % t["packing_fraction"]
                                                   for t in taps[1:])))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Writes the sphere centres at the end of one stage of a result file as a packing file (x y z, in
the result's input length unit), for a job that starts from that state.

    /usr/bin/python3 examples/paper-36k/stage_positions.py RESULT.h5 STAGE OUT.txt
"""
import sys

import h5py
import numpy as np


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    path, stage, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    with h5py.File(path, "r") as f:
        x = f["/stages/%d/final/position" % stage][:]
        unit = float(f.attrs["length_unit"])
        kind = f["/stages/%d" % stage].attrs["kind"]
    header = "x y z: the centres at the end of stage %d (%s) of %s" % (stage, kind, path)
    np.savetxt(out, x / unit, fmt="%.9f", header=header)
    print("%s: %d spheres, stage %d (%s)" % (out, len(x), stage, kind))


if __name__ == "__main__":
    main()

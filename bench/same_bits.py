#!/usr/bin/env python3
"""Compares two result.h5 files dataset by dataset, bit for bit (numpy.array_equal on every
dataset but the wall-clock times, series/wall_seconds, which differ by nature). Exit 0 when every dataset is
identical, 1 otherwise. The check behind "same bits" in commit messages:

    /usr/bin/python3 bench/same_bits.py out/a/result.h5 out/b/result.h5 [--common]

--common: compare the datasets both files have, and list the others without failing (a newer
build that adds datasets).
"""
import sys

import h5py
import numpy as np


def datasets(f):
    found = {}
    f.visititems(lambda name, obj: found.__setitem__(name, obj[()])
                 if isinstance(obj, h5py.Dataset) else None)
    found.pop("series/wall_seconds", None)
    return found


def main():
    args = [a for a in sys.argv[1:] if a != "--common"]
    common = "--common" in sys.argv[1:]
    if len(args) != 2:
        sys.exit(__doc__)
    with h5py.File(args[0], "r") as a, h5py.File(args[1], "r") as b:
        da, db = datasets(a), datasets(b)
        differ = []
        for name in sorted(set(da) ^ set(db)):
            if common:
                print(f"only in the {'first' if name in da else 'second'}: {name}")
            else:
                differ.append(name)
        for name in sorted(set(da) & set(db)):
            if not np.array_equal(da[name], db[name]):
                differ.append(name)
        print(f"{len(da)} datasets in the first file, {len(db)} in the second")
        for name in differ:
            print(f"differs: {name}")
        if differ:
            sys.exit(1)
        print("same bits: every dataset " + ("both have " if common else "") + "identical")


if __name__ == "__main__":
    main()

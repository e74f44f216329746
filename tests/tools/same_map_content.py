#!/usr/bin/python3
"""usage: same_map_content.py A.h5 B.h5

Exit 0 when every HDF5 dataset and attribute outside /provenance (root attributes included) is
identical in the two files, else 1 with the first differing names on stderr. String values
compare by value, whatever their HDF5 string type. Used by the mapmerge and maptrim tool tests.
"""
import sys

import h5py
import numpy as np


def norm(v):
    if isinstance(v, bytes):
        return v.decode()
    return v if isinstance(v, str) else np.asarray(v).tobytes()


def items(path):
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if name.startswith("provenance"):
                return
            for k, v in obj.attrs.items():
                out["@" + name + "/" + k] = norm(v)
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj[()].tobytes() if obj.dtype.kind not in "OSU"
                             else [norm(x) for x in obj[()]])
        for k, v in f.attrs.items():
            out["@/" + k] = norm(v)
        f.visititems(visit)
    return out


def main():
    if len(sys.argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    a, b = items(sys.argv[1]), items(sys.argv[2])
    diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    if diff:
        print("differ:", diff[:10], file=sys.stderr)
        return 1
    print(len(a), "objects equal")
    return 0


if __name__ == "__main__":
    sys.exit(main())

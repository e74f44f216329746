#!/usr/bin/env python3
"""Content digest of a route map and, optionally, of a matcher's per-query output.

Prints one `name sha256` line per map object that carries the map's meaning (descriptor arrays,
frame coordinates, grid index, segments, vocabulary, embedded networks, matcher parameters),
leaving out what differs between two builds of the same input (provenance: build time, host,
absolute paths).
With --results FILE.jsonl it adds one line for the per-query decisions (status, best frame,
reported frame, score rounded to 1e-9). Two builds are the same when their digests are equal.
"""
import argparse
import hashlib
import json
import sys

import h5py
import numpy as np

MEANINGFUL_GROUPS = ("channels", "grid", "vocabulary", "segments", "networks")
# Paths of the survey machine (differ between checkouts), not meaning.
SKIPPED = ("/segments/source",)
FRAME_FIELDS = ("id", "segment", "lat_deg", "lon_deg", "alt_m", "accuracy_m", "easting_m",
                "northing_m", "gnss_valid", "timestamp_s")


def digest_array(data):
    h = hashlib.sha256()
    a = np.asarray(data)
    if a.dtype.kind in "OSU":
        for v in a.ravel():
            h.update(v if isinstance(v, bytes) else str(v).encode())
            h.update(b"\0")
    else:
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def digest_attrs(obj):
    items = []
    for k in sorted(obj.attrs.keys()):
        # A channel's row digest (schema 1.6) is a function of its rows, which are digested
        # themselves: leaving it out keeps the digests of maps written before it comparable.
        if k == "rows_sha256":
            continue
        v = obj.attrs[k]
        if isinstance(v, bytes):
            v = v.decode()
        items.append((k, np.asarray(v).tolist() if not isinstance(v, str) else v))
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("map")
    ap.add_argument("--results", help="mapmatch --output JSON lines")
    a = ap.parse_args()
    lines = []
    with h5py.File(a.map, "r") as f:
        for field in FRAME_FIELDS:
            if f"frames/{field}" in f:
                lines.append((f"/frames/{field}", digest_array(f[f"frames/{field}"][()])))
        for group in MEANINGFUL_GROUPS:
            if group not in f:
                continue

            def visit(name, obj, group=group):
                if isinstance(obj, h5py.Dataset):
                    lines.append((f"/{group}/{name}", digest_array(obj[()])))
                lines.append((f"/{group}/{name}@attrs", digest_attrs(obj)))

            f[group].visititems(visit)
        if "matcher" in f:
            lines.append(("/matcher@attrs", digest_attrs(f["matcher"])))
    if a.results:
        h = hashlib.sha256()
        n = 0
        with open(a.results) as r:
            for line in r:
                q = json.loads(line)
                h.update(json.dumps([q["status"], q["best_frame"], q["frame_index"],
                                     round(q["score"], 9)]).encode())
                n += 1
        lines.append((f"results[{n}]", h.hexdigest()))
    for name, d in sorted(lines):
        if name.startswith(SKIPPED):
            continue
        print(name, d)
    return 0


if __name__ == "__main__":
    sys.exit(main())

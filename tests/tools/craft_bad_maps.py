#!/usr/bin/python3
"""Hand-crafted untrusted route maps for the reliability tests.

  craft_bad_maps.py GOOD.h5 OUTDIR

Copies GOOD.h5 (a complete, valid map with gist/color, ldb/color and bow/color channels, a
vocabulary and GNSS fixes) and edits one object per copy with h5py, so that each copy breaks
exactly one invariant the reader or the matcher relies on:

  grid_offset.h5        /grid/cell_offset: last offset far beyond /grid/frame_index
  grid_frame_index.h5   /grid/frame_index[0] = 1000000 (no such frame)
  bow_word.h5           /channels/bow/color/word[0] = 2**31 (beyond the vocabulary)
  bow_indptr.h5         /channels/bow/color/indptr: last entry beyond the word array
  segment_bounds.h5     /segments/frame_count[0] + 100 (segment beyond the frames)
  segment_negative.h5   /segments/first_frame[0] = -5
  dimension_attr.h5     /channels/gist/color attribute dimension != the data's columns
  dimension_params.h5   /channels/gist/color params ask the extractor for another dimension
  vocab_parent.h5       /vocabulary/node_parent[1] = 999999
  flipped_bit.h5        one bit flipped inside a chunk of /channels/ldb/color/data (raw bytes)
  zero_frames.h5        a map with no frames, no segments and empty channels (valid by schema)
  huge_frames.h5        /frames/count = 2**36 with every /frames dataset that long, chunked and
                        never written (fill values; lat/lon NaN, so the first blocks are valid
                        unpositioned frames): a 3 MB file that declares far more frames than any
                        process can hold

Prints one line per file written. Datasets are rewritten in place (same dtype and shape), so
chunking, filters and checksums of the other objects stay as the writer made them.
"""
import json
import os
import shutil
import sys

import h5py
import numpy as np


def copy(good, outdir, name):
    path = os.path.join(outdir, name)
    shutil.copyfile(good, path)
    return path


def rewrite(f, name, values):
    """Replaces dataset `name` by `values`, keeping its dtype, chunking and filters."""
    old = f[name]
    dtype, chunks = old.dtype, old.chunks
    kwargs = {}
    if chunks is not None:
        kwargs = dict(chunks=True if len(values) else None, fletcher32=old.fletcher32,
                      compression=old.compression, compression_opts=old.compression_opts,
                      shuffle=old.shuffle)
        if not len(values):
            kwargs = {}
    attrs = dict(old.attrs)
    del f[name]
    new = f.create_dataset(name, data=np.asarray(values, dtype=dtype), **kwargs)
    for k, v in attrs.items():
        new.attrs[k] = v


def main():
    good, outdir = sys.argv[1], sys.argv[2]
    os.makedirs(outdir, exist_ok=True)
    written = []

    # One element of one dataset changed: (file, dataset, index, new value or a function of
    # the old one).
    element_edits = [
        ("grid_offset.h5", "grid/cell_offset", -1, lambda v: v + 1000),
        ("grid_frame_index.h5", "grid/frame_index", 0, lambda v: 1000000),
        ("bow_word.h5", "channels/bow/color/word", 0, lambda v: 2 ** 31),
        ("bow_indptr.h5", "channels/bow/color/indptr", -1, lambda v: v + 50),
        ("segment_bounds.h5", "segments/frame_count", 0, lambda v: v + 100),
        ("segment_negative.h5", "segments/first_frame", 0, lambda v: -5),
        ("vocab_parent.h5", "vocabulary/node_parent", 1, lambda v: 999999),
    ]
    for name, dataset, index, change in element_edits:
        p = copy(good, outdir, name)
        with h5py.File(p, "r+") as f:
            values = f[dataset][...]
            values[index] = change(values[index])
            f[dataset][...] = values
        written.append(p)

    p = copy(good, outdir, "dimension_attr.h5")
    with h5py.File(p, "r+") as f:
        g = f["channels/gist/color"]
        g.attrs.modify("dimension", np.int64(int(g.attrs["dimension"]) + 7))
    written.append(p)

    p = copy(good, outdir, "dimension_params.h5")
    with h5py.File(p, "r+") as f:
        g = f["channels/gist/color"]
        raw = g.attrs["params"]
        params = json.loads(raw.decode() if isinstance(raw, bytes) else raw)
        # One more averaging cell per side: the extractor would make a longer row than stored.
        params["grid"] = int(params.get("grid", 4)) + 1
        del g.attrs["params"]
        g.attrs["params"] = np.bytes_(json.dumps(params, separators=(",", ":")))
    written.append(p)

    p = copy(good, outdir, "flipped_bit.h5")
    with h5py.File(p, "r") as f:
        d = f["channels/ldb/color/data"]
        info = d.id.get_chunk_info(0)
        offset, size = info.byte_offset, info.size
    with open(p, "r+b") as raw:
        raw.seek(offset + size // 2)
        b = raw.read(1)[0]
        raw.seek(offset + size // 2)
        raw.write(bytes([b ^ 0x10]))
    written.append(p)

    p = copy(good, outdir, "zero_frames.h5")
    with h5py.File(p, "r+") as f:
        for name in list(f["frames"].keys()):
            rewrite(f, "frames/" + name, [])
        f["frames"].attrs.modify("count", np.asarray(0, dtype=f["frames"].attrs["count"].dtype))
        for name in list(f["segments"].keys()):
            rewrite(f, "segments/" + name, [])
        f["segments"].attrs.modify("count",
                                   np.asarray(0, dtype=f["segments"].attrs["count"].dtype))
        for kind in f["channels"].keys():
            if not isinstance(f["channels"][kind], h5py.Group):
                continue
            for modality in f["channels"][kind].keys():
                g = f["channels"][kind][modality]
                g.attrs.modify("rows", np.asarray(0, dtype=g.attrs["rows"].dtype))
                # The good map's row digest no longer describes the emptied rows; without one
                # the channel is as valid as one written before schema 1.6.
                if "rows_sha256" in g.attrs:
                    del g.attrs["rows_sha256"]
                if "data" in g:
                    d = g["data"]
                    attrs = dict(d.attrs)
                    dtype, cols = d.dtype, d.shape[1]
                    del g["data"]
                    nd = g.create_dataset("data", shape=(0, cols), dtype=dtype)
                    for k, v in attrs.items():
                        nd.attrs[k] = v
                else:
                    rewrite(f, g.name + "/indptr", [0])
                    rewrite(f, g.name + "/word", [])
                    rewrite(f, g.name + "/weight", [])
        if "grid" in f:
            rewrite(f, "grid/cell_x", [])
            rewrite(f, "grid/cell_y", [])
            rewrite(f, "grid/cell_offset", [0])
            rewrite(f, "grid/frame_index", [])
        f.attrs.modify("utm_zone", np.asarray(0, dtype=f.attrs["utm_zone"].dtype))
        if "calibration" in f:  # its pseudo-queries are frames: none are left
            del f["calibration"]
    written.append(p)

    p = copy(good, outdir, "huge_frames.h5")
    with h5py.File(p, "r+") as f:
        n = 2 ** 36
        g = f["frames"]
        for name in list(g.keys()):
            d = g[name]
            dtype, rest = d.dtype, d.shape[1:]
            del g[name]
            g.create_dataset(name, shape=(n,) + rest, dtype=dtype, chunks=(1024,) + rest,
                             fillvalue=np.nan if dtype.kind == "f" else None)
        g.attrs.modify("count", np.asarray(n, dtype=g.attrs["count"].dtype))
        f["segments/frame_count"][0] = n
    written.append(p)

    for p in written:
        print(p)


if __name__ == "__main__":
    main()

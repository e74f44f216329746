#!/usr/bin/python3
"""Writes a PNG of the given size, bit depth and channel count (tests only; no image library).

  write_test_png.py OUT.png WIDTH HEIGHT BITS CHANNELS [SEED]

BITS is 8 or 16; CHANNELS is 1 (grey), 3 (RGB) or 4 (RGBA). Pixels are seeded random values.
"""
import random
import struct
import sys
import zlib


def chunk(kind, data):
    body = kind + data
    return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)


def main():
    out, w, h, bits, ch = sys.argv[1], *map(int, sys.argv[2:6])
    rng = random.Random(int(sys.argv[6]) if len(sys.argv) > 6 else 1)
    color_type = {1: 0, 3: 2, 4: 6}[ch]
    bpp = ch * bits // 8
    raw = bytearray()
    for _ in range(h):
        raw.append(0)  # filter: none
        raw.extend(rng.getrandbits(8) for _ in range(w * bpp))
    png = b"\x89PNG\r\n\x1a\n"
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bits, color_type, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(bytes(raw)))
    png += chunk(b"IEND", b"")
    with open(out, "wb") as f:
        f.write(png)


if __name__ == "__main__":
    main()

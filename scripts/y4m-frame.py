#!/usr/bin/env python3
"""Writes frame N of a YUV4MPEG2 file (4:2:0 or mono, full-range JFIF colours, as vservo
writes them) as an RGB PNG, with the standard library only (no ffmpeg, no Pillow).

    scripts/y4m-frame.py out/eptz.y4m 60 docs/eptz-overlay.png
"""
import struct
import sys
import zlib


def frames(path):
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"\n")
    fields = data[:end].split()
    if fields[0] != b"YUV4MPEG2":
        raise SystemExit(f"{path}: not a YUV4MPEG2 file")
    w = int(next(x for x in fields if x.startswith(b"W"))[1:])
    h = int(next(x for x in fields if x.startswith(b"H"))[1:])
    colour = next((x[1:] for x in fields if x.startswith(b"C")), b"420jpeg")
    chroma = 0 if colour == b"mono" else ((w + 1) // 2) * ((h + 1) // 2)
    if colour not in (b"mono", b"420jpeg", b"420", b"420mpeg2", b"420paldv"):
        raise SystemExit(f"{path}: colour space {colour.decode()} is not 4:2:0 or mono")
    at = end + 1
    while at < len(data):
        at = data.index(b"\n", at) + 1  # "FRAME" and its parameters
        y = data[at:at + w * h]
        u = data[at + w * h:at + w * h + chroma]
        v = data[at + w * h + chroma:at + w * h + 2 * chroma]
        at += w * h + 2 * chroma
        yield w, h, y, u, v


def rgb(w, h, y, u, v):
    cw = (w + 1) // 2
    out = bytearray()
    clip = lambda x: 0 if x < 0 else 255 if x > 255 else int(round(x))
    for row in range(h):
        out.append(0)  # PNG filter: none
        for col in range(w):
            luma = y[row * w + col]
            if u:
                cb = u[(row // 2) * cw + col // 2] - 128
                cr = v[(row // 2) * cw + col // 2] - 128
            else:
                cb = cr = 0
            out += bytes((clip(luma + 1.402 * cr), clip(luma - 0.344136 * cb - 0.714136 * cr),
                          clip(luma + 1.772 * cb)))
    return bytes(out)


def png(path, w, h, raw):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def main():
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    path, index, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    for i, (w, h, y, u, v) in enumerate(frames(path)):
        if i == index:
            png(out, w, h, rgb(w, h, y, u, v))
            print(f"{out}: frame {index} of {path}, {w}x{h}")
            return
    raise SystemExit(f"{path}: no frame {index}")


if __name__ == "__main__":
    main()

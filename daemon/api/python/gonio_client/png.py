"""PNG to a numpy array, for goniod's frames and maps (8- or 16-bit grey, grey with alpha, RGB,
RGBA; not interlaced): zlib and the five filters of the PNG specification, nothing else."""

from __future__ import annotations

import struct
import zlib
from typing import Any

_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}


def decode_png(data: bytes) -> Any:
    """height x width (x channels) of uint8 or uint16. Raises ValueError for what it does not read."""
    import numpy as np

    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, header = 8, [], None
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        chunk = data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", chunk)
        elif kind == b"IDAT":
            idat.append(chunk)
        elif kind == b"IEND":
            break
    if header is None:
        raise ValueError("a PNG without its header")
    width, height, depth, colour, _, _, interlace = header
    if colour not in _CHANNELS or depth not in (8, 16) or interlace:
        raise ValueError(f"a PNG of colour type {colour}, depth {depth}, interlace {interlace}: not read here")
    channels = _CHANNELS[colour]
    bpp = channels * depth // 8  # bytes per pixel
    stride = width * bpp
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as e:
        raise ValueError(f"a PNG whose image data does not inflate: {e}") from e
    if len(raw) != height * (stride + 1):
        raise ValueError("a PNG whose image data has the wrong length")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride + 1)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        f, line = rows[y, 0], rows[y, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 1:  # each byte adds the one bpp before it: a running sum per byte of a pixel
            cur = line.reshape(width, bpp).cumsum(axis=0).reshape(stride) & 0xFF
        elif f == 2:
            cur = (line + prev) & 0xFF
        elif f in (3, 4):  # each byte depends on the one bpp before it, decoded: in order, on ints
            out_row, up = bytearray(line.astype(np.uint8).tobytes()), prev.astype(np.uint8).tobytes()
            for x in range(stride):
                a = out_row[x - bpp] if x >= bpp else 0
                b = up[x]
                if f == 3:
                    p = (a + b) >> 1
                else:
                    c = up[x - bpp] if x >= bpp else 0
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                out_row[x] = (out_row[x] + p) & 0xFF
            cur = np.frombuffer(bytes(out_row), dtype=np.uint8).astype(np.int32)
        else:
            raise ValueError(f"a PNG row with filter {f}")
        out[y] = cur
        prev = cur
    if depth == 16:
        pixels = out.view(">u2").astype(np.uint16)
    else:
        pixels = out
    pixels = pixels.reshape(height, width, channels)
    return pixels[:, :, 0] if channels == 1 else pixels

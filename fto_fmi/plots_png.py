"""PNG files of the figures' pixels: an 8-bit RGB or RGBA image encoded here, with NumPy and zlib.

Pillow's PNG encoder picks a filter per row by trying all five (its adaptive filtering) and compresses in
slices while it holds the GIL; these plots are mostly flat background with thin lines, where the "up" filter
(each byte minus the byte above it) alone leaves the same long runs of zeros. Filtered in one NumPy pass and
compressed by one ``zlib.compress`` call (which releases the GIL), a 1320 × 704 figure takes ~40 % less CPU
than Pillow at the same zlib level and the file is as small or smaller; the pixels are the same (PNG is
lossless: tests/test_plots_png.py decodes the files with Pillow and compares).

The file: signature, IHDR (8 bits per channel, no interlace), pHYs (the dpi, as pixels per metre, so viewers
print it at the figure's size), one tEXt per key (as matplotlib writes ``Software``), one IDAT, IEND.
"""

from __future__ import annotations

import struct
import sys
import zlib
from collections.abc import Mapping

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG filter type 2: each byte minus the byte above it (the first row minus zeros).
FILTER_UP = 2
#: PNG colour types by channels: 3 = RGB (type 2), 4 = RGBA (type 6).
COLOUR_TYPE = {3: 2, 4: 6}


def opaque_rgb(rgba: np.ndarray) -> np.ndarray | None:
    """The RGB channels [h, w, 3] (a new contiguous array) of an RGBA canvas [h, w, 4] uint8 whose every
    pixel's alpha is 255, else None. Copying three of every four bytes as a strided array costs NumPy ~10 ms
    a 1320 × 704 figure; read as one 32-bit word a pixel (on a little-endian machine: R in the low byte),
    the check and the three byte planes take ~3 ms."""
    if rgba.dtype != np.uint8 or rgba.ndim != 3 or rgba.shape[2] != 4:
        raise ValueError(f"need [h, w, 4] uint8 RGBA pixels, got {rgba.dtype} {rgba.shape}")
    if sys.byteorder != "little" or not rgba.flags.c_contiguous:
        return None if rgba[..., 3].min() < 255 else np.ascontiguousarray(rgba[..., :3])
    words = rgba.view(np.uint32)[..., 0]  # [h, w]: A << 24 | B << 16 | G << 8 | R
    if words.size and words.min() < 0xFF000000:  # some pixel's alpha (the top byte) below 255
        return None
    rgb = np.empty(rgba.shape[:2] + (3,), dtype=np.uint8)
    for channel in range(3):
        rgb[..., channel] = words >> (8 * channel)  # to uint8: the low byte, the channel's
    return rgb


def _chunk(kind: bytes, data: bytes) -> bytes:
    """One PNG chunk: length, type, data, CRC-32 of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def filtered_rows(pixels: np.ndarray) -> bytes:
    """The image data before compression: each row [w · channels bytes] as its "up" filter type byte then
    the row minus the row above it (mod 256; the first row as it is)."""
    h = pixels.shape[0]
    flat = pixels.reshape(h, -1)
    out = np.empty((h, flat.shape[1] + 1), dtype=np.uint8)
    out[:, 0] = FILTER_UP
    out[0, 1:] = flat[0]
    np.subtract(flat[1:], flat[:-1], out=out[1:, 1:])  # uint8 arithmetic wraps: the filter's mod 256
    return out.tobytes()


def png_bytes(pixels: np.ndarray, dpi: float | None = None, text: Mapping[str, str] | None = None,
              level: int = 1) -> bytes:
    """The PNG file of ``pixels`` [h, w, 3] (RGB) or [h, w, 4] (RGBA) uint8, ``dpi`` (dots per inch) in its
    pHYs chunk, ``text`` as tEXt chunks (Latin-1 keys and values), the data compressed at zlib ``level``."""
    pixels = np.ascontiguousarray(pixels)
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] not in COLOUR_TYPE:
        raise ValueError(f"PNG: need [h, w, 3 or 4] uint8 pixels, got {pixels.dtype} {pixels.shape}")
    h, w, channels = pixels.shape
    if h < 1 or w < 1:
        raise ValueError(f"PNG: an image needs at least one pixel, got {w} x {h}")
    parts = [SIGNATURE, _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, COLOUR_TYPE[channels], 0, 0, 0))]
    if dpi is not None:
        per_metre = int(dpi / 0.0254 + 0.5)
        parts.append(_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)))
    for key, value in (text or {}).items():
        parts.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1")))
    parts.append(_chunk(b"IDAT", zlib.compress(filtered_rows(pixels), level)))
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)

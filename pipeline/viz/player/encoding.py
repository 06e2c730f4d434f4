"""The player's compact number format: float32 little-endian arrays, byte-shuffled, gzipped, base64.

A page of 12 clips of 2000 frames of 26 points is 12 * 2000 * 26 * 3 * 4 bytes = 7.5 MB of float32, 10 MB in plain
base64: too close to the 10 MB budget of issue #18. Stored point by point and axis by axis (each series is one
smooth signal over time) and byte-shuffled (the four byte planes of the floats one after another: the exponent
and high mantissa planes are nearly constant), gzip takes that to about half. The page undoes it with the
browser's own ``DecompressionStream("gzip")``; the values it gets back are the float32 numbers written here,
bit for bit.

``encode_f32(a)`` returns ``{"enc": "f32s-gz", "n": a.size, "data": base64}``; :func:`decode_f32` is the inverse
(what the page does, for tests and tools).
"""

from __future__ import annotations

import base64
import gzip

import numpy as np

__all__ = ["decode_f32", "encode_f32"]

ENCODING = "f32s-gz"


def encode_f32(values: np.ndarray) -> dict:
    """Encode ``values`` (any shape; flattened in C order) as float32 little-endian, byte-shuffled, gzipped
    (deterministic: no file name, no time stamp), base64."""
    a = np.ascontiguousarray(np.asarray(values, dtype="<f4").ravel())
    planes = a.view(np.uint8).reshape(-1, 4).T.copy()  # byte b of every float, then byte b + 1 ...
    packed = gzip.compress(planes.tobytes(), compresslevel=9, mtime=0)
    return {"enc": ENCODING, "n": int(a.size), "data": base64.b64encode(packed).decode("ascii")}


def decode_f32(blob: dict) -> np.ndarray:
    """The float32 array an :func:`encode_f32` blob holds (flat)."""
    if blob.get("enc") != ENCODING:
        raise ValueError(f"unknown encoding {blob.get('enc')!r} (expected {ENCODING!r})")
    raw = gzip.decompress(base64.b64decode(blob["data"]))
    n = int(blob["n"])
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(4, n)
    return planes.T.copy().view("<f4").ravel()

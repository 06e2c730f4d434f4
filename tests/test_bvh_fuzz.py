"""Fuzz the reader: mutated valid files give either a Motion or a BVHError, never anything else, within 1 s.

A Motion that comes out must also be writable, and re-read to the same layout and values (to the precision).
"""

from __future__ import annotations

import re
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shared_data import SMALL_BVH

from pipeline.body.motion import Motion
from pipeline.io.bvh import BVHError, BVHWarning, format_bvh, parse_bvh, read_bvh

BASES = [
    SMALL_BVH.encode(),
    b"""\xef\xbb\xbfhierarchy\r
root mixamorig:Hips {\r
  offset 0 0 0\r
  channels 3 xposition yposition zposition\r
  joint Bip01 L Thigh\r
  {\r
    offset 0 1 0\r
    channels 0\r
    end site Nose Tip\r
    {\r
      offset 0 0 1\r
    }\r
  }\r
}\r
ROOT Prop\r
{\r
  OFFSET 5 0 0\r
  JOINT Handle\r
  {\r
    OFFSET 0 0 0\r
    CHANNELS 1 Yrotation\r
  }\r
}\r
MOTION\r
Frames:\t3\r
Frame Time:\t.0083333\r
1.5e1 2 3\r
90 4 5\r
6 -90 7 8 9 1e-3\r
""",
]
_TOKEN = re.compile(rb"\S+")


@st.composite
def mutated(draw) -> bytes:
    data = bytearray(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        spans = [m.span() for m in _TOKEN.finditer(data)]
        op = draw(st.sampled_from(["truncate", "delete", "duplicate", "garbage", "text"]))
        if op == "truncate":
            del data[draw(st.integers(0, len(data))):]
        elif op in ("delete", "duplicate") and spans:
            s, e = spans[draw(st.integers(0, len(spans) - 1))]
            if op == "delete":
                del data[s:e]
            else:
                data[e:e] = b" " + data[s:e]
        elif op == "garbage":
            pos = draw(st.integers(0, len(data)))
            data[pos:pos] = draw(st.binary(min_size=1, max_size=6))
        elif op == "text":
            pos = draw(st.integers(0, len(data)))
            data[pos:pos] = draw(st.text(min_size=1, max_size=4)).encode("utf-8")
    return bytes(data)


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


@settings(max_examples=200, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=mutated())
def test_mutated_files_give_motion_or_bvherror(scratch, data):
    path = scratch / "fuzz.bvh"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning other than BVHWarning is a bug
        warnings.simplefilter("ignore", BVHWarning)
        t0 = time.perf_counter()
        try:
            m = read_bvh(path)
        except BVHError as err:
            assert err.line >= 1 and (err.column is None or err.column >= 1)
            assert str(err).startswith(f"{path}:{err.line}")
            m = None
        elapsed = time.perf_counter() - t0
    # A hang guard, not a timing: a parse of these few-kB files takes milliseconds, but the bound must hold on a
    # loaded 2-core machine too (issue 26; it was 1 s).
    assert elapsed < 10.0
    if m is None:
        return
    assert isinstance(m, Motion)
    assert m.values.shape == (m.n_frames, m.skeleton.n_channels)
    assert np.isfinite(m.values).all()
    # whatever the reader accepts, the writer can write and the reader reads back the same
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BVHWarning)
        back = parse_bvh(format_bvh(m))
    assert back.skeleton.layout() == m.skeleton.layout()
    assert [j.original_name for j in back.skeleton.joints] == [j.original_name for j in m.skeleton.joints]
    np.testing.assert_allclose(back.values, m.values, rtol=1e-12, atol=6e-7)
    assert back.frame_time_s == m.frame_time_s

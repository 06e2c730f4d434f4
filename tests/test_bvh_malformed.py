"""Malformed BVH files: each raises BVHError at the exact line and column of the problem.

Every case is a small edit of the valid file BASE (line numbers shown in its comment). The expected locations
were worked out by hand from the edited text.
"""

from __future__ import annotations

import pytest

from pipeline.io.bvh import BVHError, parse_bvh, read_bvh

BASE_LINES = [
    "HIERARCHY",  # 1
    "ROOT Hips",  # 2
    "{",  # 3
    "\tOFFSET 0 0 0",  # 4
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",  # 5
    "\tJOINT Leg",  # 6
    "\t{",  # 7
    "\t\tOFFSET 1 -2 0.5",  # 8
    "\t\tCHANNELS 3 Zrotation Yrotation Xrotation",  # 9
    "\t\tEnd Site",  # 10
    "\t\t{",  # 11
    "\t\t\tOFFSET 0 -3 0",  # 12
    "\t\t}",  # 13
    "\t}",  # 14
    "}",  # 15
    "MOTION",  # 16
    "Frames: 2",  # 17
    "Frame Time: 0.0333333",  # 18
    "1 2 3 10 20 30 -1 -2 -3",  # 19
    "4 5 6 40 50 60 -4 -5 -6",  # 20
]
BASE = "\n".join(BASE_LINES) + "\n"


def edit(replace: dict[int, str] | None = None, delete: tuple[int, ...] = (), insert: dict[int, str] | None = None,
         keep: int | None = None) -> str:
    """BASE with 1-based line ``n`` replaced, deleted, or a line inserted *after* line ``n``; ``keep`` truncates."""
    out = []
    for n, line in enumerate(BASE_LINES, start=1):
        if keep is not None and n > keep:
            break
        if n in delete:
            continue
        out.append((replace or {}).get(n, line))
        if insert and n in insert:
            out.append(insert[n])
    return "\n".join(out) + "\n"


# (id, text, line, column, message regex)
CASES = [
    ("empty", "", 1, 1, r"expected 'HIERARCHY', got end of file"),
    ("whitespace-only", " \r\n\t\n", 1, 1, r"expected 'HIERARCHY', got end of file"),
    ("not-bvh", "garbage\x00\x01 more\n", 1, 1, r"expected 'HIERARCHY', got 'garbage\\x00\\x01'"),
    ("hierarchy-only", "HIERARCHY\n", 1, 10, r"expected ROOT or MOTION, got end of file"),
    ("truncated-in-joint", edit(keep=8), 8, 18,
     r"expected OFFSET, CHANNELS, JOINT, End Site or '}' in joint 'Leg' \(opened at line 6\), got end of file"),
    ("truncated-in-offset", edit(keep=8).replace(" 0.5", ""), 8, 14, r"expected 3 numbers after OFFSET, got end"),
    ("missing-brace", edit(delete=(15,)), 15, 1, r"in joint 'Hips' \(opened at line 2\), got 'MOTION'"),
    ("extra-brace", edit(insert={15: "}"}), 16, 1, r"expected ROOT or MOTION, got '}'"),
    ("missing-open-brace", edit(delete=(3,)), 3, 2, r"expected '\{' after ROOT Hips, got 'OFFSET'"),
    ("offset-two-numbers", edit({8: "\t\tOFFSET 1 -2"}), 9, 3, r"expected 3 numbers after OFFSET, got 'CHANNELS'"),
    ("offset-bad-number", edit({8: "\t\tOFFSET 1 -2 0,5"}), 8, 15, r"expected 3 numbers after OFFSET, got '0,5'"),
    ("offset-nan", edit({8: "\t\tOFFSET nan -2 0.5"}), 8, 10, r"expected 3 numbers after OFFSET, got 'nan'"),
    ("offset-overflow", edit({8: "\t\tOFFSET 1 1e999 0.5"}), 8, 12, r"expected a finite number, got '1e999'"),
    ("missing-offset", edit(delete=(8,)), 13, 2, r"expected OFFSET in joint 'Leg' before '}'"),
    ("duplicate-offset", edit(insert={8: "\t\tOFFSET 1 1 1"}), 9, 3, r"joint 'Leg' has a second OFFSET"),
    ("unknown-channel", edit({9: "\t\tCHANNELS 3 Zrotation Yrot Xrotation"}), 9, 24, r"unknown channel 'Yrot'"),
    ("channels-count-too-large", edit({9: "\t\tCHANNELS 4 Zrotation Yrotation Xrotation"}), 10, 3,
     r"expected 4 channel names after CHANNELS, got 'End'"),
    ("channels-count-not-int", edit({9: "\t\tCHANNELS three Zrotation"}), 9, 12,
     r"expected a channel count after CHANNELS, got 'three'"),
    ("duplicate-channel", edit({9: "\t\tCHANNELS 3 Zrotation Xrotation Zrotation"}), 9, 34,
     r"channel Zrotation listed twice"),
    ("channels-after-child", edit(delete=(5,), insert={14: "\tCHANNELS 1 Xrotation"}), 14, 2,
     r"CHANNELS of joint 'Hips' must come before its child joints"),
    ("second-channels", edit(insert={9: "\t\tCHANNELS 1 Xrotation"}), 10, 3, r"joint 'Leg' has a second CHANNELS"),
    ("channels-count-seven", edit({9: "\t\tCHANNELS 7 Zrotation Yrotation Xrotation"}), 9, 12,
     r"a joint has at most 6 channels"),
    ("channels-count-huge", edit({9: "\t\tCHANNELS " + "9" * 5000}), 9, 12, r"at most 6 channels"),
    ("control-char-in-name", edit({6: "\tJOINT Le\rg"}), 6, 10, r"a joint name contains the control character U\+000D"),
    ("control-char-in-end-site-name", edit({10: "\t\tEnd Site Tip\x00"}), 10, 15, r"control character U\+0000"),
    ("frames-huge", edit({17: "Frames: " + "9" * 5000}), 17, 9, r"frame count 9+\.\.\. is too large"),
    ("double-brace-after-name", edit({2: "ROOT Hips { {"}), 2, 11, r"unexpected '\{' in a joint name 'Hips \{'"),
    ("brace-inside-name", edit({6: "\tJOINT Leg } x"}), 6, 12, r"unexpected '}' in a joint name"),
    ("joint-outside-root", "HIERARCHY\nJOINT Leg\n{\n}\n", 2, 1, r"JOINT outside a ROOT"),
    ("root-without-name", edit({2: "ROOT"}), 2, 5, r"expected a joint name after ROOT"),
    ("root-inside-joint", edit({6: "\tROOT Leg"}), 6, 2, r"in joint 'Hips' .*got 'ROOT'"),
    ("end-without-site", edit({10: "\t\tEnd Foo"}), 10, 7, r"expected 'Site' after 'End', got 'Foo'"),
    ("channels-in-end-site", edit(insert={12: "\t\t\tCHANNELS 0"}), 13, 4,
     r"expected '}' to close End Site, got 'CHANNELS'"),
    ("no-root", "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n", 2, 1, r"at least one ROOT before MOTION"),
    ("missing-motion", edit(keep=15), 15, 2, r"expected ROOT or MOTION, got end of file"),
    ("misspelt-motion", edit({16: "MOTIONS"}), 16, 1, r"expected ROOT or MOTION, got 'MOTIONS'"),
    ("missing-frames", edit(delete=(17,)), 17, 1, r"expected 'Frames:', got 'Frame'"),
    ("frames-not-int", edit({17: "Frames: two"}), 17, 9, r"expected a frame count after 'Frames:', got 'two'"),
    ("frames-negative", edit({17: "Frames: -2"}), 17, 9, r"expected a frame count after 'Frames:', got '-2'"),
    ("missing-frame-time", edit(delete=(18,)), 18, 1, r"expected 'Frame Time:', got '1'"),
    ("frame-time-missing-colon", edit({18: "Frame Time 0.0333333"}), 18, 12, r"expected ':' after 'Time'"),
    ("frame-time-zero", edit({18: "Frame Time: 0"}), 18, 13, r"Frame Time must be positive and finite, got '0'"),
    ("frame-time-negative", edit({18: "Frame Time: -0.0333333"}), 18, 13, r"must be positive and finite"),
    ("frame-time-nan", edit({18: "Frame Time: nan"}), 18, 13, r"expected a number after 'Frame Time:', got 'nan'"),
    ("truncated-motion-header", edit(keep=17), 17, 10, r"expected 'Frame Time:', got end of file"),
    ("bad-number-in-row", edit({20: "4 5 6 40 5x0 60 -4 -5 -6"}), 20, 10, r"expected a number, got '5x0'"),
    ("nan-value", edit({19: "1 2 nan 10 20 30 -1 -2 -3"}), 19, 5,
     r"frame 1, channel Hips.Zposition: expected a finite number, got 'nan'"),
    ("inf-value", edit({20: "4 5 6 40 50 60 -4 -inf -6"}), 20, 19,
     r"frame 2, channel Leg.Yrotation: expected a finite number, got '-inf'"),
    ("overflow-value", edit({20: "4 5 6 40 50 60 -4 -5 1e400"}), 20, 22, r"expected a finite number, got '1e400'"),
    ("nan-value-brace-name", edit({6: "\tJOINT Le{g}", 20: "4 5 6 40 50 60 -4 -5 nan"}), 20, 22,
     r"frame 2, channel Le\{g\}.Xrotation: expected a finite number, got 'nan'"),
    ("underscore-number", edit({19: "1 2 3 1_0 20 30 -1 -2 -3"}), 19, 7, r"expected a number, got '1_0'"),
    ("hex-number", edit({19: "1 2 3 0x10 20 30 -1 -2 -3"}), 19, 7, r"expected a number, got '0x10'"),
    ("glued-numbers", edit({20: "4 5 6 40 50 60 -4 -5-6"}), 20, 19, r"expected a number, got '-5-6'"),
    ("msvc-nan", edit({20: "4 5 6 40 50 60 -4 -5 -nan(ind)"}), 20, 22, r"expected a number, got '-nan\(ind\)'"),
    ("non-ascii-digit", edit({19: "1 2 3 10 \u0662\u0660 30 -1 -2 -3"}), 19, 10, r"expected a number, got"),
    ("nul-in-row", edit({19: "1 2 3 10 20\x00 30 -1 -2 -3"}), 19, 10, r"expected a number, got '20\\x00'"),
    ("short-row-middle", edit(insert={19: "7 8 9 70 80 -7 -8 -9"}), 20, 1, r"frame 2: expected 9 values, got 8"),
    ("trailing-incomplete-row", edit(insert={20: "7 8 9"}), 21, 1, r"frame 3: expected 9 values, got 3"),
    ("trailing-incomplete-wrapped", edit({19: "1 2 3 10 20", 20: "30 -1 -2 -3 4 5 6"}), 20, 13,
     r"frame 2: expected 9 values, got 3"),
    ("second-file-appended", BASE + BASE, 21, 1, r"expected a number, got 'HIERARCHY'"),
]


@pytest.mark.parametrize(("text", "line", "column", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed(text, line, column, message):
    with pytest.raises(BVHError, match=message) as info:
        parse_bvh(text, "bad.bvh")
    err = info.value
    assert (err.line, err.column) == (line, column), str(err)
    assert err.path == "bad.bvh"
    assert str(err).startswith(f"bad.bvh:{line}:{column}: ")


def test_case_count():
    assert len(CASES) >= 20


def test_channels_with_no_channel_skeleton_but_values():
    text = "HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n  5\n"
    with pytest.raises(BVHError, match=r"expected no MOTION values.*got '5'") as info:
        parse_bvh(text)
    assert (info.value.line, info.value.column) == (10, 3)
    ok = parse_bvh(text.replace("  5\n", ""))
    assert ok.values.shape == (1, 0)


def test_non_ascii_whitespace_between_numbers_is_accepted():
    m = parse_bvh(BASE.replace("1 2 3 10", "1\u00a02\u20033 10"))
    assert m.values[0, :4].tolist() == [1, 2, 3, 10]


def test_garbage_bytes_file(tmp_path):
    p = tmp_path / "bad.bvh"
    data = BASE.encode().replace(b"1 2 3 10", b"1 \xff\xfe3 10")
    p.write_bytes(data)
    with pytest.raises(BVHError, match=r"byte 0xff is not valid UTF-8") as info:
        read_bvh(p)
    assert (info.value.path, info.value.line, info.value.column) == (str(p), 19, 3)


def test_garbage_bytes_after_multibyte_name(tmp_path):
    # the column counts characters, not bytes: 'é' is two bytes but one column
    p = tmp_path / "bad.bvh"
    p.write_bytes(BASE.replace("ROOT Hips", "ROOT Hé\x01ps").encode().replace(b"\x01", b"\xc3"))
    with pytest.raises(BVHError) as info:
        read_bvh(p)
    assert (info.value.line, info.value.column) == (2, 8)


def test_binary_file(tmp_path):
    p = tmp_path / "noise.bvh"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(BVHError):
        read_bvh(p)


def test_deep_nesting_does_not_recurse():
    depth = 5000
    text = "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\n"
    text += "".join(f"JOINT J{i}\n{{\nOFFSET 0 0 0\n" for i in range(1, depth))
    with pytest.raises(BVHError, match=r"got end of file"):
        parse_bvh(text)  # truncated: a BVHError, not a RecursionError
    m = parse_bvh(text + "}\n" * depth + "MOTION\nFrames: 0\nFrame Time: 1\n")
    assert len(m.skeleton) == depth

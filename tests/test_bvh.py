"""BVH reader/writer on hand-made files: tolerated quirks, the data it returns, and the writer's guarantees."""

from __future__ import annotations

import os
import pickle
import warnings

import numpy as np
import pytest
from shared_data import SMALL_BVH as SMALL

from pipeline.body.motion import EndSite, Joint, Motion, Skeleton
from pipeline.io.bvh import BVHError, BVHWarning, format_bvh, parse_bvh, read_bvh, write_bvh


def roundtrip(m: Motion, precision: int = 6) -> Motion:
    return parse_bvh(format_bvh(m, precision), "<roundtrip>")


def test_small_file_contents():
    m = parse_bvh(SMALL, "small.bvh")
    sk = m.skeleton
    assert sk.names == ["Hips", "LeftUpLeg"]
    assert sk.joints[1].parent == 0
    assert sk.joints[1].offset == (1.0, -2.0, 0.5)
    assert sk.joints[0].rotation_order == "ZXY" and sk.joints[1].rotation_order == "ZYX"
    assert sk.joints[1].end_sites == (EndSite((0.0, -3.0, 0.0), None),)
    np.testing.assert_array_equal(m.values, [[1, 2, 3, 10, 20, 30, -1, -2, -3], [4, 5, 6, 40, 50, 60, -4, -5, -6]])
    assert m.values.dtype == np.float64
    assert m.frame_time_s == 0.0333333 and m.frame_time_literal == "0.0333333"
    assert m.source == "small.bvh"


def test_round_trip_small_exact_text():
    text = format_bvh(parse_bvh(SMALL))
    assert text == (
        "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0.000000 0.000000 0.000000\n"
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "\tJOINT LeftUpLeg\n\t{\n\t\tOFFSET 1.000000 -2.000000 0.500000\n"
        "\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n"
        "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0.000000 -3.000000 0.000000\n\t\t}\n\t}\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.0333333\n"
        "1.000000 2.000000 3.000000 10.000000 20.000000 30.000000 -1.000000 -2.000000 -3.000000\n"
        "4.000000 5.000000 6.000000 40.000000 50.000000 60.000000 -4.000000 -5.000000 -6.000000\n"
    )


def test_bom_crlf_tabs_trailing_spaces_lowercase():
    text = "\ufeff" + SMALL.lower().replace("\n", "  \t\r\n")
    m = parse_bvh(text)
    ref = parse_bvh(SMALL)
    assert [j.channels for j in m.skeleton.joints] == [j.channels for j in ref.skeleton.joints]  # canonical
    assert m.skeleton.names == ["hips", "leftupleg"]
    np.testing.assert_array_equal(m.values, ref.values)


def test_read_bvh_bytes_bom_crlf(tmp_path):
    p = tmp_path / "bom.bvh"
    p.write_bytes(b"\xef\xbb\xbf" + SMALL.replace("\n", "\r\n").encode())
    m = read_bvh(p)
    np.testing.assert_array_equal(m.values, parse_bvh(SMALL).values)
    assert m.source == str(p)


def test_mixamo_and_spaced_names_and_duplicates():
    text = """HIERARCHY
ROOT mixamorig:Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Xrotation Yrotation Zrotation
  JOINT Bip01 L Thigh
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
  JOINT Bip01 L Thigh
  {
    OFFSET 2 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
0 0 0 1 2 3 4 5 6
"""
    m = parse_bvh(text)
    sk = m.skeleton
    assert sk.names == ["mixamorig:Hips", "Bip01 L Thigh", "Bip01 L Thigh~2"]
    assert [j.original_name for j in sk.joints] == ["mixamorig:Hips", "Bip01 L Thigh", "Bip01 L Thigh"]
    assert sk.index("Bip01 L Thigh~2") == 2
    out = format_bvh(m)
    assert out.count("JOINT Bip01 L Thigh\n") == 2 and "~2" not in out
    back = parse_bvh(out)
    assert back.skeleton.names == sk.names


def test_duplicate_name_does_not_collide_with_a_real_suffixed_name():
    body = "".join(f"  JOINT {n}\n  {{\n    OFFSET 0 0 0\n  }}\n" for n in ["A", "A~2", "A"])
    text = f"HIERARCHY\nROOT A\n{{\n  OFFSET 0 0 0\n{body}}}\nMOTION\nFrames: 0\nFrame Time: 1\n"
    assert parse_bvh(text).skeleton.names == ["A", "A~3", "A~2", "A~4"]


def test_several_roots_channels_zero_missing_channels_named_end_site():
    text = """HIERARCHY
ROOT Body
{
\tOFFSET 0 0 0
\tCHANNELS 3 Xposition Yposition Zposition
\tJOINT Static
\t{
\t\tOFFSET 0 1 0
\t\tCHANNELS 0
\t\tEnd Site Nose Tip
\t\t{
\t\t\tOFFSET 0 0 1
\t\t}
\t}
}
ROOT Prop
{
\tOFFSET 5 0 0
\tJOINT Handle
\t{
\t\tOFFSET 0 0 0
\t\tCHANNELS 1 Yrotation
\t}
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 90
4 5 6 -90
"""
    m = parse_bvh(text)
    sk = m.skeleton
    assert sk.roots == [0, 2]
    assert [j.parent for j in sk.joints] == [-1, 0, -1, 2]
    assert [j.channels for j in sk.joints] == [("Xposition", "Yposition", "Zposition"), (), (), ("Yrotation",)]
    assert sk.joints[1].end_sites == (EndSite((0.0, 0.0, 1.0), "Nose Tip"),)
    np.testing.assert_array_equal(m.values, [[1, 2, 3, 90], [4, 5, 6, -90]])
    out = format_bvh(m)
    assert "End Site Nose Tip\n" in out and out.count("ROOT ") == 2
    back = parse_bvh(out)
    assert back.skeleton.layout() == sk.layout()
    assert back.skeleton.joints[1].end_sites == sk.joints[1].end_sites
    np.testing.assert_array_equal(back.values, m.values)


def test_six_channel_non_root_and_mixed_orders_round_trip():
    text = SMALL.replace("CHANNELS 3 Zrotation Yrotation Xrotation",
                         "CHANNELS 6 Zposition Xposition Yposition Yrotation Xrotation Zrotation")
    text = text.replace("1 2 3 10 20 30 -1 -2 -3", "1 2 3 10 20 30 -1 -2 -3 7 8 9")
    text = text.replace("4 5 6 40 50 60 -4 -5 -6", "4 5 6 40 50 60 -4 -5 -6 7 8 9")
    m = parse_bvh(text)
    assert m.skeleton.joints[1].channels == ("Zposition", "Xposition", "Yposition", "Yrotation", "Xrotation",
                                             "Zrotation")
    assert m.skeleton.joints[1].rotation_order == "YXZ"
    assert m.skeleton.channel_index(1, "Zrotation") == 11
    assert m.values[0, 11] == 9.0
    back = roundtrip(m)
    assert back.skeleton.layout() == m.skeleton.layout()
    np.testing.assert_array_equal(back.values, m.values)


def test_wrapped_rows_and_scientific_notation():
    values = "1 2\n3 1e1 2.0E+01\n 3.0e1 -1 -2 -3\n\n4 5 6 4e1 50 60 -4 -5\n-6\n"
    text = SMALL.split("0.0333333\n")[0] + "0.0333333\n" + values
    m = parse_bvh(text)
    np.testing.assert_array_equal(m.values, parse_bvh(SMALL).values)


def test_frame_time_without_leading_zero_kept_literally():
    m = parse_bvh(SMALL.replace("0.0333333", ".0083333"))
    assert m.frame_time_s == pytest.approx(1 / 120, rel=1e-4)
    assert m.frame_time_literal == ".0083333"
    assert "Frame Time: .0083333\n" in format_bvh(m)
    # a changed frame time is written with repr, not the stale literal
    faster = m.with_values(m.values, frame_time_s=0.01)
    assert "Frame Time: 0.01\n" in format_bvh(faster)
    assert parse_bvh(format_bvh(faster)).frame_time_s == 0.01


def test_frames_zero():
    head = SMALL.split("MOTION")[0]
    m = parse_bvh(head + "MOTION\nFrames: 0\nFrame Time: 0.04\n")
    assert m.values.shape == (0, 9)
    assert m.n_frames == 0
    out = format_bvh(m)
    assert out.endswith("MOTION\nFrames: 0\nFrame Time: 0.04\n")
    assert parse_bvh(out).values.shape == (0, 9)


def test_frames_mismatch_trusts_rows_and_warns():
    with pytest.warns(BVHWarning, match=r"Frames: 5.*2 complete rows"):
        m = parse_bvh(SMALL.replace("Frames: 2", "Frames: 5"), "w.bvh")
    assert m.n_frames == 2
    with pytest.warns(BVHWarning):
        m = parse_bvh(SMALL.replace("Frames: 2", "Frames: 1"))
    assert m.n_frames == 2


def test_frames_warning_points_at_the_caller(tmp_path):
    p = tmp_path / "w.bvh"
    p.write_text(SMALL.replace("Frames: 2", "Frames: 3"))
    with pytest.warns(BVHWarning) as record:
        parse_bvh(p.read_text())
    with pytest.warns(BVHWarning) as record2:
        read_bvh(p)
    assert record[0].filename == __file__ and record2[0].filename == __file__


def test_no_warning_when_frames_agree():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_bvh(SMALL)


def test_frames_and_frame_time_label_variants():
    text = SMALL.replace("Frames: 2", "FRAMES :\t2").replace("Frame Time: 0.0333333", "frame  time:0.0333333")
    with pytest.raises(BVHError):  # "time:0.0333333" is one token: not a label followed by a number
        parse_bvh(text)
    text = SMALL.replace("Frames: 2", "FRAMES :\t2").replace("Frame Time: 0.0333333", "frame  TIME: 0.0333333")
    assert parse_bvh(text).n_frames == 2


def test_brace_on_name_line():
    text = SMALL.replace("ROOT Hips\n{", "ROOT Hips {").replace("JOINT LeftUpLeg\n\t{", "JOINT Left Up Leg {")
    m = parse_bvh(text)
    assert m.skeleton.names == ["Hips", "Left Up Leg"]


# ---------------------------------------------------------------------------------------------------------
# writer
# ---------------------------------------------------------------------------------------------------------


def _motion(values, names=("Root", "Child")) -> Motion:
    joints = (
        Joint(names[0], -1, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                                              "Yrotation")),
        Joint(names[1], 0, (0.0, -1.25, 0.0), ("Yrotation",), end_sites=(EndSite((0.0, -1.0, 0.0), "Toe"),)),
    )
    return Motion(Skeleton(joints), np.asarray(values, dtype=float), 1 / 120)


def test_negative_zero_normalised_and_precision():
    m = _motion([[-0.0, -1e-9, -0.0000004, 0.0000006, 1.23456789, -2.5, -0.00000049]])
    text = format_bvh(m, precision=6)
    row = text.strip().split("\n")[-1]
    assert row == "0.000000 0.000000 0.000000 0.000001 1.234568 -2.500000 0.000000"
    assert "-0.000000" not in text
    row3 = format_bvh(m, precision=3).strip().split("\n")[-1]
    assert row3 == "0.000 0.000 0.000 0.000 1.235 -2.500 0.000"
    assert format_bvh(m, precision=0).strip().split("\n")[-1] == "0 0 0 0 1 -2 0"


def test_non_depth_first_skeleton_written_in_hierarchy_order():
    # parents precede children, but joint 2 (child of 0) comes before joint 3 (child of 1): BVH order is 0 1 3 2
    joints = (
        Joint("R", -1, (0.0, 0.0, 0.0), ("Xrotation",)),
        Joint("A", 0, (1.0, 0.0, 0.0), ("Yrotation",)),
        Joint("B", 0, (2.0, 0.0, 0.0), ("Zrotation",)),
        Joint("A1", 1, (3.0, 0.0, 0.0), ("Xrotation", "Yrotation")),
    )
    m = Motion(Skeleton(joints), np.array([[1.0, 2.0, 3.0, 4.0, 5.0]]), 0.1)
    back = parse_bvh(format_bvh(m))
    assert back.skeleton.names == ["R", "A", "A1", "B"]
    for name in ("R", "A", "B", "A1"):
        np.testing.assert_array_equal(back.joint_values(back.skeleton.index(name)),
                                      m.joint_values(m.skeleton.index(name)))


def test_frame_time_repr_when_no_literal():
    m = _motion(np.zeros((1, 7)))
    assert f"Frame Time: {1 / 120!r}\n" in format_bvh(m)
    assert parse_bvh(format_bvh(m)).frame_time_s == 1 / 120


def test_write_is_deterministic_and_idempotent(tmp_path):
    rng = np.random.default_rng(7)
    m = _motion(rng.normal(scale=90, size=(50, 7)))
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    write_bvh(m, a)
    write_bvh(m, b)
    assert a.read_bytes() == b.read_bytes()
    back = read_bvh(a)
    np.testing.assert_allclose(back.values, m.values, atol=5e-7, rtol=0)
    write_bvh(back, b)
    assert a.read_bytes() == b.read_bytes()  # rounded values print to the same text again
    assert b"\r" not in a.read_bytes()


def test_writer_does_not_modify_input():
    values = np.array([[-0.0, 1.0000004, 2, 3, 4, 5, 6]])
    m = _motion(values.copy())
    format_bvh(m, precision=2)
    np.testing.assert_array_equal(m.values, values)
    assert np.signbit(m.values[0, 0])


def test_write_atomic_no_partial_file_on_error(tmp_path):
    target = tmp_path / "out.bvh"
    bad = _motion(np.array([[0, 0, 0, 0, 0, 0, np.nan]]))
    with pytest.raises(ValueError, match=r"frame 1, channel Child.Yrotation"):
        write_bvh(bad, target)
    assert list(tmp_path.iterdir()) == []
    # an existing file survives a failed write untouched
    good = _motion(np.zeros((1, 7)))
    write_bvh(good, target)
    before = target.read_bytes()
    with pytest.raises(ValueError):
        write_bvh(bad, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bvh"]


def test_write_replaces_existing_and_keeps_mode(tmp_path):
    target = tmp_path / "out.bvh"
    target.write_text("old")
    os.chmod(target, 0o640)
    write_bvh(_motion(np.zeros((2, 7))), target)
    assert target.read_text().startswith("HIERARCHY\n")
    assert (os.stat(target).st_mode & 0o777) == 0o640
    fresh = tmp_path / "fresh.bvh"
    write_bvh(_motion(np.zeros((2, 7))), fresh)
    assert (os.stat(fresh).st_mode & 0o777) == 0o644


def test_unwritable_names_rejected():
    for name in ("", " padded", "two\nlines", "ends with {", "a } b", "tab\tok\x01"):
        m = _motion(np.zeros((1, 7)), names=("Root", name or "x"))
        if not name:
            m.skeleton.joints[1].__dict__["original_name"] = ""  # frozen dataclass: bypass for the test
        with pytest.raises(ValueError, match="cannot be written"):
            format_bvh(m)


def test_bad_precision():
    for p in (-1, 18, 2.5):
        with pytest.raises(ValueError, match="precision"):
            format_bvh(_motion(np.zeros((1, 7))), precision=p)


def test_error_attributes_and_pickle():
    with pytest.raises(BVHError) as info:
        parse_bvh(SMALL.replace("OFFSET 1 -2 0.5", "OFFSET 1 -2"), "walk.bvh")
    err = info.value
    assert isinstance(err, ValueError)
    assert (err.path, err.line, err.column, err.expected) == ("walk.bvh", 9, 3, "3 numbers after OFFSET")
    assert str(err) == "walk.bvh:9:3: expected 3 numbers after OFFSET, got 'CHANNELS'"
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) and again.line == 9 and again.column == 3


def test_parse_benchmark_quick_runs():
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, str(root / "bench" / "parse.py"), "--quick"], capture_output=True,
                          text=True, timeout=120, cwd=root)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout

    def figure(pattern: str) -> float:
        m = re.search(pattern, out, re.M)
        assert m, f"{pattern!r} not in:\n{out}"
        return float(m.group(1))

    assert figure(r"^clip: (\d+) frames, 30 joints") == 200  # --quick: a 200-frame, 30-joint clip
    parse_ms = figure(r"^parse \(read_bvh, best of 2\): (\d+\.\d) ms")
    write_ms = figure(r"^write \(write_bvh, best of 2\): (\d+\.\d) ms")
    # docs/design.md section 7: a 2000-frame clip parses in under 0.1 s; a tenth of it must not take longer.
    assert 0.0 < parse_ms < 100.0 and 0.0 < write_ms < 100.0
    if "bvhio: not installed" not in out:
        for name in ("readAsBvh", "readAsHierarchy"):
            theirs = figure(rf"^bvhio\.{name} \(best of 1\): (\d+\.\d) ms")
            ratio = figure(rf"^ratio bvhio\.{name} / read_bvh: (\d+\.\d)x")
            lo, hi = (theirs - 0.05) / (parse_ms + 0.05), (theirs + 0.05) / (parse_ms - 0.05)
            assert lo - 0.05 <= ratio <= hi + 0.05, (name, theirs, parse_ms, ratio)


def test_motion_numbers_read_as_python_floats_read_them():
    """Every spelling the grammar takes (signs, exponents, bare points, -0) reads to float()'s value, bit for bit,
    whatever whitespace separates the values (rows may also wrap over lines)."""
    head = SMALL.split("MOTION")[0]
    spellings = ["1.", ".5", "+3", "-0", "0.000", "1E3", "-.25", "1e-7", "123456.789012", "-0.000001"]
    values = spellings + ["2.5"] * (18 - len(spellings))
    body = " ".join(values[:9]) + "\r\n\t" + "  ".join(values[9:14]) + "\n" + "\t".join(values[14:]) + "  \n"
    m = parse_bvh(head + "MOTION\nFrames: 2\nFrame Time: 0.04\n" + body)
    got = m.values.ravel()
    assert [v.hex() for v in got] == [float(t).hex() for t in values]

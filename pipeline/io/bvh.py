"""Stage 1: read and write BVH files (docs/design.md section 3).

The reader turns BVH text into a :class:`~pipeline.body.motion.Motion`: joints in file order (depth first, parents
before children), channels in file order with canonical names (``Xposition`` ... ``Zrotation``), the channel
values ``(frames, channels)`` in file units and degrees, and the ``Frame Time`` both as a float and as the literal
text. Position channels *replace* the OFFSET as a joint's local translation; that is the kinematics module's
business, the reader only stores both.

Tolerated (section 3): any whitespace (CRLF, tabs, trailing spaces, a UTF-8 BOM), case-insensitive keywords, a
joint name that is the rest of its line (``mixamorig:Hips``, ``Bip01 L Thigh``), duplicate names (made unique as
``name~2`` with the spelling kept in ``original_name``), named End Sites, per-joint rotation orders, 6-channel
non-root joints, ``CHANNELS 0`` or no CHANNELS line, several ROOTs, ``Frames: 0``, ``.0083333``, scientific
notation, MOTION rows wrapped over lines (MOTION is read as a token stream), and a ``Frames:`` count that
disagrees with the number of complete rows (the rows win, with a :class:`BVHWarning`).

Everything else raises :class:`BVHError` naming the file, line, column and what was expected; the parser never
hangs and never drops part of a file silently.

The writer keeps joint order, channel order, original names and End Sites (with their names), indents with
tabs, prints every number in fixed precision with ``-0`` normalised to ``0``, writes the ``Frame Time`` from the
literal when it still describes the clip, and replaces the target file atomically.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.body.motion import CHANNEL_NAMES, EndSite, Joint, Motion, Skeleton
from pipeline.errors import InputError, MocapError
from pipeline.io.atomic import write_bytes_atomic

__all__ = ["BVHError", "BVHWarning", "format_bvh", "parse_bvh", "read_bvh", "write_bvh"]

_TOKEN = re.compile(r"\S+")
# Strict decimal number (ASCII digits only, no '_' separators, no nan/inf): what a BVH number may look like.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INTEGER = re.compile(r"[0-9]+")
# Control characters other than tab may not appear in names: a lone CR would not survive other readers.
_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")
_CANONICAL_CHANNEL = {c.lower(): c for c in CHANNEL_NAMES}
_UTF8_BOM = b"\xef\xbb\xbf"
_MAX_PRECISION = 17


class BVHError(MocapError):
    """A malformed BVH file.

    ``str(err)`` is ``"path:line:column: message"``, e.g.
    ``walk.bvh:212:5: expected 3 numbers after OFFSET, got 'CHANNELS'``.

    Attributes
    ----------
    path : str
        The file (or the ``source`` given to :func:`parse_bvh`).
    line : int
        1-based line of the offending token (for an unexpected end of file: the line of the last token).
    column : int or None
        1-based column (in characters) of the offending token, ``None`` where no column is meaningful.
    expected : str or None
        What the parser expected there, e.g. ``"3 numbers after OFFSET"``.
    message : str
        The message without the location prefix.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str = "<string>",
        line: int = 1,
        column: int | None = None,
        expected: str | None = None,
    ) -> None:
        self.message = message
        self.path = path
        self.line = line
        self.column = column
        self.expected = expected
        where = f"{path}:{line}:{column}" if column is not None else f"{path}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # keyword-only arguments: make the error survive pickling (process pools)
        return (_rebuild_error, (self.message, self.path, self.line, self.column, self.expected))


def _rebuild_error(message, path, line, column, expected) -> BVHError:
    return BVHError(message, path=path, line=line, column=column, expected=expected)


class BVHWarning(UserWarning):
    """A BVH file that is readable but inconsistent (e.g. ``Frames:`` disagrees with the rows)."""


# ----------------------------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Tok:
    text: str
    line: int  # 1-based
    col: int  # 1-based
    end: int  # 0-based index just past the token in its line


@dataclass
class _JointRec:
    name: str
    parent: int
    index: int
    tok: _Tok
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    has_children: bool = False
    end_sites: list[EndSite] = field(default_factory=list)


class _Parser:
    """Recursive-descent parser over whitespace-separated tokens, with an explicit stack (no recursion limit)."""

    def __init__(self, text: str, source: str, stacklevel: int = 4) -> None:
        self.stacklevel = stacklevel  # for warnings: point at the caller of parse_bvh/read_bvh
        self.text = text
        self.source = source
        self.lines = text.split("\n")
        self.li = -1  # index of the line whose tokens are loaded
        self.toks: list[tuple[int, int]] = []
        self.ti = 0
        self.last: _Tok | None = None

    # -- token stream -----------------------------------------------------------------------------------
    def _load(self) -> bool:
        while self.ti >= len(self.toks):
            if self.li + 1 >= len(self.lines):
                return False
            self.li += 1
            self.toks = [m.span() for m in _TOKEN.finditer(self.lines[self.li])]
            self.ti = 0
        return True

    def peek(self) -> _Tok | None:
        if not self._load():
            return None
        s, e = self.toks[self.ti]
        return _Tok(self.lines[self.li][s:e], self.li + 1, s + 1, e)

    def next(self) -> _Tok | None:
        tok = self.peek()
        if tok is not None:
            self.ti += 1
            self.last = tok
        return tok

    def rest_of_line(self) -> str:
        """The text after the last token on its line, stripped; a trailing lone ``{`` is left in the stream."""
        last = self.last
        assert last is not None and self.li == last.line - 1
        line = self.lines[self.li]
        remaining = self.toks[self.ti :]
        if remaining and line[remaining[-1][0] : remaining[-1][1]] == "{":
            remaining = remaining[:-1]
        self.ti += len(remaining)
        if not remaining:
            return ""
        return line[remaining[0][0] : remaining[-1][1]]

    # -- errors -----------------------------------------------------------------------------------------
    def error(self, message: str, tok: _Tok | None, expected: str | None = None) -> BVHError:
        if tok is None:  # end of file: point just past the last token read
            if self.last is None:
                line, col = 1, 1
            else:
                line, col = self.last.line, self.last.end + 1
        else:
            line, col = tok.line, tok.col
        return BVHError(message, path=self.source, line=line, column=col, expected=expected)

    def unexpected(self, expected: str, tok: _Tok | None) -> BVHError:
        got = "end of file" if tok is None else repr(tok.text)
        return self.error(f"expected {expected}, got {got}", tok, expected)

    def expect_keyword(self, word: str, expected: str | None = None) -> _Tok:
        tok = self.next()
        if tok is None or tok.text.lower() != word.lower():
            raise self.unexpected(expected or repr(word), tok)
        return tok

    def expect_labelled(self, word: str) -> _Tok:
        """``word:`` as one token or as ``word`` followed by ``:``."""
        tok = self.next()
        if tok is not None and tok.text.lower() == word.lower() + ":":
            return tok
        if tok is not None and tok.text.lower() == word.lower():
            colon = self.next()
            if colon is not None and colon.text == ":":
                return tok
            raise self.unexpected(f"':' after {word!r}", colon)
        raise self.unexpected(repr(word + ":"), tok)

    def number(self, expected: str) -> float:
        tok = self.next()
        if tok is None or not _NUMBER.fullmatch(tok.text):
            raise self.unexpected(expected, tok)
        value = float(tok.text)
        if not np.isfinite(value):
            raise self.error(f"expected a finite number, got {tok.text!r}", tok, "a finite number")
        return value

    def offset(self) -> tuple[float, float, float]:
        return (
            self.number("3 numbers after OFFSET"),
            self.number("3 numbers after OFFSET"),
            self.number("3 numbers after OFFSET"),
        )

    # -- hierarchy --------------------------------------------------------------------------------------
    def name(self, keyword: _Tok, what: str = "a joint name", required: bool = True) -> str:
        start = self.last
        name = self.rest_of_line()
        if not name:
            if not required:
                return ""
            assert start is not None
            raise self.error(f"expected {what} after {keyword.text}", _after(start), what)
        brace = next((m for m in _TOKEN.finditer(name) if m.group() in ("{", "}")), None)
        if brace is not None:
            assert start is not None
            col = self.lines[start.line - 1].index(name, start.end) + brace.start() + 1
            raise BVHError(f"unexpected {brace.group()!r} in {what} {name!r} (one '{{' may end the line)",
                           path=self.source, line=start.line, column=col, expected=what)
        bad = _CONTROL.search(name)
        if bad:
            assert start is not None
            col = self.lines[start.line - 1].index(name, start.end) + bad.start() + 1
            raise BVHError(f"{what} contains the control character U+{ord(bad.group()):04X}",
                           path=self.source, line=start.line, column=col, expected=what)
        return name

    def channels(self, rec: _JointRec, tok: _Tok) -> tuple[str, ...]:
        if rec.channels is not None:
            raise self.error(f"joint {rec.name!r} has a second CHANNELS line", tok, "one CHANNELS line")
        if rec.has_children:
            raise self.error(
                f"CHANNELS of joint {rec.name!r} must come before its child joints", tok, "CHANNELS first"
            )
        count_tok = self.next()
        if count_tok is None or not _INTEGER.fullmatch(count_tok.text):
            raise self.unexpected("a channel count after CHANNELS", count_tok)
        count = int(count_tok.text) if len(count_tok.text) <= 3 else 1000
        if count > len(CHANNEL_NAMES):  # more can never be valid: the six names may each appear once
            raise self.error(f"CHANNELS {count_tok.text}: a joint has at most {len(CHANNEL_NAMES)} channels",
                             count_tok, "a channel count from 0 to 6")
        names: list[str] = []
        for _ in range(count):
            ch = self.next()
            expected = f"{count} channel names after CHANNELS"
            if ch is None:
                raise self.unexpected(expected, ch)
            canonical = _CANONICAL_CHANNEL.get(ch.text.lower())
            if canonical is None:
                if ch.text.lower() in ("joint", "end", "offset", "channels", "}", "{", "motion", "root"):
                    raise self.unexpected(expected, ch)
                raise self.error(
                    f"unknown channel {ch.text!r}; expected one of {', '.join(CHANNEL_NAMES)}", ch,
                    "a channel name",
                )
            if canonical in names:
                raise self.error(f"channel {canonical} listed twice for joint {rec.name!r}", ch,
                                 "distinct channel names")
            names.append(canonical)
        return tuple(names)

    def end_site(self, rec: _JointRec) -> EndSite:
        site = self.expect_keyword("Site", "'Site' after 'End'")
        name = self.name(site, "an End Site name", required=False) or None
        self.expect_keyword("{", "'{' after End Site")
        self.expect_keyword("OFFSET", "OFFSET in End Site")
        offset = self.offset()
        self.expect_keyword("}", "'}' to close End Site")
        return EndSite(offset, name)

    def hierarchy(self) -> list[_JointRec]:
        tok = self.next()
        if tok is None or tok.text.lower() != "hierarchy":
            raise self.unexpected("'HIERARCHY'", tok)
        joints: list[_JointRec] = []
        stack: list[_JointRec] = []
        while True:
            tok = self.next()
            if not stack:
                kw = None if tok is None else tok.text.lower()
                if kw == "root":
                    parent = -1
                elif kw == "motion":
                    if not joints:
                        raise self.error("expected at least one ROOT before MOTION", tok, "ROOT")
                    return joints
                elif kw == "joint":
                    raise self.error("JOINT outside a ROOT; expected ROOT or MOTION", tok, "ROOT or MOTION")
                else:
                    raise self.unexpected("ROOT or MOTION", tok)
            else:
                top = stack[-1]
                kw = None if tok is None else tok.text.lower()
                if kw == "offset":
                    if top.offset is not None:
                        raise self.error(f"joint {top.name!r} has a second OFFSET", tok, "one OFFSET")
                    top.offset = self.offset()
                    continue
                if kw == "channels":
                    assert tok is not None
                    top.channels = self.channels(top, tok)
                    continue
                if kw == "end":
                    top.end_sites.append(self.end_site(top))
                    top.has_children = True
                    continue
                if kw == "}":
                    if top.offset is None:
                        raise self.error(f"expected OFFSET in joint {top.name!r} before '}}'", tok, "OFFSET")
                    stack.pop()
                    continue
                if kw != "joint":
                    where = f"joint {top.name!r} (opened at line {top.tok.line})"
                    raise self.unexpected(f"OFFSET, CHANNELS, JOINT, End Site or '}}' in {where}", tok)
                top.has_children = True
                parent = top.index
            assert tok is not None
            name = self.name(tok)
            self.expect_keyword("{", f"'{{' after {tok.text} {name}")
            rec = _JointRec(name, parent, len(joints), tok)
            joints.append(rec)
            stack.append(rec)

    # -- motion -----------------------------------------------------------------------------------------
    def motion(self, n_channels: int, labels: list[str]) -> tuple[np.ndarray, float, str]:
        self.expect_labelled("Frames")
        frames_tok = self.next()
        if frames_tok is None or not _INTEGER.fullmatch(frames_tok.text):
            raise self.unexpected("a frame count after 'Frames:'", frames_tok)
        if len(frames_tok.text) > 12:  # also keeps int() clear of Python's digit limit
            raise self.error(f"frame count {frames_tok.text[:20]}... is too large", frames_tok,
                             "a frame count below 10**12")
        frames_declared = int(frames_tok.text)
        self.expect_keyword("Frame", "'Frame Time:'")
        self.expect_labelled("Time")
        ft_tok = self.next()
        if ft_tok is None or not _NUMBER.fullmatch(ft_tok.text):
            raise self.unexpected("a number after 'Frame Time:'", ft_tok)
        frame_time_s = float(ft_tok.text)
        if not (np.isfinite(frame_time_s) and frame_time_s > 0):
            raise self.error(f"Frame Time must be positive and finite, got {ft_tok.text!r}", ft_tok,
                             "a positive frame time")

        # The data: everything after the frame time token, read in one pass (docs/design.md section 3: MOTION
        # is a token stream, rows may wrap over lines).
        start_line = ft_tok.line - 1
        start = sum(len(s) + 1 for s in self.lines[:start_line]) + ft_tok.end
        rest = self.text[start:]
        if n_channels == 0:
            if rest.split():
                raise self._data_error(
                    start_line, ft_tok.end, 0,
                    lambda t: f"expected no MOTION values (the skeleton has no channels), got {t!r}", "end of file",
                )
            return np.zeros((frames_declared, 0)), frame_time_s, ft_tok.text
        values = None
        plain = rest.isascii() and "_" not in rest
        if plain and not rest.isspace():  # (numpy reads whitespace alone as [-1.0])
            values = _finite_numbers(rest)
        if values is None:
            tokens = rest.split()
            # float() would also take '1_0', non-ASCII digits and nan/inf; the checks below keep the grammar
            # strict, and fall back to a token-by-token scan only to locate an error.
            if plain:
                try:
                    values = np.array(tokens, dtype=np.float64)
                except ValueError:
                    values = None
            if values is None:
                bad = next((i for i, t in enumerate(tokens) if not _NUMBER.fullmatch(t)), None)
                if bad is not None:
                    raise self._data_error(start_line, ft_tok.end, bad, lambda t: f"expected a number, got {t!r}",
                                           "a number")
                values = np.array(tokens, dtype=np.float64)  # strict numbers, separated by non-ASCII whitespace
        finite = np.isfinite(values)
        if not finite.all():
            bad = int(np.argmin(finite))
            frame, ch = divmod(bad, n_channels)
            where = f"frame {frame + 1}, channel {labels[ch]}"
            raise self._data_error(start_line, ft_tok.end, bad,
                                   lambda t: f"{where}: expected a finite number, got {t!r}", "a finite number")
        rows, extra = divmod(values.size, n_channels)
        if extra:
            raise self._short_row(start_line, ft_tok.end, n_channels, rows, extra)
        if rows != frames_declared:
            warnings.warn(
                BVHWarning(
                    f"{self.source}:{frames_tok.line}: 'Frames: {frames_declared}' but the file holds {rows} "
                    f"complete rows of {n_channels} values; using {rows}"
                ),
                stacklevel=self.stacklevel,
            )
        return values.reshape(rows, n_channels), frame_time_s, ft_tok.text

    def _data_positions(self, start_line: int, start_col: int):
        """(token index, line, col, text) of every MOTION token, in order (used only to report errors)."""
        k = 0
        for li in range(start_line, len(self.lines)):
            line = self.lines[li]
            for m in _TOKEN.finditer(line, start_col if li == start_line else 0):
                yield k, li + 1, m.start() + 1, m.group()
                k += 1

    def _data_error(self, start_line: int, start_col: int, index: int, message: Callable[[str], str],
                    expected: str) -> BVHError:
        for k, line, col, text in self._data_positions(start_line, start_col):
            if k == index:
                return BVHError(message(text), path=self.source, line=line, column=col, expected=expected)
        raise AssertionError("token index out of range")  # pragma: no cover

    def _short_row(self, start_line: int, start_col: int, n_channels: int, rows: int, extra: int) -> BVHError:
        expected = f"{n_channels} values per frame"
        # One row per line is by far the commonest layout; then the first line with another count is the
        # culprit (a short row in the middle shifts every later row, so the last row alone would mislead).
        per_line: list[tuple[int, int, int]] = []  # (line, col of first token, count)
        for _k, line, col, _text in self._data_positions(start_line, start_col):
            if per_line and per_line[-1][0] == line:
                per_line[-1] = (line, per_line[-1][1], per_line[-1][2] + 1)
            else:
                per_line.append((line, col, 1))
        if per_line and per_line[0][2] == n_channels:
            for frame, (line, col, count) in enumerate(per_line):
                if count != n_channels:
                    return BVHError(f"frame {frame + 1}: expected {n_channels} values, got {count}",
                                    path=self.source, line=line, column=col, expected=expected)
        # Wrapped rows: report the trailing incomplete row where it starts.
        for k, line, col, _text in self._data_positions(start_line, start_col):
            if k == rows * n_channels:
                return BVHError(f"frame {rows + 1}: expected {n_channels} values, got {extra}",
                                path=self.source, line=line, column=col, expected=expected)
        raise AssertionError("unreachable")  # pragma: no cover


def _finite_numbers(text: str) -> np.ndarray | None:
    """The whitespace-separated numbers of ASCII ``text`` in one C pass, or None unless every token is a number
    and every number is finite (the caller then reads the tokens one by one, which also locates any error).

    Why: half the time of ``str.split`` and ``np.array`` on the 2 MB MOTION block of a 2000-frame clip. Where it
    returns an array, its values are those ``float()`` gives the tokens; what it refuses (hex, '1-2', junk) or
    reads as NaN or infinity (``nan(...)`` too) goes to the caller's token-by-token path, so errors read as before.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # numpy < 2 warns and returns what it read so far
        try:
            values = np.fromstring(text, dtype=np.float64, sep=" ")
        except (ValueError, DeprecationWarning):
            return None
    return values if np.isfinite(values).all() else None


def _after(tok: _Tok) -> _Tok:
    return _Tok("", tok.line, tok.end + 1, tok.end)


def _unique_names(names: list[str]) -> list[str]:
    """Make names unique: a repeated name becomes ``name~2``, ``name~3`` ... (first one unchanged)."""
    taken = set(names)
    seen: set[str] = set()
    out = []
    for name in names:
        if name not in seen:
            seen.add(name)
            out.append(name)
            continue
        k = 2
        while f"{name}~{k}" in taken or f"{name}~{k}" in seen:
            k += 1
        new = f"{name}~{k}"
        seen.add(new)
        taken.add(new)
        out.append(new)
    return out


def parse_bvh(text: str, source: str = "<string>") -> Motion:
    """Parse BVH text into a :class:`Motion` (docs/design.md section 3).

    Parameters
    ----------
    text : str
        The whole file. A leading BOM is ignored; lines may end in ``\\n`` or ``\\r\\n``.
    source : str
        Name used in error messages and stored as ``Motion.source``.

    Returns
    -------
    Motion
        ``values`` is ``(frames, n_channels)`` float64 in file units and degrees, one row per complete MOTION
        row (``Frames:`` is only checked, with a :class:`BVHWarning` on disagreement).

    Raises
    ------
    BVHError
        On any malformed input, with the line and column of the offending token.
    """
    return _parse(text, source, stacklevel=4)


def _parse(text: str, source: str, stacklevel: int) -> Motion:
    if text.startswith("\ufeff"):
        text = text[1:]
    p = _Parser(text, source, stacklevel)
    recs = p.hierarchy()
    names = _unique_names([r.name for r in recs])
    joints = []
    for rec, name in zip(recs, names, strict=True):
        assert rec.offset is not None
        joints.append(Joint(name, rec.parent, rec.offset, rec.channels or (), rec.name, tuple(rec.end_sites)))
    skeleton = Skeleton(tuple(joints))
    values, frame_time_s, literal = p.motion(skeleton.n_channels, skeleton.channel_labels())
    return Motion(skeleton, values, frame_time_s, literal, source)


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file (UTF-8, optional BOM) into a :class:`Motion`; see :func:`parse_bvh`.

    Raises
    ------
    BVHError
        If the bytes are not UTF-8 (with the line and column of the first bad byte) or the text is malformed.
    OSError
        If the file cannot be read.
    """
    data = Path(path).read_bytes()
    if data.startswith(_UTF8_BOM):
        data = data[len(_UTF8_BOM) :]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line_start = data.rfind(b"\n", 0, exc.start) + 1
        line = data.count(b"\n", 0, exc.start) + 1
        column = len(data[line_start : exc.start].decode("utf-8", errors="replace")) + 1
        raise BVHError(
            f"byte 0x{data[exc.start]:02x} is not valid UTF-8 (is this a BVH text file?)",
            path=str(path), line=line, column=column, expected="UTF-8 text",
        ) from None
    return _parse(text, str(path), stacklevel=4)


# ----------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------


def _rounded(values: np.ndarray, precision: int) -> np.ndarray:
    """Values rounded to ``precision`` decimals with ``-0`` turned into ``0`` (a new array)."""
    r = np.round(values, precision)
    # np.round scales by 10**precision and can overflow for huge values; those need no rounding anyway.
    r = np.where(np.isfinite(r), r, values)
    return r + 0.0  # IEEE: -0.0 + 0.0 == +0.0, so no "-0.000000" is printed


def _check_name(name: str, what: str) -> None:
    toks = name.split()
    if not toks or name != name.strip() or _CONTROL.search(name) or "{" in toks or "}" in toks:
        raise InputError(f"{what} name {name!r} cannot be written to BVH (empty, control character, edge "
                         "spaces or a lone brace)")


def format_bvh(motion: Motion, precision: int = 6) -> str:
    """The BVH text of ``motion``: tab-indented hierarchy, then one MOTION row per frame.

    Joint order, channel order, original names and (named) End Sites are kept. Every OFFSET and MOTION number
    is printed with ``precision`` decimals (``-0`` printed as ``0``). ``Frame Time`` is the motion's literal
    when it still parses to ``frame_time_s``, else ``repr(frame_time_s)``. The result is deterministic.

    Raises
    ------
    ValueError
        If a value is not finite, ``precision`` is out of range, or a name cannot be represented in BVH.
    """
    if not (isinstance(precision, int | np.integer) and 0 <= precision <= _MAX_PRECISION):
        raise InputError(f"precision must be an integer in [0, {_MAX_PRECISION}], got {precision!r}")
    precision = int(precision)
    skel = motion.skeleton
    values = np.asarray(motion.values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != skel.n_channels:
        raise ValueError(f"values must have shape (frames, {skel.n_channels}), got {values.shape}")
    finite = np.isfinite(values)
    if not finite.all():
        frame, col = np.argwhere(~finite)[0]
        raise ValueError(f"frame {frame + 1}, channel {skel.channel_labels()[col]}: value {values[frame, col]} "
                         "is not finite; BVH cannot store it")
    num = f"%.{precision}f"
    out, written = _hierarchy(skel, num, precision)
    # BVH lists MOTION columns in hierarchy (depth-first) order. A Skeleton only promises parents before
    # children, so the columns follow the order in which the joints were just written.
    if written != list(range(len(skel.joints))):
        values = values[:, np.concatenate([np.arange(skel.n_channels)[skel.channel_slice(k)] for k in written])]
    out.append(f"MOTION\nFrames: {values.shape[0]}\nFrame Time: {_frame_time_text(motion)}\n")
    n_frames, n_ch = values.shape
    if n_frames and n_ch:
        # One %-format over all rows at once: C-speed, no per-row Python loop.
        row = " ".join([num] * n_ch) + "\n"
        out.append((row * n_frames) % tuple(_rounded(values, precision).ravel().tolist()))
    return "".join(out)


def _offset_text(xyz, num: str, precision: int) -> str:
    """An OFFSET's three numbers, each as ``num`` of its rounded value."""
    arr = np.asarray(xyz, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"offset {tuple(arr)} is not finite")
    return " ".join(num % v for v in _rounded(arr, precision).tolist())


def _hierarchy(skel: Skeleton, num: str, precision: int) -> tuple[list[str], list[int]]:
    """The HIERARCHY section's text pieces (End Sites included) and the joint indices in the order written
    (depth-first from each root)."""
    children: list[list[int]] = [[] for _ in skel.joints]
    for i, j in enumerate(skel.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    out = ["HIERARCHY\n"]
    written: list[int] = []
    # Depth-first with an explicit stack, not recursion: a skeleton of any depth can be written.
    stack: list[tuple[int, int, bool]] = [(r, 0, False) for r in reversed(skel.roots)]
    while stack:
        k, d, closing = stack.pop()
        ind = "\t" * d
        j = skel.joints[k]
        if closing:
            for es in j.end_sites:
                label = "End Site" if es.name is None else f"End Site {es.name}"
                if es.name is not None:
                    _check_name(es.name, "End Site")
                out.append(f"{ind}\t{label}\n{ind}\t{{\n{ind}\t\tOFFSET {_offset_text(es.offset, num, precision)}\n"
                           f"{ind}\t}}\n")
            out.append(f"{ind}}}\n")
            continue
        _check_name(j.original_name, "joint")
        written.append(k)
        kw = "ROOT" if j.parent < 0 else "JOINT"
        out.append(f"{ind}{kw} {j.original_name}\n{ind}{{\n{ind}\tOFFSET {_offset_text(j.offset, num, precision)}\n")
        out.append(f"{ind}\tCHANNELS {len(j.channels)}{''.join(' ' + c for c in j.channels)}\n")
        stack.append((k, d, True))
        for c in reversed(children[k]):
            stack.append((c, d + 1, False))
    return out, written


def _frame_time_text(motion: Motion) -> str:
    """``Frame Time``: the motion's literal when it still parses to ``frame_time_s``, else its ``repr``."""
    literal = motion.frame_time_literal
    if literal is not None and _NUMBER.fullmatch(literal) and float(literal) == motion.frame_time_s:
        return literal
    return repr(float(motion.frame_time_s))


def write_bvh(motion: Motion, path: str | os.PathLike, precision: int = 6) -> None:
    """Write ``motion`` to ``path`` as BVH (see :func:`format_bvh`), atomically.

    The text is formatted first, written to a temporary file in the target's directory and moved over the
    target with ``os.replace``, so a reader never sees a partial file and an error leaves no file behind.
    """
    write_bytes_atomic(path, format_bvh(motion, precision).encode("utf-8"))

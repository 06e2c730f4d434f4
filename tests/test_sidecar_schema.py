"""The sidecars the jobs write hold what docs/sidecar.md says, with the types it says (issue #27).

The document is read here on its own terms (its markdown tables: key, type, when), not through the code that
writes the sidecars: a key a job adds, renames or retypes without the document saying so fails this test.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import pytest
from shared_data import SAMPLES

from pipeline.config import Config
from pipeline.io.outputs import SIDECAR_SCHEMA_VERSION

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "sidecar.md"

_ROW = re.compile(r"^\|\s*`([^`]+)`\s*\|\s*([^|]+?)\s*\|\s*([^|]+?)\s*\|")
_TYPES = {
    "string": lambda v: isinstance(v, str),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
    "boolean": lambda v: isinstance(v, bool),
    "array": lambda v: isinstance(v, list),
    "object": lambda v: isinstance(v, dict),
    "null": lambda v: v is None,
}


def _tables() -> dict[str, dict[str, tuple[list[str], bool]]]:
    """``{section heading: {dotted key: (types, always)}}`` from the document's tables."""
    out: dict[str, dict[str, tuple[list[str], bool]]] = {}
    section = None
    for line in DOC.read_text().splitlines():
        if line.startswith("## "):
            section = line[3:].strip()
            out[section] = {}
        elif section is not None and (m := _ROW.match(line)):
            types = [t.strip() for t in m.group(2).split(" or ")]
            assert all(t in _TYPES for t in types), f"{DOC.name}: unknown type {m.group(2)!r} of {m.group(1)}"
            out[section][m.group(1)] = (types, m.group(3) == "always")
    return out


def _check(meta: dict, section: str) -> None:
    tables = _tables()
    schema = {**tables["Every kind"], **tables[section]}
    top = {k for k in schema if "." not in k}
    undocumented = sorted(set(meta) - top)
    assert not undocumented, f"keys of a {section} sidecar not in {DOC.name}: {undocumented}"
    for key, (types, always) in schema.items():
        parent, _, name = key.rpartition(".")
        holder = meta
        if parent:
            holder = meta.get(parent)
            if holder is None:
                continue
        if name not in holder:
            assert not always, f"{section}: {key} is documented as always there, but is missing"
            continue
        v = holder[name]
        assert any(_TYPES[t](v) for t in types), f"{section}: {key} is {type(v).__name__}, documented {types}"
    for parent in {k.rpartition(".")[0] for k in schema if "." in k}:
        listed = {k.rpartition(".")[2] for k in schema if k.rpartition(".")[0] == parent}
        extra = sorted(set(meta.get(parent) or {}) - listed)
        assert not extra, f"{section}: {parent} holds keys {DOC.name} does not list: {extra}"


def _sidecar(files: dict) -> dict:
    return json.loads(files["sidecar"])


@pytest.fixture(scope="module")
def sidecars(tmp_path_factory) -> dict[str, dict]:
    from dataclasses import replace

    from mean_family import family_params, write_family

    from pipeline.jobs.beats import retime_to_times_job
    from pipeline.jobs.retime_blend import blend_job, retime_job
    from pipeline.loop.job import loop_job
    from pipeline.mean import mean_clips
    from pipeline.mean.outputs import mean_record

    walks = tmp_path_factory.mktemp("walks")
    write_family(walks, [replace(p, n_steps=4) for p in family_params(3, seed=5)])

    a, b, c = (SAMPLES / f"{n}.bvh" for n in ("walk_6steps", "walk_limp_late", "walk_obstacle"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {
            "`retime`": _sidecar(retime_job(a, b, Config(), contacts="preserve").files),
            "`retime` onto beats or a tempo": _sidecar(retime_to_times_job(b, Config(), bpm=100.0).files),
            "`blend`": _sidecar(blend_job(a, c, Config()).files),
            "`loop`": _sidecar(loop_job(a, Config()).files),
            "`mean`": json.loads(json.dumps(mean_record(mean_clips(walks, executor="serial", max_iter=2)))),
        }


@pytest.mark.parametrize("section", ["`retime`", "`retime` onto beats or a tempo", "`blend`", "`loop`", "`mean`"])
def test_a_written_sidecar_matches_the_documented_schema(sidecars, section) -> None:
    meta = sidecars[section]
    assert meta["schema_version"] == SIDECAR_SCHEMA_VERSION
    _check(meta, section)


def test_the_document_names_the_version_the_code_writes() -> None:
    row = _tables()["Every kind"]["schema_version"]
    assert row == (["integer"], True)
    assert f"this document's version: {SIDECAR_SCHEMA_VERSION}" in DOC.read_text()


def test_the_check_catches_an_undocumented_or_retyped_key(sidecars) -> None:
    # The check itself must bite: a key no table lists, and a documented key of another type, both fail.
    meta = dict(sidecars["`retime`"])
    with pytest.raises(AssertionError, match="not in"):
        _check({**meta, "unlisted": 1}, "`retime`")
    with pytest.raises(AssertionError, match="frames_out"):
        _check({**meta, "frames_out": "many"}, "`retime`")
    with pytest.raises(AssertionError, match="span holds"):
        _check({**meta, "span": {**meta["span"], "extra": 0}}, "`retime`")

"""Ahead-of-time compiled copies of the elastic core's numba kernels, so that a process need not import numba.

Why: a retime process spends about half a second on numba before its first DP (importing numba, refreshing
its registries, loading the cached machine code), more than the DP itself. ``make install`` runs
``python -m pipeline.elastic.aot`` once, which compiles the kernels that a default run calls (the DP sweep for
the default stencil M = 6, the traceback, the path energy, the banded Gram matrix, the coarse levels' SRVs and
refine's smoothed-model terms) with numba's ahead-of-time compiler into an extension module next to this file,
``_aot_kernels`` (its name in ``sys.modules``), for this machine's CPU. The compiled code is the same numba
code (:mod:`pipeline.elastic.dp_kernels`, :mod:`pipeline.elastic.refine`), the same LLVM passes; numba stays
the source of truth and the fallback.

:func:`load` returns the module only if it was built from the current sources on this CPU (a tag over the
kernels' source files, the CPU's model and flags and the Python version, stored beside the module); otherwise,
or with ``ELASTIC_MOCAP_AOT=0`` in the environment, callers compile with numba as before. A failed build is
not an error: the numba path keeps working.

Exported functions take exactly the argument types their numba versions were traced with
(:data:`EXPORTS`); callers pass C-contiguous arrays of those dtypes.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import shutil
import sys
import sysconfig
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

__all__ = ["EXPORTS", "MODULE_NAME", "build", "compiled", "load", "source_tag"]

MODULE_NAME = "_aot_kernels"
_HERE = Path(__file__).resolve().parent
#: Sources whose change makes a built module stale.
_SOURCES = ("aot.py", "dp.py", "dp_kernels.py", "refine.py")
#: Stencils whose DP sweep is compiled ahead of time (the default stencil; others use numba).
DEFAULT_STENCILS = (6,)
#: Exported name -> the kernel it copies (the sweeps are added per stencil as ``sweep_M<M>``).
EXPORTS = ("traceback", "path_cross", "band_gram", "coarsen_srv", "smoothed_dk")


def _cpu_id() -> str:
    """The CPU's model name and feature flags (the compiled code uses this CPU's instructions)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        import platform

        return platform.machine() + platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags", "Features", "CPU part"))]
    return "\n".join(sorted(set(keep)))


def source_tag() -> str:
    """Hash of the kernels' sources, the CPU and the Python version: a built module is current iff it matches."""
    h = hashlib.sha1()
    for name in _SOURCES:
        h.update((_HERE / name).read_bytes())
    h.update(_cpu_id().encode())
    h.update(sys.version.encode())
    return h.hexdigest()


def _paths(directory: Path) -> tuple[Path, Path]:
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return directory / f"{MODULE_NAME}{suffix}", directory / f"{MODULE_NAME}.json"


@functools.lru_cache(maxsize=1)
def _load() -> tuple[ModuleType, dict[str, list]] | None:
    if os.environ.get("ELASTIC_MOCAP_AOT", "1") == "0":
        return None
    so, meta = _paths(_HERE)
    try:
        info = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if info.get("tag") != source_tag() or not so.exists():
        return None
    try:
        mod = importlib.import_module(f"{__package__}.{MODULE_NAME}")
    except ImportError:
        return None
    return mod, info.get("arrays", {})


def load() -> ModuleType | None:
    """The compiled module if present, current (:func:`source_tag`) and not disabled, else None."""
    got = _load()
    return None if got is None else got[0]


def compiled(name: str, fallback: Callable[[], Callable[..., Any]]) -> Callable[..., Any] | None:
    """The compiled kernel ``name`` behind an argument check, or None if there is no current module with it.

    Why the check: a compiled kernel reads each array argument as the C-contiguous array of the dtype it was
    traced with, whatever it is given (numba's dispatcher would compile another specialisation instead). A call
    whose arrays do not match (dtype, ndim, C-contiguity; :data:`EXPORTS`' specs from the build) goes to
    ``fallback()``, the numba kernel, instead.
    """
    got = _load()
    if got is None or not hasattr(got[0], name) or name not in got[1]:
        return None
    fn = getattr(got[0], name)
    specs = [None if s is None else (s[0], int(s[1])) for s in got[1][name]]
    checks = [(k, char, ndim) for k, spec in enumerate(specs) if spec is not None for char, ndim in [spec]]
    n_args = len(specs)

    def call(*args: Any) -> Any:
        if len(args) != n_args:
            return fallback()(*args)
        for k, char, ndim in checks:
            a = args[k]
            if not (type(a) is np.ndarray and a.dtype.char == char and a.ndim == ndim and a.flags.c_contiguous):
                return fallback()(*args)
        return fn(*args)

    call.__name__ = call.__qualname__ = f"aot_{name}"
    return call


def _traced_kernels(stencils: tuple[int, ...]) -> dict[str, object]:
    """numba dispatchers by export name, each compiled for the argument types a real run passes.

    Runs the DP (full grid with landmarks, E_sym, exact landmarks, banded) and the refinement on small seeded
    problems with the numba kernels, so that every dispatcher has the signature that the callers use.
    """
    import numpy as np

    from . import dp, dp_kernels, refine
    from .align import AlignOptions, align

    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 161)
    c0 = np.stack([np.sin(2 * np.pi * t), np.cos(3 * t), t**2], axis=1)
    c1 = np.stack([np.sin(2 * np.pi * t**1.2), np.cos(3 * t**1.2), t**2.4], axis=1)
    c1 += 1e-3 * rng.standard_normal(c1.shape)

    def srv(c: np.ndarray) -> np.ndarray:
        v = np.diff(c, axis=0) * (c.shape[0] - 1)
        return v / np.sqrt(np.maximum(np.linalg.norm(v, axis=1), 1e-12))[:, None]

    q0, q1 = srv(c0), srv(c1)
    th0, th1 = np.array([0.3, 0.6]), np.array([0.35, 0.62])
    for M in stencils:
        dp.dp_warp(q0, q1, th0, th1, lam=1.0, M=M, band=None)
        dp.dp_warp(q0, q1, th0, th1, lam=1.0, M=M, band=None, symmetric=True)
        dp.dp_warp(q0, q1, th0, th1, lam=1.0, M=M, band=None, exact=True)
        dp.dp_warp(q0, q1, th0, th1, lam=1.0, M=M, band=4)
    align(q0, q1, th0, th1, options=AlignOptions(M=stencils[0]))
    out: dict[str, object] = {f"sweep_M{M}": dp_kernels._fast_sweep(M) for M in stencils}
    out.update(
        traceback=dp_kernels._traceback,
        path_cross=dp_kernels._path_cross,
        band_gram=dp_kernels._band_gram,
        coarsen_srv=dp_kernels._coarsen_srv,
        smoothed_dk=refine._smoothed_dk_numba(),
    )
    return out


def _array_spec(t: Any, name: str) -> list | None:
    """[dtype char, ndim] of a traced numba array argument type, None for a scalar; only C layout is exported."""
    from numba import types
    from numba.np.numpy_support import as_dtype

    if not isinstance(t, types.Array):
        return None
    if t.layout != "C":
        raise RuntimeError(f"kernel {name}: argument {t} is not C-contiguous; only C layouts are compiled ahead")
    return [as_dtype(t.dtype).char, t.ndim]


def build(directory: Path = _HERE, stencils: tuple[int, ...] = DEFAULT_STENCILS, verbose: bool = True) -> Path:
    """Compile the kernels into ``directory`` (the module, then its tag file; both replace older ones atomically).

    Returns the module's path. Raises on failure (no compiler, an untraced kernel); nothing is left behind then.
    """
    os.environ["ELASTIC_MOCAP_AOT"] = "0"  # trace with numba, not with an older compiled module
    _load.cache_clear()
    t0 = time.perf_counter()
    kernels = _traced_kernels(stencils)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending-deprecation notice
        from numba.pycc import CC
    so, meta = _paths(directory)
    tmp = Path(tempfile.mkdtemp(prefix="elastic-aot-", dir=directory))
    try:
        cc = CC(MODULE_NAME)
        cc.output_dir = str(tmp)
        cc.target_cpu = "host"
        arrays: dict[str, list] = {}
        for name, disp in sorted(kernels.items()):
            sigs = list(disp.overloads)  # type: ignore[attr-defined]
            if len(sigs) != 1:
                raise RuntimeError(f"kernel {name} has {len(sigs)} signatures after tracing, expected 1: {sigs}")
            ret = disp.overloads[sigs[0]].signature.return_type  # type: ignore[attr-defined]
            arrays[name] = [_array_spec(t, name) for t in sigs[0]]
            cc.export(name, ret(*sigs[0]))(disp.py_func)  # type: ignore[attr-defined]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        built = tmp / so.name
        if not built.exists():
            raise RuntimeError(f"numba.pycc produced no {so.name}")
        os.replace(built, so)
        meta_tmp = tmp / meta.name
        meta_tmp.write_text(json.dumps({"tag": source_tag(), "exports": sorted(kernels), "arrays": arrays}) + "\n")
        os.replace(meta_tmp, meta)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if verbose:
        print(f"elastic core: compiled {len(kernels)} kernels ahead of time into {so.name} "
              f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
    return so


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pipeline.elastic.aot", description=__doc__.split("\n\n")[0])
    ap.add_argument("--stencils", type=int, nargs="+", default=list(DEFAULT_STENCILS),
                    help="stencil orders M whose DP sweep is compiled (default: 6)")  # fmt: skip
    ap.add_argument("--check", action="store_true", help="only report whether a current module is present")
    args = ap.parse_args(argv)
    if args.check:
        ok = load() is not None
        print("elastic core: ahead-of-time kernels " + ("current" if ok else "missing or stale"))
        return 0 if ok else 1
    try:
        build(stencils=tuple(args.stencils))
    except Exception as exc:  # noqa: BLE001 - any build failure leaves the numba path in place
        print(f"elastic core: ahead-of-time compilation failed ({type(exc).__name__}: {exc}); "
              "the kernels will be compiled by numba at first use", file=sys.stderr)  # fmt: skip
        return 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

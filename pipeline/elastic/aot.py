"""Ahead-of-time compiled copies of the elastic core's numba kernels, so that a process need not import numba.

Why: a retime process spends about half a second on numba before its first DP (importing numba, refreshing
its registries, loading the cached machine code), more than the DP itself. ``make install`` runs
``python -m pipeline.elastic.aot`` once, which compiles the kernels that a default run calls (the DP sweep for
the default stencil M = 6, the traceback, the path energy, the banded Gram matrix, the coarse levels' SRVs,
refine's smoothed-model sums and its L-BFGS recursion and transports) with numba's ahead-of-time compiler into
an extension module next to this file, ``_aot_kernels``, for this machine's CPU (its model and its feature
flags). The compiled code is the same numba code (:mod:`pipeline.elastic.dp_kernels`) through the same LLVM
passes, with one difference: numba's ahead-of-time wrappers keep the GIL (``nogil`` applies to jitted functions
only), so threads do not run these kernels in parallel (nothing here does; batch uses processes).
numba stays the source of truth and the fallback.

The build traces the kernels with numba on small problems (so each has the argument types its callers pass),
compiles them, and checks the new module in a separate process (same results as numba on a set of problems,
and no crash) before it replaces the old one. :func:`load` returns the module only if it was built from the
current sources on this CPU (a tag over the kernels' source files, the CPU, the Python and numpy versions,
stored beside the module); otherwise, or with ``ELASTIC_MOCAP_AOT=0`` in the environment, callers compile
with numba as before. A failed build is not an error: the numba path keeps working.

An exported function takes exactly the argument types it was traced with: :func:`compiled` checks every call
(dtypes, byte order, dimensions, C-contiguity, writability, scalar kinds) and sends any other call to numba.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

__all__ = ["DEFAULT_STENCILS", "EXPORTS", "MODULE_NAME", "build", "compiled", "load", "source_tag"]

MODULE_NAME = "_aot_kernels"
_HERE = Path(__file__).resolve().parent
#: Sources whose change makes a built module stale (the compiled code comes from dp_kernels.py; dp.py sets up
#: the generated sweep's layout; refine.py and this file set the argument types the kernels are traced with).
_SOURCES = ("aot.py", "dp.py", "dp_kernels.py", "refine.py")
#: Stencils whose DP sweep is compiled ahead of time (the default stencil; others use numba).
DEFAULT_STENCILS = (6,)
#: The kernels compiled besides the sweeps (``sweep_M<M>`` per stencil).
EXPORTS = ("traceback", "path_cross", "band_gram", "coarsen_srv", "smoothed_sums", "lbfgs_pull", "lbfgs_push",
           "lbfgs_transport")
#: A build in progress works in a hidden folder next to the module (git-ignored).
_BUILD_PREFIX = ".aot-build-"


def _cpu_id() -> str:
    """The CPU's model name and feature flags (the compiled code uses this CPU's instructions)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        import platform

        return platform.machine() + platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags", "Features", "CPU part"))]
    return "\n".join(sorted(set(keep)))


def source_tag(directory: Path | None = None) -> str:
    """Hash of the kernels' sources, the CPU, the Python and numpy versions: a module is current iff it matches."""
    h = hashlib.sha1()
    for name in _SOURCES:
        h.update((directory or _HERE).joinpath(name).read_bytes())
    h.update(_cpu_id().encode())
    h.update(sys.version.encode())
    h.update(np.__version__.encode())
    return h.hexdigest()


def _paths(directory: Path) -> tuple[Path, Path]:
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]  # what numba.pycc names the module (e.g. .cpython-311-...so)
    return directory / f"{MODULE_NAME}{suffix}", directory / f"{MODULE_NAME}.json"


def _module_dir() -> Path:
    # ELASTIC_MOCAP_AOT_DIR: where the build's self-test finds the module it has just compiled
    return Path(os.environ.get("ELASTIC_MOCAP_AOT_DIR") or _HERE)


@functools.lru_cache(maxsize=4)
def _load(directory: Path, honour_env: bool = True) -> tuple[ModuleType, dict[str, Any]] | None:
    """The current compiled module in ``directory`` and its build record (``args``: each kernel's argument specs;
    ``numba``: the version that built it), or None."""
    if honour_env and os.environ.get("ELASTIC_MOCAP_AOT", "1") == "0":
        return None
    so, meta = _paths(directory)
    try:
        info = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if info.get("tag") != source_tag() or not so.exists():
        return None
    spec = importlib.util.spec_from_file_location(f"{__package__}.{MODULE_NAME}", so)
    if spec is None or spec.loader is None:
        return None
    try:
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except ImportError:
        return None
    return mod, info


def load() -> ModuleType | None:
    """The compiled module if present, current (:func:`source_tag`) and not disabled, else None."""
    got = _load(_module_dir())
    return None if got is None else got[0]


def _accepts(spec: dict, a: Any) -> bool:
    """Whether ``a`` has the type the compiled kernel reads for an argument with this spec (see :func:`_arg_spec`)."""
    kind = spec["kind"]
    if kind == "array":
        return (
            type(a) is np.ndarray
            and a.dtype.str == spec["dtype"]
            and a.ndim == spec["ndim"]
            and a.flags.c_contiguous
            and a.flags.aligned
            and (a.flags.writeable or not spec["writable"])
        )
    if kind == "int":
        return isinstance(a, int | np.integer) and not isinstance(a, bool | np.bool_)
    if kind == "float":
        return isinstance(a, float | int | np.floating | np.integer) and not isinstance(a, bool | np.bool_)
    return isinstance(a, bool | np.bool_)  # "bool"


def compiled(name: str, fallback: Callable[[], Callable[..., Any]]) -> Callable[..., Any] | None:
    """The compiled kernel ``name`` behind an argument check, or None if there is no current module with it.

    Why the check: a compiled kernel reads each argument as the type it was traced with, whatever it is given (a
    Fortran-ordered or byte-swapped array as C-ordered native data, a float as an int), where numba's dispatcher
    would compile another specialisation or refuse. A call whose arguments do not all match the specs the build
    recorded goes to ``fallback()``, the numba kernel, instead.
    """
    got = _load(_module_dir())
    if got is None or not hasattr(got[0], name) or name not in got[1].get("args", {}):
        return None
    fn = getattr(got[0], name)
    specs: list[dict] = got[1]["args"][name]

    def call(*args: Any) -> Any:
        if len(args) != len(specs) or not all(_accepts(sp, a) for sp, a in zip(specs, args, strict=True)):
            return fallback()(*args)
        return fn(*args)

    call.__name__ = call.__qualname__ = f"aot_{name}"
    return call


def kernel(name: str, numba_kernel: Callable[[str], Callable[..., Any]]) -> Callable[..., Any]:
    """Kernel ``name``: the compiled copy behind its argument check (:func:`compiled`) where the module is current,
    else ``numba_kernel(name)``, which is also the fallback for calls the check refuses."""
    return compiled(name, functools.partial(numba_kernel, name)) or numba_kernel(name)


def _problems() -> list[tuple[str, dict]]:
    """Small seeded DP and alignment problems that take every kernel through the argument types of real calls:
    full grid with landmarks, E_sym, exact landmarks, banded (coarse levels and band Gram), and align (the
    refinement's smoothed model)."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 161)
    c0 = np.stack([np.sin(2 * np.pi * t), np.cos(3 * t), t**2], axis=1)
    c1 = np.stack([np.sin(2 * np.pi * t**1.2), np.cos(3 * t**1.2), t**2.4], axis=1)
    c1 += 1e-3 * rng.standard_normal(c1.shape)
    from .srv import srv  # the SRVs real callers pass (C-ordered float64)

    pair = dict(q0=srv(c0), q1=srv(c1), theta0=np.array([0.3, 0.6]), theta1=np.array([0.35, 0.62]))
    return [
        ("full", dict(pair, lam=1.0, band=None)),
        ("sym", dict(pair, lam=1.0, band=None, symmetric=True)),
        ("exact", dict(pair, lam=1.0, band=None, exact=True)),
        ("band", dict(pair, lam=1.0, band=4)),
        ("align", pair),
    ]


def probe_results(stencils: tuple[int, ...] = DEFAULT_STENCILS) -> dict[str, list]:
    """(energy, phi) of :func:`_problems` per stencil, with whichever kernels this process uses."""
    from .align import AlignOptions, align
    from .dp import dp_warp

    out: dict[str, list] = {}
    for M in stencils:
        for label, kw in _problems():
            if label == "align":
                a = align(**kw, options=AlignOptions(M=M))
                energy, phi = a.energy.total, a.phi
            else:
                r = dp_warp(**kw, M=M)
                energy, phi = r.energy, r.phi
            out[f"M{M}/{label}"] = [float(energy), np.asarray(phi).tolist()]
    return out


def _arg_spec(t: Any, name: str) -> dict:
    """What :func:`_accepts` checks for a traced numba argument type (only C-contiguous arrays are compiled)."""
    from numba import types
    from numba.np.numpy_support import as_dtype

    if isinstance(t, types.Array):
        if t.layout != "C":
            raise RuntimeError(f"kernel {name}: argument {t} is not C-contiguous; only C layouts are compiled")
        return {"kind": "array", "dtype": as_dtype(t.dtype).str, "ndim": t.ndim, "writable": bool(t.mutable)}
    if isinstance(t, types.Boolean):
        return {"kind": "bool"}
    if isinstance(t, types.Integer):
        return {"kind": "int"}
    if isinstance(t, types.Float):
        return {"kind": "float"}
    raise RuntimeError(f"kernel {name}: argument type {t} is not supported by the argument check")


def _self_test(directory: Path, expected: dict[str, list], stencils: tuple[int, ...]) -> None:
    """Run :func:`probe_results` on the module in ``directory`` in another process; raise unless it runs (no
    illegal instruction, no numba import) and gives numba's results."""
    import subprocess
    code = ("import json, sys; from pipeline.elastic import aot; assert aot.load() is not None, 'module not loaded'; "
            f"r = aot.probe_results({tuple(stencils)!r}); assert 'numba' not in sys.modules, 'numba imported'; "
            "print(json.dumps(r))")  # fmt: skip
    env = dict(os.environ, ELASTIC_MOCAP_AOT="1", ELASTIC_MOCAP_AOT_DIR=str(directory))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    if p.returncode != 0:
        raise RuntimeError(f"the compiled module failed its self-test (exit {p.returncode}): "
                           f"{(p.stderr.strip().splitlines() or ['?'])[-1]}")  # fmt: skip
    got = json.loads(p.stdout.strip().splitlines()[-1])
    for key, (energy, phi) in expected.items():
        e_c, phi_c = got[key]
        if not (abs(e_c - energy) <= 1e-12 * abs(energy) + 1e-15 and np.allclose(phi_c, phi, rtol=0, atol=1e-12)):
            raise RuntimeError(f"the compiled module's result for {key} differs from numba's: {e_c!r} vs {energy!r}")


def build(directory: Path = _HERE, stencils: tuple[int, ...] = DEFAULT_STENCILS, verbose: bool = True) -> Path:
    """Compile the kernels into ``directory``: trace, compile, self-test, then replace the module and its tag file.

    Returns the module's path. Raises on failure (no compiler, an untraced kernel, a failed self-test); the
    module in place, if any, is then left as it was.
    """
    import shutil

    from . import dp

    t0 = time.perf_counter()
    tag = source_tag()  # of the sources as they are when the tracing starts
    saved = os.environ.get("ELASTIC_MOCAP_AOT")
    os.environ["ELASTIC_MOCAP_AOT"] = "0"  # trace with numba, not with an older compiled module
    lookups = (_load, dp.kernel)  # what may hold compiled kernels (refine's lookup is dp.kernel)
    for cached in lookups:
        cached.cache_clear()
    try:
        expected = probe_results(stencils)  # with numba: compiles every kernel for the callers' argument types
        names = (*(f"sweep_M{M}" for M in stencils), *EXPORTS)
        kernels: dict[str, Any] = {name: dp._numba_kernel(name) for name in names}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numba.pycc's pending-deprecation notice
            from numba.core.codegen import AOTCPUCodegen
            from numba.pycc import CC
        so, meta = _paths(directory)
        tmp = directory / f"{_BUILD_PREFIX}{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        try:
            cc = CC(MODULE_NAME)
            cc.output_dir = str(tmp)
            cc.target_cpu = "host"
            specs: dict[str, list] = {}
            for name, disp in sorted(kernels.items()):
                sigs = list(disp.overloads)
                if len(sigs) != 1:
                    raise RuntimeError(f"kernel {name} has {len(sigs)} signatures after tracing, expected 1: {sigs}")
                ret = disp.overloads[sigs[0]].signature.return_type
                specs[name] = [_arg_spec(t, name) for t in sigs[0]]
                cc.export(name, ret(*sigs[0]))(disp.py_func)
            # numba.pycc targets the host CPU's model name only; pass the host's actual feature flags too, so a
            # VM that hides some of its model's instructions (AVX-512, say) gets code it can run.
            features = AOTCPUCodegen._customize_tm_features
            AOTCPUCodegen._customize_tm_features = AOTCPUCodegen._get_host_cpu_features  # type: ignore[method-assign]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cc.compile()
            finally:
                AOTCPUCodegen._customize_tm_features = features  # type: ignore[method-assign]
            if not (tmp / so.name).exists():
                raise RuntimeError(f"numba.pycc produced no {so.name}")
            import numba

            info = {"tag": tag, "exports": sorted(kernels), "args": specs, "numba": numba.__version__}
            (tmp / meta.name).write_text(json.dumps(info) + "\n")
            _self_test(tmp, expected, stencils)
            os.replace(tmp / so.name, so)
            os.replace(tmp / meta.name, meta)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    finally:
        if saved is None:
            os.environ.pop("ELASTIC_MOCAP_AOT", None)
        else:
            os.environ["ELASTIC_MOCAP_AOT"] = saved
        for cached in lookups:
            cached.cache_clear()
    if verbose:
        print(f"elastic core: compiled {len(kernels)} kernels ahead of time into {so.name} "
              f"({time.perf_counter() - t0:.1f} s, self-test passed)")  # fmt: skip
    return so


def is_current(directory: Path = _HERE) -> bool:
    """Whether ``directory`` holds a module built from the current sources (ignores ELASTIC_MOCAP_AOT), by the
    installed numba."""
    _load.cache_clear()
    got = _load(directory, honour_env=False)
    if got is None:
        return False
    from importlib.metadata import PackageNotFoundError, version

    try:
        return got[1].get("numba") == version("numba")
    except PackageNotFoundError:
        return False


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pipeline.elastic.aot", description=__doc__.split("\n\n")[0])
    ap.add_argument("--stencils", type=int, nargs="+", default=list(DEFAULT_STENCILS),
                    help="stencil orders M whose DP sweep is compiled (default: 6)")  # fmt: skip
    ap.add_argument("--check", action="store_true",
                    help="only report whether a current module is present (exit status 0) or not (1)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.check:
        ok = is_current()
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

"""The house rules that the layout promises (README "Architecture"): imports go one way, modules stay small,
the folders stand in layers.

Read from the sources' syntax trees, so they hold for lazy (function-level) imports too; imports under
``if TYPE_CHECKING:`` are left out, as they never run.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"
MAX_LINES = 700


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The package modules that ``path`` imports (anywhere in the file, TYPE_CHECKING blocks excepted)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            for alias in node.names:  # `from pipeline import viz` imports a module
                found.add(f"{mod}.{alias.name}")
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    # A module's own package __init__ runs on import but is not an edge of the layout; keep known modules only.
    return {m for m in found if m in modules and m != name and m != package}


def _graph() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {_module_name(p) for p in files}
    return {_module_name(p): _imports(p, modules) for p in files}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles_in_the_package():
    assert _cycles(_graph()) == []


def test_the_elastic_core_imports_nothing_from_the_rest_of_the_package():
    """Nothing but the ground (:data:`GROUND`: the stopwatch), modules that import nothing themselves."""
    graph = _graph()
    for mod, deps in graph.items():
        if mod.startswith("pipeline.elastic"):
            outside = {d for d in deps if not d.startswith("pipeline.elastic") and d not in GROUND}
            assert not outside, f"{mod} imports {sorted(outside)}"


def test_io_modules_know_nothing_of_the_elastic_maths():
    graph = _graph()
    io = [m for m in graph if m.startswith("pipeline.io.")]
    assert {"pipeline.io.bvh", "pipeline.io.usd"} <= set(io)
    for mod in io:
        assert not {d for d in graph[mod] if d.startswith("pipeline.elastic")}, mod


# ---------------------------------------------------------------------------------------------------------------
# The folders (docs/design.md section 2): at most six modules at pipeline/'s top, every other module in a folder
# named for a stage or a layer, and the rooms (a top module, or a folder with everything under it) stacked in this
# order, ground first. A room imports only rooms below it: no arrow runs back up, so no two rooms import each
# other. A new folder or top module must be placed here.

MAX_TOP_MODULES = 6
MAX_FLOORS = 10
#: Top modules that import nothing and that every room may import, the maths included: the ground the floors stand
#: on, not a floor (issue 27). Counting them would lift every room by one, as the body raises user errors.
GROUND = ("pipeline.errors", "pipeline.timing")
LAYERS = (
    "pipeline",  # the package's face: its version
    "pipeline.errors",  # MocapError, the base of every error a user can cause (ground: imports nothing)
    "pipeline.timing",  # the Stopwatch of every timing (ground: imports nothing)
    "pipeline.config",  # every stage's options (pydantic) and the YAML loader
    "pipeline.config_use",  # which sections each command reads
    "pipeline.elastic",  # the maths; imports nothing else (test above)
    "pipeline.body",  # the data model, kinematics, body semantics, leg IK, units
    "pipeline.io",  # BVH, USD, atomic writes, path checks, the jobs' file edge
    "pipeline.unroll",  # stage 2: clip <-> curve
    "pipeline.match",  # stage 4: the matcher (no motion capture in it)
    "pipeline.contacts",  # foot contacts and the IK that keeps them
    "pipeline.landmarks",  # stage 3: events and their correspondence
    "pipeline.blend",  # stage 5: retime and blend
    "pipeline.metrics",  # measures of written motion
    "pipeline.viz",  # every figure and the player: above every stage, so no stage imports figure code
    "pipeline.synth",  # the gait generator
    "pipeline.jobs",  # retime, blend, compare, beats, inspect
    "pipeline.loop",  # walk cycles
    "pipeline.batch",  # folder jobs
    "pipeline.mean",  # the Karcher mean (its alignments run on the batch executors)
    "pipeline.run_config",  # `run CONFIG`: the one job a config names
    "pipeline.cli",  # the command line
)


def _room(module: str) -> str:
    """The room of a module: ``pipeline`` itself, or ``pipeline.X`` (a top module, or folder X with its insides)."""
    return ".".join(module.split(".")[:2])


def _room_graph() -> dict[str, set[str]]:
    rooms: dict[str, set[str]] = {}
    for mod, deps in _graph().items():
        rooms.setdefault(_room(mod), set()).update(_room(d) for d in deps if _room(d) != _room(mod))
    return rooms


def _floors(graph: dict[str, set[str]]) -> dict[str, int]:
    """Floor of each node of an acyclic graph: 1 for a node that imports nothing, else one above its highest import."""
    floor: dict[str, int] = {}
    visiting: set[str] = set()

    def of(v: str) -> int:
        if v not in floor:
            assert v not in visiting, f"{v} stands in a circle: no floors"
            visiting.add(v)
            floor[v] = 1 + max((of(w) for w in graph[v]), default=0)
        return floor[v]

    for v in graph:
        of(v)
    return floor


def test_the_floor_counter_counts_floors():
    assert _floors({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == {"a": 3, "b": 2, "c": 1}


def test_at_most_six_modules_at_the_top_of_the_package():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_MODULES, top


def test_every_room_has_its_place_in_the_layers():
    rooms = set(_room_graph())
    assert rooms == set(LAYERS), f"not placed: {sorted(rooms - set(LAYERS))}; gone: {sorted(set(LAYERS) - rooms)}"


def test_no_arrow_runs_back_up_between_the_rooms():
    rank = {room: i for i, room in enumerate(LAYERS)}
    up = sorted((mod, dep) for mod, deps in _graph().items() for dep in deps
                if _room(mod) != _room(dep) and rank[_room(dep)] > rank[_room(mod)])
    assert not up, f"imports of a room above the importer's (LAYERS): {up}"


def test_no_stage_imports_figure_code():
    stages = ("pipeline.unroll", "pipeline.landmarks", "pipeline.contacts", "pipeline.match", "pipeline.blend",
              "pipeline.body", "pipeline.io", "pipeline.metrics")
    for mod, deps in _graph().items():
        if _room(mod) in stages:
            figures = {d for d in deps if _room(d) == "pipeline.viz"}
            assert not figures, f"{mod} imports {sorted(figures)}"


def test_at_most_ten_floors():
    graph = {room: deps - set(GROUND) for room, deps in _room_graph().items() if room not in GROUND}
    assert all(not _room_graph()[g] for g in GROUND), "a ground room imports nothing"
    floors = _floors(graph)
    assert max(floors.values()) <= MAX_FLOORS, sorted(floors.items(), key=lambda kv: -kv[1])


def test_no_module_over_700_lines():
    long = {str(p.relative_to(PACKAGE.parent)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long


def test_no_low_level_numba_or_llvm_machinery():
    """Kernels are plain @njit code: no llvmlite, numba internals or the deprecated pycc build."""
    banned = ("llvmlite", "numba.core", "numba.pycc", "numba.extending", "os.fork")
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        hits = [b for b in banned if b in text]
        assert not hits, f"{path.name} uses {hits}"


def test_loop_and_view_do_not_import_the_matcher():
    """docs/design.md section 2: the commands that only read clips (``loop``, ``view``) read them through
    :mod:`pipeline.io.load` and write through :mod:`pipeline.io.outputs`, so they pay no numba import (a third of a
    loop's time)."""
    import subprocess
    import sys

    code = ("import sys\n"
            "import pipeline.cli.loop, pipeline.cli.view, pipeline.loop.job, pipeline.viz.player.scenes\n"
            "print(sorted(m for m in ('numba', 'pipeline.jobs.retime_blend', 'pipeline.match.pair')\n"
            "             if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_package_tracks_no_binary_files() -> None:
    """Build outputs (extension modules, object files, pickles) are ignored, never committed under pipeline/."""
    import subprocess

    root = PACKAGE.parent
    try:
        tracked = subprocess.run(["git", "ls-files", "pipeline"], cwd=root, capture_output=True, text=True,
                                 check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout (an sdist): look at the files instead
        tracked = [str(p.relative_to(root)) for p in PACKAGE.rglob("*") if p.is_file()]
    binary = (".so", ".pyd", ".dll", ".dylib", ".o", ".a", ".bin", ".pkl", ".npy", ".npz")
    assert [p for p in tracked if p.endswith(binary) and "__pycache__" not in p] == []


TESTS = Path(__file__).resolve().parent


def _test_modules_imported(source: str) -> set[str]:
    """The ``test_*`` modules a test file's source imports, at any depth (a function-level import counts)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return {n for n in names if n.startswith("test_")}


def test_the_test_import_finder_finds_a_lazy_import() -> None:
    src = "import numpy\nfrom test_a import x\ndef f():\n    import test_b.c\n    from shared_data import SAMPLES\n"
    assert _test_modules_imported(src) == {"test_a", "test_b"}


def test_no_test_module_imports_another() -> None:
    """What test modules share lives in helper modules beside them or in conftest.py (issue #27), so that a test
    module can be moved, renamed or run alone without pulling another's tests into its collection."""
    found = {p.name: sorted(_test_modules_imported(p.read_text(encoding="utf-8"))) for p in TESTS.glob("test_*.py")}
    assert not {k: v for k, v in found.items() if v}

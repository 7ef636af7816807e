"""The compile module's disk cache follows every source a compiled function can reach.

A temporary package of two modules: ``caller`` compiles functions that inline or call
functions of ``callee``. One process compiles and caches them; only ``callee`` is edited;
a fresh process must return the new results, where numba's own ``njit(cache=True)`` (beside
them, as the control) returns the stale ones; and an unchanged tree loads the cache instead
of compiling.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from waypoint_mpc import compilation

CALLEE = """\
import numba

from waypoint_mpc.compilation import compiled, inlined


@inlined
def inlined_value():
    return 1.0


@compiled
def compiled_value():
    return 10.0


@numba.njit(cache=True, inline="always")
def plain_inlined_value():
    return 1.0


@numba.njit(cache=True)
def plain_compiled_value():
    return 10.0
"""

CALLER = """\
import numba

from waypoint_mpc.compilation import compiled

from .callee import (
    compiled_value,
    inlined_value as the_inlined_value,  # an alias, in a parenthesised relative import
    plain_compiled_value,
    plain_inlined_value,
)


@compiled
def through_inlined():
    return the_inlined_value() + 0.5


@compiled
def through_compiled():
    return compiled_value() + 0.5


@numba.njit(cache=True)
def plain_through_inlined():
    return plain_inlined_value() + 0.5


@numba.njit(cache=True)
def plain_through_compiled():
    return plain_compiled_value() + 0.5
"""

PROBE = """\
import json
from cachedemo import caller

out = {}
for name in ("through_inlined", "through_compiled", "plain_through_inlined",
             "plain_through_compiled"):
    function = getattr(caller, name)
    value = function()
    out[name] = [value, sum(function.stats.cache_hits.values()),
                 sum(function.stats.cache_misses.values())]
print(json.dumps(out))
"""


def _write_package(root: Path) -> Path:
    package = root / "cachedemo"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "callee.py").write_text(CALLEE)
    (package / "caller.py").write_text(CALLER)
    (root / "probe.py").write_text(PROBE)
    return package


def _probe(root: Path) -> dict[str, list[float]]:
    """Run the probe in a fresh interpreter: each function's value, cache hits, misses."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    src = str(Path(compilation.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([str(root), src])
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # an edit within a second must not hit a stale .pyc
    done = subprocess.run(
        [sys.executable, str(root / "probe.py")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    result: dict[str, list[float]] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.slow  # compiles in fresh processes (~8 s)
@pytest.mark.skipif(not compilation.SOURCE_KEYED_CACHE, reason="numba lacks the internals")
def test_an_edit_to_an_inlined_or_called_module_recompiles_its_callers(tmp_path: Path) -> None:
    package = _write_package(tmp_path)

    first = _probe(tmp_path)
    assert {name: row[0] for name, row in first.items()} == {
        "through_inlined": 1.5,
        "through_compiled": 10.5,
        "plain_through_inlined": 1.5,
        "plain_through_compiled": 10.5,
    }
    assert all(row[1] == 0 and row[2] == 1 for row in first.values())  # compiled, no cache

    callee = package / "callee.py"
    callee.write_text(CALLEE.replace("return 1.0", "return 2.0").replace("10.0", "20.0"))
    second = _probe(tmp_path)
    # The source-keyed cache sees the callee's edit: both callers recompile.
    assert second["through_inlined"] == [2.5, 0, 1]
    assert second["through_compiled"] == [20.5, 0, 1]
    # numba's own cache (keyed on the caller's file alone) serves the stale machine code:
    # this is what the compile module exists to prevent.
    assert second["plain_through_inlined"] == [1.5, 1, 0]
    assert second["plain_through_compiled"] == [10.5, 1, 0]

    third = _probe(tmp_path)  # nothing changed: everything loads from the cache
    assert third["through_inlined"] == [2.5, 1, 0]
    assert third["through_compiled"] == [20.5, 1, 0]


def test_the_closure_follows_package_imports_only(tmp_path: Path) -> None:
    """``caller`` reaches ``callee`` (a relative, parenthesised import) but not the package's
    ``__init__`` (it imports a module of it, not a name), nor modules of other packages."""
    _write_package(tmp_path)
    sys.path.insert(0, str(tmp_path))
    try:
        import cachedemo  # noqa: F401 - source_closure finds the package's folder through it

        closure = compilation.source_closure("cachedemo.caller")
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("cachedemo", None)
    assert sorted(closure) == ["cachedemo.callee", "cachedemo.caller"]


def test_the_package_kernels_are_keyed_on_what_they_import() -> None:
    search = compilation.source_closure("waypoint_mpc.planning.search")
    assert {
        "waypoint_mpc.planning.search",
        "waypoint_mpc.planning.kernels",
        "waypoint_mpc.compilation",
    } <= set(search)
    assert "waypoint_mpc.cli" not in search
    assert "waypoint_mpc.planning" not in search  # a submodule import, not the __init__
    path = compilation.source_closure("waypoint_mpc.evaluation.path_kernels")
    assert "waypoint_mpc.world.polytope_kernels" in path


def test_the_numba_internals_the_cache_relies_on_are_there() -> None:
    """Pins numba's behaviour this module uses: the dispatcher's cache slot holds a
    ``FunctionCache`` whose index carries the locator's source stamp (so a new digest
    makes numba ignore the old index); a numba upgrade that breaks it fails here."""
    from numba.core import caching
    from numba.core.dispatcher import Dispatcher

    from waypoint_mpc.planning import kernels

    assert compilation.SOURCE_KEYED_CACHE
    function = kernels.segment_hit
    assert isinstance(function, Dispatcher)
    cache = function._cache
    assert isinstance(cache, caching.FunctionCache)
    assert cache._impl.locator.get_source_stamp() == compilation.source_digest(
        "waypoint_mpc.planning.kernels"
    )
    assert cache._cache_file._source_stamp == compilation.source_digest(
        "waypoint_mpc.planning.kernels"
    )
    # The default location: __pycache__ beside the source (no NUMBA_CACHE_DIR in CI).
    if not os.environ.get("NUMBA_CACHE_DIR"):
        assert Path(cache.cache_path) == Path(kernels.__file__).parent / "__pycache__"


def test_the_digest_is_computed_once_per_module() -> None:
    compilation.source_digest("waypoint_mpc.planning.kernels")
    before = compilation.source_digest.cache_info().hits
    compilation.source_digest("waypoint_mpc.planning.kernels")
    assert compilation.source_digest.cache_info().hits == before + 1


def test_a_module_without_a_package_is_keyed_on_its_own_file(tmp_path: Path) -> None:
    (tmp_path / "lonely_module.py").write_text("X = 1\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import lonely_module  # noqa: F401 - source_digest finds the file through it

        assert compilation.source_closure("lonely_module") == {}
        before = compilation.source_digest("lonely_module")
        (tmp_path / "lonely_module.py").write_text("X = 2\n")
        compilation.source_digest.cache_clear()
        after = compilation.source_digest("lonely_module")
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("lonely_module", None)
    assert len(before) == 64
    assert after != before


def _parsed_imports(path: Path, module: str, root: Path) -> set[str]:
    """The package modules ``path`` imports, by Python's own parser (the independent answer
    to the text scan of ``compilation``)."""
    import ast

    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("waypoint_mpc"))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            if base.partition(".")[0] != "waypoint_mpc":
                continue
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                out.add(submodule if compilation._module_file(root, submodule) else base)
    return out


def test_the_import_scan_finds_every_import_the_parser_finds() -> None:
    import waypoint_mpc

    root = Path(waypoint_mpc.__path__[0])
    missed = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        module = ".".join(parts)
        scanned = compilation._imports(
            path.read_text(encoding="utf-8"), module, path.name == "__init__.py", root
        )
        parsed = _parsed_imports(path, module, root)
        if not parsed <= scanned:
            missed[module] = parsed - scanned
    assert missed == {}

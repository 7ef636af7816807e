"""The one place the package's hot code is compiled (numba), with typed decorators.

Every compiled function is nopython, ``nogil=True`` (threads may fly several vehicles at
once) and cached on disk; ``fastmath`` stays off (results stay IEEE exact).
:func:`compiled` compiles a function; :func:`inlined` also inlines it into its compiled
callers (numba ``inline="always"``).

**A cache that sees every source it depends on.** numba keys a function's disk cache on its
own file only: a compiled caller keeps the machine code of what it inlined or called from
another module after that module changes (numba calls into other dispatchers are linked into
the caller). Here the key (the cache index's *source stamp*) is instead a digest of the
function's module, of every module of the same top-level package that it imports,
transitively (read from the import statements of the source text, so nothing is imported),
and of this file (the compile options). So an edit anywhere a compiled function can reach
recompiles it in the next process, and code can live where the design puts it.

Why the import closure rather than the whole package: an edit to a module that no compiled
code imports (the CLI, the reports, a docstring of the planner's Python side) does not
recompile every kernel. It covers everything compiled code can see: a compiled function
reaches other code only through its module's globals, which its imports bind (numba freezes
global constants, so a constant imported from a module without compiled code counts too).
A package's ``__init__`` counts only when a name is imported from it (``from pkg import
name``), not when a submodule is (``from pkg import module``). Over-including is harmless
(one extra compile).

The digest of a module is computed once per process (the first time one of its functions is
decorated) and shared by every function of that module; each file is read and scanned
once: about 8 ms for all the package's compiled modules, within the noise of their import.
An edit made while a process runs is seen by the next process (as numba's own stamp).
The cache stays where numba puts it (``__pycache__`` beside the sources, or
``NUMBA_CACHE_DIR``). This uses numba internals (``numba.core.caching``'s
locators and ``FunctionCache``, the dispatcher's ``_cache`` slot, as
``Dispatcher.enable_caching`` sets it), kept to this module and pinned by
``tests/test_compilation.py``; where they are missing, :data:`SOURCE_KEYED_CACHE` is False
and functions compile without a disk cache (never a cache that can go stale).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba.core import caching as _caching
    from numba.core.dispatcher import Dispatcher as _Dispatcher

    _LOCATOR_BASES: tuple[type[Any], ...] = (
        _caching.UserProvidedCacheLocator,
        _caching.InTreeCacheLocator,
        _caching.UserWideCacheLocator,
    )
    _FUNCTION_CACHE: type[Any] | None = _caching.FunctionCache
    _RESULT_IMPL: type[Any] | None = _caching.CompileResultCacheImpl
except (ImportError, AttributeError):  # pragma: no cover - a numba without these internals
    _LOCATOR_BASES = ()
    _FUNCTION_CACHE = None
    _RESULT_IMPL = None

_IMPORT_LINE = re.compile(
    r"\n[ \t]*(?:from[ \t]+(?P<base>\.*[\w.]*)[ \t]+import[ \t]+"
    r"(?P<names>\([^)]*\)|[^\n]*)|import[ \t]+(?P<modules>[^\n]*))"
)
"""An ``import a.b, c`` or ``from a.b import (x, y)`` statement (anywhere: inside functions
and ``TYPE_CHECKING`` blocks too, which only over-includes)."""


def _module_file(root: Path, name: str) -> Path | None:
    """The source of module ``name`` (dotted, its first part the package at ``root``)."""
    base = root.joinpath(*name.split(".")[1:])
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(source: str, module: str, is_package: bool, root: Path) -> set[str]:
    """The modules of ``module``'s package (at ``root``) that ``source`` imports, dotted:
    ``import pkg.a`` and ``from pkg import a`` name module ``pkg.a``; ``from pkg import
    name`` (not a module) names ``pkg``."""
    top = module.partition(".")[0]
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    # Lines start after a newline: a pattern that starts with one is searched fast.
    for match in _IMPORT_LINE.finditer("\n" + source):
        if match["modules"] is not None:
            for item in match["modules"].split("#")[0].split(","):
                words = item.split()
                if words:
                    out.add(words[0])
            continue
        base = match["base"]
        dots = len(base) - len(base.lstrip("."))
        if dots:  # relative: ``.`` is this package, each further dot one package up
            anchor = package.split(".")[: len(package.split(".")) - dots + 1]
            base = ".".join([*anchor, *([base[dots:]] if base[dots:] else [])])
        if base.partition(".")[0] != top:
            continue
        for line in match["names"].strip("()").splitlines():
            for item in line.split("#")[0].split(","):
                words = item.split()
                if not words:
                    continue
                submodule = f"{base}.{words[0]}"
                out.add(submodule if _module_file(root, submodule) is not None else base)
    return {name for name in out if name.partition(".")[0] == top}


@functools.cache
def _source(root: Path, name: str) -> tuple[Path, bytes, frozenset[str]] | None:
    """Module ``name``'s file, its bytes and the package modules it imports (read once per
    process), or None if it has no file under ``root``."""
    path = _module_file(root, name)
    if path is None:
        return None
    data = path.read_bytes()
    imported = _imports(data.decode("utf-8"), name, path.name == "__init__.py", root)
    return path, data, frozenset(imported)


def _closure_sources(module: str) -> dict[str, tuple[Path, bytes, frozenset[str]]]:
    top = module.partition(".")[0]
    roots = list(getattr(sys.modules.get(top), "__path__", ()))
    if not roots:
        return {}
    root = Path(roots[0])
    closure: dict[str, tuple[Path, bytes, frozenset[str]]] = {}
    pending = [module]
    while pending:
        name = pending.pop()
        found = None if name in closure else _source(root, name)
        if found is not None:
            closure[name] = found
            pending.extend(found[2])
    return closure


def source_closure(module: str) -> dict[str, Path]:
    """``module`` and the modules of its top-level package it imports, transitively (module
    docstring), with their files; empty for a module outside a package."""
    return {name: found[0] for name, found in _closure_sources(module).items()}


@functools.cache
def source_digest(module: str) -> str:
    """The digest (sha256, hex) of the sources of :func:`source_closure` (``module``'s own
    file for a module outside a package) and of this file: the cache key of ``module``'s
    compiled functions (module docstring). Computed once per module and process (each file
    read once)."""
    hasher = hashlib.sha256(_own_source())
    sources = {name: found[1] for name, found in _closure_sources(module).items()}
    if not sources:
        own = getattr(sys.modules.get(module), "__file__", None)
        sources = {module: Path(own).read_bytes()} if own else {}
    for name in sorted(sources):
        hasher.update(f"\0{name}\0".encode())
        hasher.update(sources[name])
    return hasher.hexdigest()


@functools.cache
def _own_source() -> bytes:
    return Path(__file__).read_bytes()


def _source_keyed(locator: type[Any]) -> type[Any]:
    """``locator`` (a numba cache locator) with :func:`source_digest` as its source stamp."""

    def initialise(self: Any, py_func: Callable[..., Any], py_file: str) -> None:
        locator.__init__(self, py_func, py_file)
        self._module_name = py_func.__module__

    def get_source_stamp(self: Any) -> str:
        return source_digest(self._module_name)

    namespace = {"__init__": initialise, "get_source_stamp": get_source_stamp}
    return type(f"SourceKeyed{locator.__name__}", (locator,), namespace)


if _FUNCTION_CACHE is not None and _RESULT_IMPL is not None:
    _IMPL = type(
        "SourceKeyedCacheImpl",
        (_RESULT_IMPL,),
        {"_locator_classes": [_source_keyed(base) for base in _LOCATOR_BASES]},
    )
    _CACHE: type[Any] | None = type("SourceKeyedCache", (_FUNCTION_CACHE,), {"_impl_class": _IMPL})
else:  # pragma: no cover - a numba without these internals
    _CACHE = None

SOURCE_KEYED_CACHE = _CACHE is not None
"""Are compiled functions cached on disk, keyed on :func:`source_digest`? (False only on a
numba without the internals this module uses: then nothing is cached on disk.)"""


def _compile(function: F, **options: Any) -> F:
    dispatcher = numba.njit(nogil=True, **options)(function)
    if _CACHE is not None and isinstance(dispatcher, _Dispatcher):
        # What Dispatcher.enable_caching does, with the source-keyed cache; without a
        # writable cache location (numba raises), compile in each process.
        with contextlib.suppress(RuntimeError):
            cast(Any, dispatcher)._cache = _CACHE(dispatcher.py_func)
    return cast(F, dispatcher)


def compiled(function: F) -> F:
    """Compile ``function`` in nopython mode, ``nogil=True``, cached on disk keyed on the
    sources it can reach (module docstring)."""
    return _compile(function)


def inlined(function: F) -> F:
    """As :func:`compiled`, and inlined into its compiled callers (numba ``inline="always"``):
    for small helpers of hot loops."""
    return _compile(function, inline="always")

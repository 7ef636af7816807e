"""Reading scenario text within limits: a regular file of at most 16 MiB, UTF-8, and YAML
under a budget of aliases and depth (PyYAML, or libyaml for long documents), every failure a
:class:`ScenarioError` naming the field (never a traceback)."""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any

import yaml

from waypoint_mpc.errors import short_text
from waypoint_mpc.scenarios.problems import ScenarioError

MAX_FILE_BYTES = 16 * 1024 * 1024
"""A scenario file is read only if it holds at most this many bytes (16 MiB)."""
MAX_ALIASES = 100
"""YAML aliases (``*name``) a document may use."""
MAX_ALIAS_NODES = 100_000
"""YAML nodes the aliases of a document may expand to, together (their targets' sizes)."""
MAX_DEPTH = 64
"""Nesting depth of YAML collections (a scenario needs 5)."""
FAST_YAML_CHARS = 64 * 1024
"""Documents longer than this are scanned and parsed by libyaml (when PyYAML has it): five
times faster than PyYAML's own scanner, under the same budget (:class:`_FastBoundedLoader`)."""


class _Budget(yaml.composer.Composer):
    """PyYAML's Python composer under a budget: at most :data:`MAX_ALIASES` aliases,
    expanding to at most :data:`MAX_ALIAS_NODES` nodes together, no recursive alias, at
    most :data:`MAX_DEPTH` levels. Aliases share their target in the composed graph; it is
    the consumers (validation, copies, messages) that would expand a "billion laughs"
    document, so the budget is counted here, on the graph, before anything expands it. A
    loader puts it before its parser (which gives the events) and calls
    :meth:`_start_budget` once built."""

    def _start_budget(self) -> None:
        self._aliases = 0
        self._alias_nodes = 0
        self._depth = 0
        self._sizes: dict[int, int] = {}

    def _size(self, node: yaml.Node) -> int:
        key = id(node)
        if key not in self._sizes:
            if isinstance(node, yaml.SequenceNode):
                self._sizes[key] = 1 + sum(self._size(child) for child in node.value)
            elif isinstance(node, yaml.MappingNode):
                self._sizes[key] = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
            else:
                self._sizes[key] = 1
        return self._sizes[key]

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        events: Any = self  # the parser's events, Python's or libyaml's
        if events.check_event(yaml.AliasEvent):
            event = events.peek_event()
            target = self.anchors.get(event.anchor) if event.anchor is not None else None
            if target is not None:
                mark = event.start_mark
                # A collection gets its end mark once composed: without one, the alias
                # is inside its own target.
                if target.end_mark is None:
                    raise yaml.composer.ComposerError(
                        None, None, f"alias *{event.anchor} refers to itself", mark
                    )
                self._aliases += 1
                self._alias_nodes += self._size(target)
                if self._aliases > MAX_ALIASES or self._alias_nodes > MAX_ALIAS_NODES:
                    raise yaml.composer.ComposerError(
                        None,
                        None,
                        f"too many YAML aliases: a scenario may use {MAX_ALIASES} aliases "
                        f"expanding to {MAX_ALIAS_NODES} nodes in all",
                        mark,
                    )
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                event = events.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, f"nested more than {MAX_DEPTH} levels deep", event.start_mark
                )
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        return node


class _BoundedLoader(_Budget, yaml.SafeLoader):
    """``yaml.SafeLoader`` (PyYAML's Python scanner and parser) under :class:`_Budget`: the
    reference loader, used for every document up to :data:`FAST_YAML_CHARS`."""

    def __init__(self, stream: str) -> None:
        yaml.SafeLoader.__init__(self, stream)
        self._start_budget()


_FastBoundedLoader: Any = None
"""libyaml's loader under the budget, or None where PyYAML was built without libyaml."""
if getattr(yaml, "__with_libyaml__", False):
    from yaml._yaml import CParser
    from yaml.constructor import SafeConstructor
    from yaml.resolver import Resolver

    class _CBoundedLoader(_Budget, CParser, SafeConstructor, Resolver):
        """libyaml's scanner and parser (``CParser``, for the events) under
        :class:`_Budget` (PyYAML's Python composer), so the budget, its messages and the
        data are those of :class:`_BoundedLoader`, about five times faster; its marks
        name no line snippet. libyaml's parser keeps its state on the heap and stops at
        1000 levels, so a deep document never recurses in C: the composer refuses it at
        :data:`MAX_DEPTH`."""

        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)  # UnicodeEncodeError: a lone surrogate
            _Budget.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)
            self._start_budget()

    _FastBoundedLoader = _CBoundedLoader


def safe_load(text: str, source: str, field: str = "(file)", fast: bool | None = None) -> Any:
    """``yaml.safe_load`` within the budget of :class:`_Budget`; every failure is a
    :class:`ScenarioError` naming ``field`` (never a traceback). ``fast``: read with
    libyaml (:class:`_FastBoundedLoader`), or not; None: for texts over
    :data:`FAST_YAML_CHARS`, where PyYAML has libyaml."""
    if fast is None:
        fast = len(text) > FAST_YAML_CHARS
    loader: Any = None
    try:
        try:
            # Either reads (and checks) the first characters already.
            loader = _FastBoundedLoader(text) if fast and _FastBoundedLoader else None
        except UnicodeEncodeError:  # a lone surrogate (from a --set): PyYAML's reader says
            loader = None
        if loader is None:
            loader = _BoundedLoader(text)
            loader.name = source  # marks read "in <source>, line 3, column 5"
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        reason = "not valid YAML: " + str(exc).replace('"<unicode string>"', repr(source))
    except (ValueError, OverflowError) as exc:  # e.g. a date 2024-13-45, a 5000-digit int
        reason = f"not valid YAML: a value cannot be read ({short_text(str(exc))})"
    except RecursionError:
        reason = "not valid YAML: nested too deeply"
    finally:
        if loader is not None:
            loader.dispose()
    raise ScenarioError([(field, source if field == "(file)" else text, reason)], source)


def file_size_problem(path: Path, limit: int, kind: str) -> str | None:
    """Why ``path`` cannot be read as ``kind`` of file (``"a scenario file"``) of at most
    ``limit`` bytes, or None: not found, a directory, not a regular file (a pipe would
    block), too large, not readable."""
    try:
        info = path.stat()
    except FileNotFoundError:
        return "file not found"
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    except ValueError as exc:  # a name the file system cannot encode (a lone surrogate)
        return f"cannot be read: {exc}"
    if stat.S_ISDIR(info.st_mode):
        return f"is a directory, not {kind}"
    if not stat.S_ISREG(info.st_mode):
        return "is not a regular file (a pipe, socket or device)"
    if info.st_size > limit:
        return (
            f"is {info.st_size} bytes; {kind} may hold at most {limit} bytes ({mebibytes(limit)})"
        )
    return None


def mebibytes(size: int) -> str:
    return f"{size // (1024 * 1024)} MiB" if size < 1024**3 else f"{size // 1024**3} GiB"


def read_text_file(path: Path, what: str = "scenario", kind: str = "a scenario file") -> str:
    """The text of a regular file of at most :data:`MAX_FILE_BYTES`, decoded as UTF-8 (a
    leading byte-order mark is dropped); anything else is a :class:`ScenarioError` naming
    the file (as the field ``what``, a ``kind`` of file): not found, a directory, not a
    regular file (a FIFO or a device would block or never end), too large, unreadable, or
    not UTF-8 (with the byte offset)."""
    label = str(path)

    def refuse(reason: str) -> ScenarioError:
        return ScenarioError([(what, label, reason)], label)

    problem = file_size_problem(path, MAX_FILE_BYTES, kind)
    if problem is not None:
        raise refuse(problem)
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise refuse(f"cannot be read: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise refuse(f"holds more than {MAX_FILE_BYTES} bytes (16 MiB)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise refuse(
            f"is not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start} (line "
            f"{line}) cannot be decoded; save the file as UTF-8"
        ) from None
    return text.removeprefix("\ufeff")

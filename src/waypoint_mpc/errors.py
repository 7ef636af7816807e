"""One exception hierarchy for the whole package.

Every error raised on purpose by waypoint_mpc derives from :class:`WaypointMPCError`, so a
caller can catch the package's errors without catching programming bugs. Input errors also
derive from :class:`ValueError`, as python-control does, so generic handlers still work.

Messages echo the offending value through :func:`short_repr`, which never writes more than
:data:`ECHO_LIMIT` characters of it (a 5 MB value becomes 200 characters and its size), and
never expands more of a nested value than it prints.
"""

from __future__ import annotations

from collections.abc import Iterator

ECHO_LIMIT = 200
"""[characters] the most of a value an error message echoes."""

_COUNT_LIMIT = 100_000
"""[characters] how far past :data:`ECHO_LIMIT` a value's length is counted for the
``... (N chars)`` note; longer values say ``(over 100000 chars)``."""

_DEPTH_LIMIT = 50


def _atom(value: object) -> str:
    try:
        return repr(value)
    except ValueError:  # an int too long for decimal conversion (Python's 4300 digits)
        if isinstance(value, int):
            return f"<an integer of {value.bit_length()} bits>"
        return f"<{type(value).__name__}>"


def _pieces(value: object, depth: int, seen: set[int]) -> Iterator[str]:
    """``repr(value)`` in pieces, lazily: a consumer that stops early expands nothing more.
    Equal to ``repr`` for lists, tuples and dicts of ordinary values."""
    if isinstance(value, list | tuple | dict):
        if id(value) in seen or depth > _DEPTH_LIMIT:
            yield (
                "[...]"
                if isinstance(value, list)
                else "{...}"
                if isinstance(value, dict)
                else "(...)"
            )
            return
        seen.add(id(value))
        if isinstance(value, dict):
            yield "{"
            for i, (k, v) in enumerate(value.items()):
                if i:
                    yield ", "
                yield from _pieces(k, depth + 1, seen)
                yield ": "
                yield from _pieces(v, depth + 1, seen)
            yield "}"
        else:
            opening, closing = ("[", "]") if isinstance(value, list) else ("(", ")")
            yield opening
            for i, item in enumerate(value):
                if i:
                    yield ", "
                yield from _pieces(item, depth + 1, seen)
            if isinstance(value, tuple) and len(value) == 1:
                yield ","
            yield closing
        seen.discard(id(value))
        return
    yield _atom(value)


def short_repr(value: object, limit: int = ECHO_LIMIT) -> str:
    """``repr(value)``, cut to ``limit`` characters with ``... (N chars)`` when longer."""
    if isinstance(value, str) and len(value) > limit:
        text = repr(value)
        return f"{text[:limit]}... ({len(text)} chars)"
    kept: list[str] = []
    size = 0
    for piece in _pieces(value, 0, set()):
        if size <= limit:
            kept.append(piece)
        size += len(piece)
        if size > limit + _COUNT_LIMIT:
            return f"{''.join(kept)[:limit]}... (over {limit + _COUNT_LIMIT} chars)"
    text = "".join(kept)
    return text if size <= limit else f"{text[:limit]}... ({size} chars)"


def short_text(text: str, limit: int = ECHO_LIMIT) -> str:
    """``text`` itself, cut to ``limit`` characters with ``... (N chars)`` when longer."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} chars)"


class WaypointMPCError(Exception):
    """Base class of every error the package raises on purpose."""


class ConfigError(WaypointMPCError, ValueError):
    """A parameter, scenario field or command-line override is invalid.

    The message names the field, the offending value (cut by :func:`short_repr`) and how
    to fix it.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{short_text(field)} = {short_repr(value)}: {short_text(reason, 2000)}")


class GeometryError(ConfigError):
    """A polytope (obstacle) is malformed: empty, unbounded, without interior, non-finite."""


class SolverError(WaypointMPCError, RuntimeError):
    """A QP backend failed in a way the controller cannot recover from by itself."""


def exception_chain(exc: BaseException) -> Iterator[BaseException]:
    """``exc`` and what caused it, outermost first (``__cause__``, else ``__context__``):
    how a signal handler's exception is found inside the SystemError numba and C
    extensions wrap it in (``cli``'s signal handling, ``guidance.daqp_calls``)."""
    seen: BaseException | None = exc
    while seen is not None:
        yield seen
        seen = seen.__cause__ or seen.__context__

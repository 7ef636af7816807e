"""What is wrong with a scenario: :class:`ScenarioError` lists every problem as (field path,
value, reason), with field paths in the form ``--set`` accepts."""

from __future__ import annotations

import re

from pydantic import (
    ValidationError,
)

from waypoint_mpc.errors import ConfigError, short_repr, short_text


class _Missing:
    """The value of a required field that is not given (instead of echoing its section)."""

    def __repr__(self) -> str:
        return "(not given)"


MISSING = _Missing()

MAX_PROBLEMS_SHOWN = 100
"""A ScenarioError's message lists this many problems, then counts the rest."""


class ScenarioError(ConfigError):
    """A scenario file or override is invalid; ``problems`` lists (field path, value, reason).

    The message lists every problem (up to :data:`MAX_PROBLEMS_SHOWN`), each value cut by
    :func:`short_repr`.
    """

    def __init__(self, problems: list[tuple[str, object, str]], source: str = "scenario") -> None:
        self.problems = problems
        self.source = source
        lines = [
            f"  {short_text(path)} = {short_repr(value)}: {short_text(reason, 2000)}"
            for path, value, reason in problems[:MAX_PROBLEMS_SHOWN]
        ]
        if len(problems) > MAX_PROBLEMS_SHOWN:
            lines.append(f"  ... and {len(problems) - MAX_PROBLEMS_SHOWN} more problems")
        Exception.__init__(self, f"{short_text(source)} is invalid:\n" + "\n".join(lines))
        self.field = problems[0][0] if problems else ""
        self.value = problems[0][1] if problems else None
        self.reason = problems[0][2] if problems else ""


def dotted_path(path: str) -> str:
    """``a.b[2]`` -> ``a.b.2``: field paths in the form ``--set`` accepts."""
    return re.sub(r"\[(\d+)\]", r".\1", path)


def validation_problems(error: ValidationError) -> list[tuple[str, object, str]]:
    out: list[tuple[str, object, str]] = []
    for item in error.errors():
        path = ".".join(str(p) for p in item["loc"]) or "(top level)"
        # A missing field's "input" is its whole section: say it is missing instead.
        value = item.get("input")
        if item["type"] == "missing" and isinstance(value, dict):
            value = MISSING
        out.append((path, value, item["msg"]))
    return out

"""One exception hierarchy for the whole package.

Every error raised on purpose by waypoint_mpc derives from :class:`WaypointMPCError`, so a
caller can catch the package's errors without catching programming bugs. Input errors also
derive from :class:`ValueError`, as python-control does, so generic handlers still work.
"""

from __future__ import annotations


class WaypointMPCError(Exception):
    """Base class of every error the package raises on purpose."""


class ConfigError(WaypointMPCError, ValueError):
    """A parameter, scenario field or command-line override is invalid.

    The message names the field, the offending value and how to fix it.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")


class GeometryError(ConfigError):
    """A polytope (obstacle) is malformed: empty, unbounded, without interior, non-finite."""


class SolverError(WaypointMPCError, RuntimeError):
    """A QP backend failed in a way the controller cannot recover from by itself."""

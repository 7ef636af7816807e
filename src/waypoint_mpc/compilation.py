"""The one place the package's hot code is compiled (numba), with typed decorators.

Every compiled function is nopython, ``nogil=True`` (threads may fly several vehicles at
once) and cached on disk; ``fastmath`` stays off (results stay IEEE exact).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def compiled(function: F) -> F:
    """Compile ``function`` in nopython mode, cached, ``nogil=True``."""
    return cast(F, numba.njit(cache=True, nogil=True)(function))


def inlined(function: F) -> F:
    """As :func:`compiled`, and inlined into its compiled callers (numba ``inline="always"``)."""
    return cast(F, numba.njit(cache=True, nogil=True, inline="always")(function))

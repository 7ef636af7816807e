"""The one place the quadrotor's hot code is compiled (numba), with a typed decorator.

Every compiled function uses ``cache=True`` (machine code is stored beside the sources in
``__pycache__`` and reused by later processes) and ``nogil=True`` (threads may fly several
vehicles at once). ``fastmath`` stays off: it changes results in the last bits and buys
little here.

Numba only invalidates a cached function when *its own* source file changes, not when a
function it calls (in another module) does. ``tests/test_quadrotor_plant.py`` therefore
compares the compiled segment loop with a loop over the separately compiled pieces; after
editing ``dynamics.py``, ``mixer.py`` or ``attitude_control.py`` by hand, delete the
``*.nbi``/``*.nbc`` files under ``__pycache__`` if that test fails.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def compiled(function: F) -> F:
    """Compile ``function`` in nopython mode with ``cache=True, nogil=True``."""
    return cast(F, numba.njit(cache=True, nogil=True)(function))

"""DAQP's own C solver called from compiled code: warm-started workspaces a compiled step can
solve in without Python (docs/method.md §3, "One compiled call per step").

The ``daqp`` wheel's extension module exports DAQP's C functions. A workspace is set up by
the Python binding itself (``daqp.Model.setup``, then its ``settings``), exactly as the
readable path (``solver``) does, on buffers this module owns (the binding keeps pointers
to the arrays it is given when they are contiguous float64, so the problem it hands DAQP
points into them). Each solve then only writes the buffers and calls, from compiled code,
what ``Model.update`` and ``Model.solve`` call: ``daqp_update_ldp(mask, work, problem)``
(mask 4 | 8: the linear term and the bounds; | 2 when the rows changed; 16 with a zeroed
sense to forget the working set after a failure) and ``daqp_solve(result, work)``. The
answers are therefore DAQP's, bit for bit (``tests/test_compiled_step.py`` compares them
with the binding's on warm-started sequences).

Two layouts are read off the binding (daqp 0.11): a ``daqp.Model`` holds its workspace
pointer right after the object header and its ``DAQPProblem`` right after that (16 and 24
bytes in), and ``DAQPResult`` is ``[x*, lam*, fval, soft_slack, exitflag (int), iter (int),
nodes, solve_time, setup_time]``. :func:`check_layout` verifies both at load (the problem's
sizes and pointers, a solve against ``daqp.solve``); where it fails, :data:`AVAILABLE` is
False and the controller keeps the readable path.

A stage keeps up to ``capacity`` workspaces, one per key, the least recently used
replaced, as ``solver._Stage`` and ``solver._RowWorkspaces`` do: a key is a short integer
sequence (the general faces' ``(obstacle, face)`` pairs, or a row count), looked up in
compiled code; a miss returns to Python, which sets one up (:meth:`DaqpStage.set_up`).
"""

from __future__ import annotations

import ctypes
import importlib.util
from typing import Any

import numba.core.types
import numba.experimental.structref
import numpy as np
from llvmlite import ir  # type: ignore[import-untyped]
from numba.extending import intrinsic
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.errors import exception_chain

types: Any = numba.core.types
structref: Any = numba.experimental.structref

FloatArray = NDArray[np.float64]

UPDATE_M, UPDATE_V, UPDATE_D, UPDATE_SENSE = 2, 4, 8, 16
"""``daqp_update_ldp``'s mask bits (the rows, the linear term, the bounds, the sense)."""

_WORK_OFFSET, _PROBLEM_OFFSET = 16, 24
"""Bytes from a ``daqp.Model`` object's address to its workspace pointer and problem."""

EXITFLAG_SLOT, ITERATIONS_SLOT = 8, 9
"""Slots of ``DAQPResult``'s exit flag and iteration count as int32 (bytes 32 and 36)."""

CLOCK_MONOTONIC = 1
"""Linux's clock id for ``clock_gettime`` (the clock of ``time.perf_counter``)."""

# Slots of a stage's per-workspace integers (``sizes``).
ROWS, FRESH, SEEN, STAMP = range(4)
NO_ROWS_ID = -1
"""``rows_id`` of a workspace that never took avoidance rows (the readable path's None)."""


def _library() -> tuple[Any, Any] | None:
    spec = importlib.util.find_spec("daqp")
    if spec is None or spec.origin is None:
        return None
    try:
        return ctypes.CDLL(spec.origin), ctypes.CDLL(None)
    except OSError:
        return None


def _address(lib: Any, name: str) -> int:
    return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0)


_LIBS = _library()
FUNCTIONS = np.zeros(3, dtype=np.int64)
"""Addresses of ``daqp_update_ldp``, ``daqp_solve`` and libc's ``clock_gettime``."""
if _LIBS is not None:
    try:
        FUNCTIONS[:] = [
            _address(_LIBS[0], "daqp_update_ldp"),
            _address(_LIBS[0], "daqp_solve"),
            _address(_LIBS[1], "clock_gettime"),
        ]
    except AttributeError:
        FUNCTIONS[:] = 0


# --- calls by address -------------------------------------------------------------------

_I32 = ir.IntType(32)
_PTR = ir.IntType(8).as_pointer()


def _update_call(typingctx: Any, address: Any, mask: Any, work: Any, problem: Any) -> Any:
    """``int daqp_update_ldp(int mask, DAQPWorkspace*, DAQPProblem*)`` at ``address``."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_type = ir.FunctionType(_I32, [_I32, _PTR, _PTR])
        fn = builder.inttoptr(args[0], fn_type.as_pointer())
        return builder.call(
            fn,
            [
                builder.trunc(args[1], _I32),
                builder.inttoptr(args[2], _PTR),
                builder.inttoptr(args[3], _PTR),
            ],
        )

    return sig, codegen


_call_update: Any = intrinsic(_update_call)


def _two_call(typingctx: Any, address: Any, first: Any, second: Any) -> Any:
    """``int f(T1*, T2*)`` at ``address`` (``daqp_solve(result, work)``)."""
    sig = types.int32(types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_type = ir.FunctionType(_I32, [_PTR, _PTR])
        fn = builder.inttoptr(args[0], fn_type.as_pointer())
        return builder.call(fn, [builder.inttoptr(args[1], _PTR), builder.inttoptr(args[2], _PTR)])

    return sig, codegen


_call_two: Any = intrinsic(_two_call)


def _clock_call(typingctx: Any, address: Any, clock: Any, timespec: Any) -> Any:
    """``int clock_gettime(clockid_t, struct timespec*)`` at ``address``."""
    sig = types.int32(types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_type = ir.FunctionType(_I32, [_I32, _PTR])
        fn = builder.inttoptr(args[0], fn_type.as_pointer())
        return builder.call(fn, [builder.trunc(args[1], _I32), builder.inttoptr(args[2], _PTR)])

    return sig, codegen


_call_clock: Any = intrinsic(_clock_call)


@inlined
def monotonic_s(functions: np.ndarray, timespec: np.ndarray) -> float:
    """``time.perf_counter()``'s clock [s] (``timespec``: an int64 scratch pair)."""
    _call_clock(functions[2], CLOCK_MONOTONIC, timespec.ctypes.data)
    return timespec[0] + 1e-9 * timespec[1]


# --- a stage's workspaces -----------------------------------------------------------------

_F1, _F2, _F3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
_I1, _I2 = types.int64[::1], types.int64[:, ::1]
_J2 = types.int32[:, ::1]


@structref.register
class _StageArraysType(types.StructRef):  # type: ignore[misc]
    pass


class StageArrays(structref.StructRefProxy):  # type: ignore[misc]
    """The buffers of one stage's workspaces (slot ``i`` of each array is workspace ``i``'s):
    ``functions`` (:data:`FUNCTIONS`); ``spaces`` (cap, 2) the workspace and problem
    addresses; ``linear`` (cap, n), ``upper``, ``lower`` (cap, m_max), ``sense`` (cap,
    m_max) int32 (what the problem points to); ``x`` (cap, n) the answers; ``result`` (cap,
    8) int64 and ``result32`` its int32 view (``DAQPResult``); ``matrices`` (cap, mA_max, n)
    the rows; ``sizes`` (cap, 4) [rows m (bounds), fresh (set up, not solved yet), rows id
    seen, last use]; ``keys`` (cap, 1 + k_max) [length, key...]; ``layout`` [clock, fixed
    rows of the matrix, first and end column of the avoidance rows]; ``timespec`` (2,)."""

    __slots__ = ()


STAGE_ARRAYS = _StageArraysType(
    [
        ("functions", _I1),
        ("spaces", _I2),
        ("linear", _F2),
        ("upper", _F2),
        ("lower", _F2),
        ("sense", _J2),
        ("x", _F2),
        ("result", _I2),
        ("result32", _J2),
        ("matrices", _F3),
        ("sizes", _I2),
        ("keys", _I2),
        ("layout", _I1),
        ("timespec", _I1),
    ],
)
structref.define_boxing(_StageArraysType, StageArrays)


@compiled
def make_stage_arrays(
    functions: Any,
    spaces: Any,
    linear: Any,
    upper: Any,
    lower: Any,
    sense: Any,
    x: Any,
    result: Any,
    result32: Any,
    matrices: Any,
    sizes: Any,
    keys: Any,
    layout: Any,
    timespec: Any,
) -> StageArrays:
    record = structref.new(STAGE_ARRAYS)
    record.functions = functions
    record.spaces = spaces
    record.linear = linear
    record.upper = upper
    record.lower = lower
    record.sense = sense
    record.x = x
    record.result = result
    record.result32 = result32
    record.matrices = matrices
    record.sizes = sizes
    record.keys = keys
    record.layout = layout
    record.timespec = timespec
    return record


@inlined
def find_workspace(stage: Any, key: np.ndarray, key_length: int) -> int:
    """The slot holding ``key`` (marked as just used), or -1."""
    keys = stage.keys
    for slot in range(keys.shape[0]):
        if keys[slot, 0] != key_length:
            continue
        same = True
        for j in range(key_length):
            if keys[slot, 1 + j] != key[j]:
                same = False
                break
        if same:
            stage.layout[0] += 1
            stage.sizes[slot, STAMP] = stage.layout[0]
            return slot
    return -1


@inlined
def solve_in(
    stage: Any,
    slot: int,
    linear: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    rows: np.ndarray,
    n_rows: int,
    rows_id: int,
) -> tuple[int, int]:
    """Update workspace ``slot`` with this step's vectors (and ``rows``, the avoidance rows,
    when ``rows_id`` differs from those it holds) and solve: (exit flag, iterations); the
    answer is in ``stage.x[slot]``. As ``solver._Stage.solve`` / ``_RowWorkspaces.solve``:
    a workspace just set up solves as it is; a failed solve forgets its working set."""
    sizes, functions = stage.sizes, stage.functions
    m = sizes[slot, ROWS]
    for j in range(linear.shape[0]):
        stage.linear[slot, j] = linear[j]
    for i in range(m):
        stage.upper[slot, i] = upper[i]
        stage.lower[slot, i] = lower[i]
    work, problem = stage.spaces[slot, 0], stage.spaces[slot, 1]
    if sizes[slot, FRESH]:
        sizes[slot, FRESH] = 0
    else:
        mask = UPDATE_V | UPDATE_D
        if n_rows > 0 and sizes[slot, SEEN] != rows_id:
            fixed, start, stop = stage.layout[1], stage.layout[2], stage.layout[3]
            matrix = stage.matrices[slot]
            for r in range(n_rows):
                for j in range(start, stop):
                    matrix[fixed + r, j] = rows[r, j - start]
            sizes[slot, SEEN] = rows_id
            mask |= UPDATE_M
        _call_update(functions[0], mask, work, problem)
    _call_two(functions[1], stage.result[slot].ctypes.data, work)
    flag = int(stage.result32[slot, EXITFLAG_SLOT])
    iterations = int(stage.result32[slot, ITERATIONS_SLOT])
    if flag != 1:
        for i in range(m):
            stage.sense[slot, i] = 0
        _call_update(functions[0], UPDATE_SENSE, work, problem)
    return flag, iterations


class DaqpStage:
    """One stage's warm-started DAQP workspaces for compiled solves (module docstring).

    Args:
        hessian: the stage's Hessian (n, n).
        max_rows: the most bounds a workspace has (simple bounds included).
        max_matrix_rows: the most rows of its matrix (kept here only where ``row_columns``
            is not empty).
        max_key: the longest key.
        fixed_rows, row_columns: where :func:`solve_in` writes avoidance rows (a stage whose
            rows change; none by default).
        capacity: workspaces kept (as the readable path's).
    """

    def __init__(
        self,
        hessian: FloatArray,
        max_rows: int,
        max_matrix_rows: int,
        max_key: int,
        fixed_rows: int = 0,
        row_columns: tuple[int, int] = (0, 0),
        capacity: int = 8,
    ) -> None:
        import daqp

        self._daqp = daqp
        n = hessian.shape[0]
        self.hessian = np.ascontiguousarray(hessian, dtype=np.float64)
        self.models: list[Any] = [None] * capacity
        self.result = np.zeros((capacity, 8), dtype=np.int64)
        keys = np.zeros((capacity, 1 + max_key), dtype=np.int64)
        keys[:, 0] = -1  # empty slots match no key
        self.x = np.zeros((capacity, n))
        self.lam = np.zeros((capacity, max(max_rows, 1)))
        rows = max(max_rows, 1)
        self.spaces = np.zeros((capacity, 2), dtype=np.int64)
        self.linear = np.zeros((capacity, n))
        self.upper = np.zeros((capacity, rows))
        self.lower = np.zeros((capacity, rows))
        self.sense = np.zeros((capacity, rows), dtype=np.int32)
        # Only a stage whose rows change in a step (separating rows) keeps its workspaces'
        # matrices here, where the compiled solve writes them.
        self.writes_rows = row_columns[1] > row_columns[0]
        self.matrices = np.zeros((capacity, max_matrix_rows if self.writes_rows else 1, n))
        self.sizes = np.zeros((capacity, 4), dtype=np.int64)
        self.keys = keys
        self.layout = np.array([0, fixed_rows, *row_columns], dtype=np.int64)
        self.arrays = make_stage_arrays(
            FUNCTIONS,
            self.spaces,
            self.linear,
            self.upper,
            self.lower,
            self.sense,
            self.x,
            self.result,
            self.result.view(np.int32),
            self.matrices,
            self.sizes,
            keys,
            self.layout,
            np.zeros(2, dtype=np.int64),
        )

    def set_up(
        self,
        key: NDArray[np.int64],
        linear: FloatArray,
        matrix: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        rows_id: int = NO_ROWS_ID,
        fresh: bool = True,
    ) -> int:
        """Set a workspace up for ``key`` (the least recently used replaced) as the readable
        path does (``Model.setup``, then ``settings``), on this stage's buffers. ``fresh``:
        its next :func:`solve_in` solves what was set up, without updating (a set-up inside
        a step); else it updates first (a set-up ahead of the steps). Returns its slot."""
        from waypoint_mpc.guidance.solver import PRIMAL_TOLERANCE

        a = self
        sizes, keys = self.sizes, self.keys
        empty = np.flatnonzero(keys[:, 0] < 0)
        slot = int(empty[0]) if empty.size else int(np.argmin(sizes[:, STAMP]))
        m, rows = upper.shape[0], matrix.shape[0]
        a.linear[slot] = linear
        a.upper[slot, :m] = upper
        a.lower[slot, :m] = lower
        a.sense[slot] = 0
        if self.writes_rows:
            a.matrices[slot, :rows] = matrix
            matrix = a.matrices[slot, :rows]
        else:  # rows fixed per key: the model keeps its own copy alive
            matrix = np.array(matrix, dtype=np.float64, order="C")
        model = self._daqp.Model()
        model.setup(
            self.hessian,
            a.linear[slot],
            matrix,
            a.upper[slot, :m],
            a.lower[slot, :m],
            a.sense[slot, :m],
        )
        model.settings = {"primal_tol": PRIMAL_TOLERANCE}
        self.models[slot] = model  # keeps the workspace (and its buffers' users) alive
        base = id(model)
        work = ctypes.c_void_p.from_address(base + _WORK_OFFSET).value or 0
        a.spaces[slot] = (work, base + _PROBLEM_OFFSET)
        self.result[slot, 0] = self.x[slot].ctypes.data
        self.result[slot, 1] = self.lam[slot].ctypes.data
        a.layout[0] += 1
        sizes[slot] = (m, 1 if fresh else 0, rows_id, a.layout[0])
        keys[slot, 0] = key.shape[0]
        keys[slot, 1 : 1 + key.shape[0]] = key
        return slot


def check_layout() -> bool:
    """True if the binding's layouts are those this module reads (module docstring): a
    model's problem holds the sizes and the very buffers it was given, and a compiled solve
    in a :class:`DaqpStage` returns ``daqp.solve``'s answer on a small QP."""
    if _LIBS is None or not FUNCTIONS.all():
        return False
    try:
        H = np.array([[4.0, 1.0], [1.0, 3.0]])
        f = np.array([1.0, -2.0])
        A = np.array([[1.0, 1.0], [1.0, -1.0], [0.0, 1.0]])
        upper = np.array([0.5, 1.0, 0.4])
        lower = np.array([-1.0, -1.0, -np.inf])
        stage = DaqpStage(H, 3, 3, 1)
        slot = stage.set_up(np.zeros(1, dtype=np.int64), f, A, upper, lower)
        model = stage.models[slot]
        sizes = (ctypes.c_int * 3).from_address(id(model) + _PROBLEM_OFFSET)
        pointers = (ctypes.c_void_p * 6).from_address(id(model) + _PROBLEM_OFFSET + 16)
        a = stage
        if list(sizes) != [2, 3, 0] or pointers[1] != a.linear[slot].ctypes.data:
            return False
        if pointers[3] != a.upper[slot].ctypes.data or pointers[5] != a.sense[slot].ctypes.data:
            return False
        flag, _ = _solve_checked(stage.arrays, slot, f, upper, lower)
        x, _, expected_flag, _ = stage._daqp.solve(H, f, A, upper, lower)
        return flag == int(expected_flag) and bool(np.allclose(stage.x[slot], x, atol=1e-9))
    except Exception as exc:
        if raised_by_a_signal(exc):
            raise  # a SIGINT/SIGTERM during the check (it loads a kernel) is not a bad layout
        return False


def raised_by_a_signal(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, an exception that is not an ``Exception``: a
    signal handler's KeyboardInterrupt or the command's Terminated, which numba and
    C extensions wrap (a SystemError whose cause it is) when it surfaces inside them.
    Swallowing one would lose the signal: the command would fly on and never exit."""
    return any(not isinstance(seen, Exception) for seen in exception_chain(exc))


@compiled
def _solve_checked(
    stage: Any, slot: int, linear: np.ndarray, upper: np.ndarray, lower: np.ndarray
) -> tuple[int, int]:
    return solve_in(stage, slot, linear, upper, lower, np.zeros((0, 0)), 0, NO_ROWS_ID)


AVAILABLE = check_layout()
"""Whether compiled solves can be used (else the controller keeps the readable path)."""

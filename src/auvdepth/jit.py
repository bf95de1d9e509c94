"""Optional numba compilation of plain Python functions.

numba is an optional dependency (``auvdepth[fast]``). Functions marked :func:`jitable` stay
ordinary Python functions; when numba is installed they can also be called from compiled
code, so one definition serves the interpreted and the compiled path. :func:`compiled`
gives the compiled version of a driver (``None`` without numba). :func:`default_threads`
and :func:`one_blas_thread` are the threads the kernels run on.

numba's on-disk cache (``cache=True``) checks only the source file of the compiled driver,
not the files of the jitable functions it calls. Set ``NUMBA_CACHE_DIR`` to a fresh folder
(the test suite does) or delete the ``__pycache__/*.nb*`` files after editing a jitable
function in another module; ``AUVDEPTH_NUMBA_CACHE=0`` disables the cache.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "check_backend",
    "compiled",
    "default_threads",
    "jitable",
    "lane_columns",
    "lanes",
    "numba_available",
    "one_blas_thread",
    "python_only",
    "select",
]

F = TypeVar("F", bound=Callable[..., Any])

numba: Any
try:
    import numba
    from numba.extending import overload, register_jitable
except ImportError:  # pragma: no cover - exercised in the no-numba test environment
    numba = None


def numba_available() -> bool:
    """True if numba is installed (and not disabled by ``AUVDEPTH_NUMBA=0``)."""
    return numba is not None and os.environ.get("AUVDEPTH_NUMBA", "1") != "0"


def check_backend(backend: str, interpreted: str) -> str:
    """The backend to run: ``'numba'``, or ``interpreted`` (``'python'`` or ``'numpy'``).

    ``'auto'`` takes numba when it is installed; asking for ``'numba'`` without it is an
    :class:`~auvdepth.errors.InputError` naming the fix.
    """
    from auvdepth.errors import InputError

    if backend not in ("auto", "numba", interpreted):
        raise InputError(f"backend must be 'auto', 'numba' or {interpreted!r}, got {backend!r}")
    if backend == "numba" and not numba_available():
        raise InputError(
            f"backend 'numba' needs the numba package; install it or use {interpreted!r}"
        )
    return (
        "numba" if backend == "numba" or (backend == "auto" and numba_available()) else interpreted
    )


def default_threads() -> int:
    """The CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def one_blas_thread() -> Any:
    """A context in which BLAS runs on one thread (threadpoolctl, if installed): on small
    matrices BLAS threads only spin, up to 40 times slower on a loaded machine. The setting
    is process-wide: threads that each enter it run inside an outer one (then every exit
    restores one thread, and the outer exit the setting before)."""
    blas = _blas_controller()
    return contextlib.nullcontext() if blas is None else blas.limit(limits=1, user_api="blas")


@functools.cache
def _blas_controller() -> Any:
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl comes with auvdepth[fast]
        return None
    return ThreadpoolController()


def jitable(fn: F | None = None, *, inline: bool = False) -> Any:
    """Mark ``fn`` callable from compiled code; it stays the same Python function.

    ``@jitable(inline=True)`` also inlines it into its compiled callers: for the per-sample
    functions of a loop over lanes, where a call per lane costs more than its arithmetic and
    keeps the loop from running over several lanes at once. The function is inlined as
    numba inlines ``@njit(inline='always')``: its bytecode's IR goes into the caller's
    before typing, and it is typed once, there. numba's inliner recognises such a function
    by its ``targetoptions`` and ``py_func`` attributes, which this sets. (An overload with
    ``inline='always'`` would also inline it, but numba first compiles the function on
    its own and types it a second time for the inlining: about 2 s more of a first
    compile of the loop.) Its overload, registered as for every jitable, only gives the
    name a type in the caller.
    """

    def mark(f: F) -> F:
        if numba is not None:
            register_jitable(f)
            if inline:
                f.targetoptions = {"inline": "always"}  # type: ignore[attr-defined]
                f.py_func = f  # type: ignore[attr-defined]
        return f

    return mark if fn is None else mark(fn)


def select(cond: Any, a: Any, b: Any) -> Any:
    """``a`` where ``cond`` else ``b``: ``np.where`` for arrays, a conditional for scalars.

    Compiled code takes a boolean ``cond`` and numbers ``a``, ``b`` (both evaluated) and gets
    one branch-free select of the two.
    """
    if isinstance(cond, (bool, np.bool_)):
        return a if cond else b
    return np.where(cond, a, b)


if numba is not None:
    from numba.extending import lower_builtin, type_callable

    @type_callable(select)
    def _select_type(context):  # type: ignore[no-untyped-def]  # numba's signature
        def typer(cond, a, b):  # type: ignore[no-untyped-def]
            kind = context.unify_types(a, b)
            if isinstance(cond, numba.types.Boolean) and isinstance(kind, numba.types.Number):
                return kind
            return None

        return typer

    @lower_builtin(select, numba.types.Boolean, numba.types.Number, numba.types.Number)
    def _select_lower(context, builder, sig, args):  # type: ignore[no-untyped-def]
        # one LLVM ``select`` (no branch, no call): loops over lanes stay free of control flow
        x = context.cast(builder, args[1], sig.args[1], sig.return_type)
        y = context.cast(builder, args[2], sig.args[2], sig.return_type)
        return builder.select(args[0], x, y)


def lanes(width: int) -> Any:
    """The passes of a loop over ``width`` lanes: one per lane (``range(width)``) in compiled
    code and for a single lane; in Python one pass over all lanes at once
    (``(slice(None),)``: numpy does the loop)."""
    return range(width) if width == 1 else (slice(None),)


def lane_columns(width: int, most: int) -> int:
    """Columns of a per-lane work array for ``width`` lanes: ``most`` in compiled code (a
    constant, so that the compiler knows where the rows lie), ``width`` in Python."""
    return width


if numba is not None:

    @overload(lanes, inline="always")
    def _lanes(width):  # type: ignore[no-untyped-def]  # numba compares the signatures
        return lambda width: range(width)

    @overload(lane_columns, inline="always")
    def _lane_columns(width, most):  # type: ignore[no-untyped-def]
        return lambda width, most: most


def python_only(fn: F) -> F:
    """Mark ``fn`` as a Python-only call: in compiled code it compiles to a no-op.

    For hooks that only the interpreted path uses (a reference integrator written with
    scipy); the compiled path is never given one.
    """
    if numba is not None:

        @overload(fn)
        def _noop(*args):  # type: ignore[no-untyped-def]  # numba compares the signatures
            return lambda *args: None

    return fn


def compiled(fn: F) -> F | None:
    """The numba-compiled ``fn`` (lazy: compiled on the first call), or None without numba."""
    if numba is None:
        return None
    cache = os.environ.get("AUVDEPTH_NUMBA_CACHE", "1") != "0"
    return numba.njit(cache=cache, nogil=True, error_model="numpy")(fn)

"""Compiled (numba) kernel of the batched loop (internal; see :mod:`auvdepth._batch_kernels`).

Same arguments and outputs as ``_batch_kernels.run_numpy``, for the lanes
``lane_lo .. lane_hi - 1`` (so that threads can share the work). Compiled lazily on first
use and cached on disk by numba (``AUVDEPTH_NUMBA_CACHE=0`` disables the cache); numba is
optional.

Two kernels: :mod:`auvdepth._kernel4` for 4-state plants (the vehicles; groups of 8
lanes, each through all samples with its state in explicit SIMD vectors,
:mod:`auvdepth._simd`, specialised per batch on its input delays, rate limit,
anti-windup, derivative input and output) and :mod:`auvdepth._kernel_general` for any
other state size (IPDT models, transfer functions; a sequence of short passes over the
lanes of a block per sample, vectorised by LLVM; on AVX-512 hosts it is told to use
512-bit vectors, :func:`_forced_vector_width`). Both keep a block's lane state in the
rows of one flat array (:mod:`auvdepth._kernel_block`) between rare events. The progress
metrics (rise, settling, overshoot) compare
``(y - y0) sign(size)`` with exact per-lane thresholds (``first_reaching``,
``band_edges``) instead of dividing by the step size at every sample: the same
decisions, bit for bit. :mod:`auvdepth._kernel_zoh` discretises the plants of each
thread's lanes (exact ZOH, the algorithm of ``batch_discretize._expm_batch``).

This module compiles them: the helpers the kernels call are rebound, in every kernel
module, to compiled functions (:func:`_rebind`) before the first kernel compiles.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from . import _batch_kernels, _kernel_block, _kernel_general
from ._kernel_block import (  # noqa: F401 - re-exported for the tests
    _from_order_key,
    _order_key,
    band_edges,
    first_reaching,
)

_KERNELS: dict[Any, Any] = {}
_HELPERS_BOUND = False
_LOCK = threading.Lock()
_CACHE = os.environ.get("AUVDEPTH_NUMBA_CACHE", "1") != "0"


@functools.cache
def numba_available() -> bool:
    """True if numba can be imported (found once per process: the import statement costs
    ~50 us even when numba is loaded)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


#: The Python originals of the functions rebound to compiled ones by :func:`compiled_kernel`.
PYTHON_FUNCTIONS: dict[str, Any] = {}


def _forced_vector_width() -> int:
    """8 doubles per SIMD vector on a host with AVX-512F, else 0 (LLVM chooses).

    LLVM's cost model prefers 256-bit vectors on AVX-512 CPUs (a compromise for code
    that mixes scalar and vector work); this kernel is almost all lane-parallel
    arithmetic and runs faster with 512-bit vectors (see benchmarks/bench_batch.py).
    Left to LLVM when numba is told to target another CPU (``NUMBA_CPU_NAME``/
    ``NUMBA_CPU_FEATURES``, e.g. for portable caches).
    """
    return 8 if _host_feature("avx512f") else 0


def _host_feature(name: str) -> bool:
    """Whether numba compiles for this host's CPU and it has feature ``name`` (False when
    numba is told to target another CPU, ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``)."""
    import numba
    from llvmlite import binding

    config: Any = numba.config
    if config.CPU_NAME or config.CPU_FEATURES:
        return False
    try:
        return bool(binding.get_host_cpu_features().get(name, False))
    except RuntimeError:  # features not readable on this host
        return False


@contextlib.contextmanager
def _llvm_vector_width(width: int) -> Iterator[None]:
    """LLVM's loop vectoriser forced to ``width`` lanes while compiling (0: its choice).

    The option is process-wide; it is restored to LLVM's default on exit.
    """
    if not width:
        yield
        return
    from llvmlite import binding

    binding.set_option("auvdepth", f"-force-vector-width={width}")
    try:
        with _without_vectoriser_remarks():
            yield
    finally:
        binding.set_option("auvdepth", "-force-vector-width=0")


@contextlib.contextmanager
def _without_vectoriser_remarks() -> Iterator[None]:
    """Drop LLVM's "loop not vectorized" remarks (printed on the C stderr for each scalar
    loop once a vector width is forced); anything else written to stderr meanwhile is
    passed on when the block ends."""
    import sys
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            kept = [
                line
                for line in tmp.read().decode(errors="replace").splitlines(keepends=True)
                if not (line.startswith("remark: ") and "loop not vectorized" in line)
            ]
            if kept:
                sys.stderr.write("".join(kept))


def _bind_bit_intrinsics() -> None:
    """Replace _order_key / _from_order_key by numba intrinsics (an LLVM bitcast) and
    _fma by LLVM's fused multiply-add where the CPU has one."""
    import numba
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    def keyed(to_int: bool) -> Any:
        src, dst = (types.float64, types.int64) if to_int else (types.int64, types.float64)
        ty = ir.IntType(64) if to_int else ir.DoubleType()

        @intrinsic
        def bitcast(typingctx: Any, x: Any) -> Any:
            def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
                return builder.bitcast(args[0], ty)

            return dst(src), codegen

        return bitcast

    to_bits, from_bits = keyed(True), keyed(False)
    mask = 0x7FFFFFFFFFFFFFFF

    def order_key(x: float) -> int:  # pragma: no cover - numba
        b = to_bits(x)
        return b ^ ((b >> 63) & mask)

    def from_order_key(k: int) -> float:  # pragma: no cover - numba
        return from_bits(k ^ ((k >> 63) & mask))

    def llvm_fma_typer(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            dbl = ir.DoubleType()
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(dbl, [dbl, dbl, dbl]), "llvm.fma.f64"
            )
            return builder.call(fn, args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    llvm_fma: Any = intrinsic(llvm_fma_typer)
    if _host_feature("fma"):

        def fma(a: float, b: float, c: float) -> float:  # pragma: no cover - numba
            return llvm_fma(a, b, c)

    else:  # one rounding would be emulated in software: keep two

        def fma(a: float, b: float, c: float) -> float:  # pragma: no cover - numba
            return a * b + c

    for name, fn in (
        ("_order_key", order_key),
        ("_from_order_key", from_order_key),
        ("_fma", fma),
    ):
        _rebind(name, numba.njit(nogil=True, cache=_CACHE, error_model="numpy")(fn))
    from . import _kernel4, _simd

    _kernel4.vfma = _simd.make_fma(_host_feature("fma"))


def _kernel_modules() -> tuple[Any, ...]:
    """The modules the compiled kernels are built from (``_kernel4``, ``_kernel_zoh`` and
    ``_simd`` need numba, so they are imported here, not with this module)."""
    from . import _kernel4, _kernel_zoh, _simd

    return (_kernel_block, _kernel_general, _kernel4, _kernel_zoh, _simd)


def _rebind(name: str, compiled: Any) -> None:
    """Point every kernel module's global ``name`` at ``compiled`` (numba resolves the
    functions a kernel calls through its module's globals when it compiles)."""
    for module in _kernel_modules():
        if name in vars(module):
            PYTHON_FUNCTIONS.setdefault(name, getattr(module, name))
            setattr(module, name, compiled)


def _kernel_sources_digest() -> str:
    """SHA-256 of the sources the compiled kernels are built from."""
    h = hashlib.sha256()
    for module in (_batch_kernels, *_kernel_modules(), sys.modules[__name__]):
        h.update(Path(module.__file__ or "").read_bytes())
    return h.hexdigest()


def clear_stale_cache(cache_dir: Path, digest: str) -> bool:
    """Drop numba's cached kernels in ``cache_dir`` unless they were built from ``digest``.

    numba checks a cached function against its own source file only, but the kernels also
    bake in constants of other modules (``BLOCK``, the work-array rows of
    :mod:`auvdepth._kernel_block`): after an edit of one of those, it would load stale
    code. A stamp file records the digest of all kernel sources; when it differs, the
    ``_kernel*`` cache files are removed (other modules' entries are left alone). Returns
    whether it removed them; an unwritable directory is left as it is.
    """
    stamp = cache_dir / "auvdepth-kernels.sha256"
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for f in cache_dir.glob("_kernel*.nb[ci]"):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return True


def _bind_helpers() -> None:
    """Rebind the helpers the kernels call to compiled functions, once (after dropping
    numba's cache of the kernels if their sources changed, :func:`clear_stale_cache`);
    the caller holds ``_LOCK``."""
    global _HELPERS_BOUND
    if _HELPERS_BOUND:
        return
    _HELPERS_BOUND = True
    import numba

    if _CACHE:
        probe = _jit(numba)(_kernel_block._new_block)
        cache_dir = getattr(getattr(probe, "_cache", None), "_cache_path", None)
        if cache_dir is not None:  # (numba's internal; skipped if it ever moves)
            clear_stale_cache(Path(cache_dir), _kernel_sources_digest())
    _bind_bit_intrinsics()
    for name in (
        "_new_block",
        "_finish_block",
        "_start_progress",
        "_reset_progress",
        "_record_crossings",
        "_stop_diverged",
        "first_reaching",
        "band_edges",
        "_inside_band",
    ):
        _rebind(name, _jit(numba)(PYTHON_FUNCTIONS.get(name, getattr(_kernel_block, name))))
    # inlined (numba IR) into the general kernel's sample loop (a call there would spill
    # the loop's vector registers, all caller-saved, at each sample of a kept block)
    inline: Any = numba.njit(
        nogil=True, cache=_CACHE, error_model="numpy", boundscheck=False, inline="always"
    )
    _rebind(
        "_record_kept", inline(PYTHON_FUNCTIONS.get("_record_kept", _kernel_block._record_kept))
    )
    from . import _kernel4

    for name in ("_plant", "_lane_state", "_next_threshold", "_progress_state", "_copy_kept"):
        _rebind(name, _jit(numba)(PYTHON_FUNCTIONS.get(name, getattr(_kernel4, name))))


def _named(fn: Any, tag: str) -> Any:
    """``fn`` (a closure of a ``_make_*`` factory) renamed ``<name>_<tag>``.

    numba names a compiled function's symbol and its cache index file after the qualified
    name: with the variant in the name, the variants of a factory never share a symbol
    name (numba adds only a per-process counter, so closures compiled in different
    processes could) and each has its own index file.
    """
    fn.__name__ = f"{fn.__name__}_{tag}"
    fn.__qualname__ = f"{fn.__qualname__}_{tag}"
    return fn


def _jit(numba: Any) -> Any:
    return numba.njit(
        nogil=True, cache=_CACHE, error_model="numpy", boundscheck=False, fastmath=False
    )


def compiled_kernel(
    args: tuple[Any, ...],
    plain: bool,
    limited: bool,
    tracked: bool = True,
    specialise: bool = True,
) -> Any:
    """The numba-compiled block kernel for these call arguments.

    For 4-state plants :func:`_make_kernel4` with the group loop for ``plain``,
    ``limited``, ``tracked`` and the settings in ``cf``, ``ci`` (``args[6]``,
    ``args[7]``; see :func:`auvdepth._kernel4._make_group4`), else
    :func:`_numba_block_kernel`. Compiled (or loaded from numba's on-disk cache) on first
    use of each variant, with the vector width of :func:`_forced_vector_width`.

    ``specialise=False`` (for the tests) takes the 4-state pass with the clip to +-sat,
    the derivative filter and the integral computed whatever the settings (they then
    compare with infinity, multiply by 0 or add 0: the same bits).
    """
    n = args[0].shape[0]
    cf, ci = args[6], args[7]
    aw = int(ci[_batch_kernels.CI_ANTI_WINDUP])
    variant = (
        plain,
        limited,
        aw,
        bool(ci[_batch_kernels.CI_ON_ERROR] != 0),
        int(ci[_batch_kernels.CI_OUTPUT]),
        tracked,
        not specialise or bool(ci[_batch_kernels.CI_SATURATED] != 0),
        bool(cf[_batch_kernels.CF_BETA] != 1.0),
        not specialise or bool(cf[_batch_kernels.CF_ALPHA] != 0.0),
        not specialise or aw != 0 or bool(cf[_batch_kernels.CF_KI_DT] != 0.0),
    )
    quick = (variant if n == 4 else None, tuple(map(_arg_kind, args)))
    kernel = _QUICK.get(quick)
    if kernel is not None:  # (numba.typeof of 16 arguments costs ~0.2 ms per batch)
        return kernel
    import numba

    signature = tuple(numba.typeof(a) for a in args)
    # one dispatcher per variant and argument types: a dispatcher compiling for new types
    # later would call whatever _GROUP4 is bound then
    key: Any = (variant, signature) if n == 4 else "any"
    with _LOCK:
        _bind_helpers()
        kernel = _KERNELS.get(key)
        if kernel is None:
            with _llvm_vector_width(_forced_vector_width()):
                if n == 4:
                    from . import _kernel4

                    tag = "_".join(str(int(v)) for v in variant)
                    group = _named(_kernel4._make_group4(*variant), tag)
                    _kernel4._GROUP4 = _jit(numba)(group)
                    kernel = _jit(numba)(_named(_kernel4._make_kernel4(variant), tag))
                else:
                    kernel = _jit(numba)(_kernel_general._numba_block_kernel)
                kernel.compile(signature)
            _KERNELS[key] = kernel
        _QUICK[quick] = kernel
    return kernel


_QUICK: dict[Any, Any] = {}


def _arg_kind(a: Any) -> Any:
    """What numba's type of argument ``a`` depends on, found quickly: dtype, dimensions,
    layout, alignment and write flag of an array, else the Python type."""
    if isinstance(a, np.ndarray):
        f = a.flags
        return (a.dtype.str, a.ndim, f.c_contiguous, f.f_contiguous, f.aligned, f.writeable)
    return type(a)


def envelope_width(n: int) -> int:
    """Entries per sample of the envelope arrays the kernel for ``n``-state plants takes:
    the SIMD width for the 4-state kernel (one running min / max per lane position, folded
    by the caller), else 1."""
    if n != 4:
        return 1
    from ._simd import W

    return int(W)


_ENVELOPE: list[Any] = []


def compiled_envelope() -> tuple[Any, Any]:
    """``_kernel_block.envelope_start`` and ``envelope_fold`` compiled (without the GIL:
    each kernel thread prepares and folds its own envelope arrays)."""
    with _LOCK:
        if not _ENVELOPE:
            import numba

            _ENVELOPE.extend(
                _jit(numba)(f) for f in (_kernel_block.envelope_start, _kernel_block.envelope_fold)
            )
    return _ENVELOPE[0], _ENVELOPE[1]


_ZOH: dict[int, Any] = {}


def compiled_zoh(n: int) -> Any:
    """The exact ZOH of :mod:`auvdepth._kernel_zoh` for plants of ``n`` states (call
    signature of ``_make_zoh_lanes``: C-contiguous float64 arrays, int64 lo, hi, taylor),
    compiled (or loaded from numba's cache) on first use for each ``n``, for that
    signature only: a later compile would take whatever ``_EXPM`` is bound then."""
    with _LOCK:
        zoh = _ZOH.get(n)
        if zoh is None:
            import numba
            from numba import types

            from . import _kernel_zoh

            _bind_helpers()
            if "zoh_lanes" not in PYTHON_FUNCTIONS:  # generic parts, inlined: bound once
                jit = numba.njit(
                    nogil=True,
                    cache=_CACHE,
                    error_model="numpy",
                    boundscheck=False,
                    inline="always",
                )
                _rebind("_expm_aug", jit(_kernel_zoh._expm_aug))
                _rebind("zoh_lanes", jit(_kernel_zoh.zoh_lanes))
            _kernel_zoh._EXPM = _jit(numba)(_named(_kernel_zoh._make_expm_aug(n), str(n)))
            zoh = _jit(numba)(_named(_kernel_zoh._make_zoh_lanes(n), str(n)))

            def arr(ndim: int, readonly: bool = False) -> Any:
                return types.Array(types.float64, ndim, "C", readonly=readonly)

            i8 = types.int64  # inputs read-only (writable ones convert), outputs writable
            inputs = (arr(3, True), arr(2, True), arr(1, True), arr(1, True), i8, i8, i8)
            zoh.compile((*inputs, arr(3), arr(2), arr(2)))
            zoh.disable_compile()
            _ZOH[n] = zoh
    return zoh

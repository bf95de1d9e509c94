"""Explicit SIMD vectors for numba (internal; used by :mod:`auvdepth._kernel4`).

A numba type for ``W`` float64 lanes held in one LLVM vector value (``<W x double>``) and
one for a lane mask (``<W x i1>``), with the operations the 4-state batch kernel needs as
numba intrinsics. A kernel that keeps its lane state in such values across the time loop
has it in SIMD registers: LLVM's loop vectoriser, which works on arrays, would load and
store every lane's state at every sample.

Semantics: each operation is the IEEE operation of the scalar code lane by lane (no
fast-math flags, so LLVM neither reassociates nor contracts): ``vfma`` is one rounding
(``llvm.fma``) when made with ``fused=True``, else a product and a sum; comparisons are
the ordered IEEE ones (false with a NaN) except :func:`vne` and :func:`vnlt`, which are
true with a NaN, as Python's ``!=`` and ``not (a < b)``. Arguments marked "vec or float"
take a float64 scalar too, broadcast to all lanes.

Only imported when numba is (see :mod:`auvdepth._kernel_numba`).
"""

from __future__ import annotations

from typing import Any

import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic as _numba_intrinsic
from numba.extending import models, register_model

#: numba's decorator, untyped for mypy (the decorated typers take typingctx first)
intrinsic: Any = _numba_intrinsic

#: Lanes per vector: 8 doubles, one AVX-512 register (two AVX2 ones).
W = 8

_DBL = ir.DoubleType()
_VEC = ir.VectorType(_DBL, W)
_MASK = ir.VectorType(ir.IntType(1), W)
_I32 = ir.IntType(32)


class VecType(types.Type):
    """W float64 lanes in one SIMD value."""

    def __init__(self) -> None:
        super().__init__(name=f"f64x{W}")


class MaskType(types.Type):
    """W lane booleans."""

    def __init__(self) -> None:
        super().__init__(name=f"maskx{W}")


vec = VecType()
mask = MaskType()


@register_model(VecType)
class _VecModel(models.PrimitiveModel):
    def __init__(self, dmm: Any, fe_type: Any) -> None:
        super().__init__(dmm, fe_type, _VEC)


@register_model(MaskType)
class _MaskModel(models.PrimitiveModel):
    def __init__(self, dmm: Any, fe_type: Any) -> None:
        super().__init__(dmm, fe_type, _MASK)


def _is_float_array(t: Any) -> bool:
    return isinstance(t, types.Array) and t.dtype == types.float64 and t.layout == "C"


def _operand(t: Any) -> bool:
    return isinstance(t, (VecType, types.Float))


def _as_vec(context: Any, builder: Any, t: Any, v: Any) -> Any:
    """A vec argument as it is, a scalar broadcast to all lanes."""
    if isinstance(t, VecType):
        return v
    x = context.cast(builder, v, t, types.float64)
    one = builder.insert_element(ir.Constant(_VEC, ir.Undefined), x, ir.Constant(_I32, 0))
    zeros = ir.Constant(ir.VectorType(_I32, W), [0] * W)
    return builder.shuffle_vector(one, ir.Constant(_VEC, ir.Undefined), zeros)


def _lane_pointer(context: Any, builder: Any, arrty: Any, arr: Any, idx: Any) -> Any:
    """Pointer to ``arr[idx : idx + W]``; with numba's bounds checking on
    (``NUMBA_BOUNDSCHECK=1``) an IndexError unless 0 <= idx and idx + W <= arr.size."""
    ary = context.make_array(arrty)(context, builder, arr)
    config: Any = numba.config
    if config.BOUNDSCHECK:
        i64 = ir.IntType(64)
        start = builder.sext(idx, i64) if idx.type.width < 64 else idx
        end = builder.add(start, ir.Constant(i64, W))
        bad = builder.or_(
            builder.icmp_signed("<", start, ir.Constant(i64, 0)),
            builder.icmp_signed(">", end, ary.nitems),
        )
        with cgutils.if_unlikely(builder, bad):
            context.call_conv.return_user_exc(
                builder, IndexError, (f"SIMD access of {W} lanes out of bounds",)
            )
    return builder.bitcast(builder.gep(ary.data, [idx]), _VEC.as_pointer())


@intrinsic
def vload(typingctx: Any, arr: Any, idx: Any) -> Any:
    """``arr[idx : idx + W]`` (a C-contiguous float64 array; bounds checked only under
    ``NUMBA_BOUNDSCHECK=1``)."""
    if not (_is_float_array(arr) and isinstance(idx, types.Integer)):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.load(_lane_pointer(context, builder, sig.args[0], *args), align=8)

    return vec(arr, idx), codegen


@intrinsic
def vstore(typingctx: Any, arr: Any, idx: Any, v: Any) -> Any:
    """``arr[idx : idx + W] = v`` (bounds checked only under ``NUMBA_BOUNDSCHECK=1``)."""
    if not (_is_float_array(arr) and isinstance(idx, types.Integer) and isinstance(v, VecType)):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ptr = _lane_pointer(context, builder, sig.args[0], args[0], args[1])
        builder.store(args[2], ptr, align=8)
        return context.get_dummy_value()

    return types.none(arr, idx, v), codegen


@intrinsic
def vsplat(typingctx: Any, x: Any) -> Any:
    """``x`` (a float) in all lanes."""
    if not isinstance(x, types.Float):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return _as_vec(context, builder, sig.args[0], args[0])

    return vec(x), codegen


@intrinsic
def vstore_where(typingctx: Any, arr: Any, idx: Any, v: Any, m: Any) -> Any:
    """``arr[idx + i] = v[i]`` for the lanes i of mask ``m``, the others left as they are
    (a masked store, ``llvm.masked.store``: no register holds the row; bounds as
    :func:`vload`)."""
    if not (
        _is_float_array(arr)
        and isinstance(idx, types.Integer)
        and isinstance(v, VecType)
        and isinstance(m, MaskType)
    ):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ptr = _lane_pointer(context, builder, sig.args[0], args[0], args[1])
        opaque = str(ptr.type) == "ptr"  # (the intrinsic's name has the pointer type)
        name = f"llvm.masked.store.v{W}f64.p0" + ("" if opaque else f"v{W}f64")
        fnty = ir.FunctionType(ir.VoidType(), [_VEC, ptr.type, _I32, _MASK])
        fn = cgutils.get_or_insert_function(builder.module, fnty, name)
        builder.call(fn, [args[2], ptr, ir.Constant(_I32, 8), args[3]])
        return context.get_dummy_value()

    return types.none(arr, idx, v, m), codegen


def _binary(op: str) -> Any:
    def typer(typingctx: Any, a: Any, b: Any) -> Any:
        if not (_operand(a) and _operand(b)):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            x, y = (_as_vec(context, builder, t, v) for t, v in zip(sig.args, args, strict=True))
            return getattr(builder, op)(x, y)

        return vec(a, b), codegen

    return intrinsic(typer)


vadd = _binary("fadd")  #: a + b (vec or float each)
vsub = _binary("fsub")  #: a - b
vmul = _binary("fmul")  #: a b


def _unary(llvm_name: str | None) -> Any:
    def typer(typingctx: Any, a: Any) -> Any:
        if not isinstance(a, VecType):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            if llvm_name is None:
                return builder.fneg(args[0])
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(_VEC, [_VEC]), f"{llvm_name}.v{W}f64"
            )
            return builder.call(fn, [args[0]])

        return vec(a), codegen

    return intrinsic(typer)


vabs = _unary("llvm.fabs")  #: |a|
vneg = _unary(None)  #: -a (the sign flipped, as Python's unary minus)


def make_fma(fused: bool) -> Any:
    """``a b + c`` lane by lane (vec or float each): one rounding (``llvm.fma``) if
    ``fused``, else two, as ``_kernel_block._fma`` on a host with / without FMA."""

    def typer(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        if not (_operand(a) and _operand(b) and _operand(c)):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            xs = [_as_vec(context, builder, t, v) for t, v in zip(sig.args, args, strict=True)]
            if not fused:
                return builder.fadd(builder.fmul(xs[0], xs[1]), xs[2])
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(_VEC, [_VEC] * 3), f"llvm.fma.v{W}f64"
            )
            return builder.call(fn, xs)

        return vec(a, b, c), codegen

    return intrinsic(typer)


def _compare(op: str, ordered: bool) -> Any:
    def typer(typingctx: Any, a: Any, b: Any) -> Any:
        if not (_operand(a) and _operand(b)):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            x, y = (_as_vec(context, builder, t, v) for t, v in zip(sig.args, args, strict=True))
            cmp = builder.fcmp_ordered if ordered else builder.fcmp_unordered
            return cmp(op, x, y)

        return mask(a, b), codegen

    return intrinsic(typer)


vlt = _compare("<", True)  #: a < b
vgt = _compare(">", True)  #: a > b
vge = _compare(">=", True)  #: a >= b
veq = _compare("==", True)  #: a == b
vne = _compare("!=", False)  #: a != b (true with a NaN)
vnlt = _compare(">=", False)  #: not (a < b) (true with a NaN)


@intrinsic
def vsel(typingctx: Any, m: Any, a: Any, b: Any) -> Any:
    """``a`` where ``m`` else ``b``, lane by lane (a, b: vec or float)."""
    if not (isinstance(m, MaskType) and _operand(a) and _operand(b)):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        x = _as_vec(context, builder, sig.args[1], args[1])
        y = _as_vec(context, builder, sig.args[2], args[2])
        return builder.select(args[0], x, y)

    return vec(m, a, b), codegen


def _logic(op: str) -> Any:
    def typer(typingctx: Any, a: Any, b: Any) -> Any:
        if not (isinstance(a, MaskType) and isinstance(b, MaskType)):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return getattr(builder, op)(args[0], args[1])

        return mask(a, b), codegen

    return intrinsic(typer)


mor = _logic("or_")  #: a | b
mand = _logic("and_")  #: a & b


@intrinsic
def mnot(typingctx: Any, a: Any) -> Any:
    """~a."""
    if not isinstance(a, MaskType):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.not_(args[0])

    return mask(a), codegen


@intrinsic
def many(typingctx: Any, a: Any) -> Any:
    """Whether any lane of the mask is set."""
    if not isinstance(a, MaskType):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        bits = builder.bitcast(args[0], ir.IntType(W))
        return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(W), 0))

    return types.boolean(a), codegen


@intrinsic
def envelope_update(typingctx: Any, lo: Any, hi: Any, idx: Any, v: Any, m: Any) -> Any:
    """Lane-wise ``lo[idx : idx + W] = v if v < lo[...] else lo[...]`` and the same for
    ``hi`` with ``>``, in the lanes of mask ``m`` (float64 arrays; a NaN lane changes
    nothing; bounds as :func:`vload`). The kernel keeps W running extremes per sample and reduces
    them once at its end, instead of a horizontal reduction per sample."""
    if not (
        _is_float_array(lo)
        and _is_float_array(hi)
        and isinstance(idx, types.Integer)
        and isinstance(v, VecType)
        and isinstance(m, MaskType)
    ):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        for arg, pick in ((0, "<"), (1, ">")):
            ptr = _lane_pointer(context, builder, sig.args[arg], args[arg], args[2])
            old = builder.load(ptr, align=8)
            better = builder.and_(args[4], builder.fcmp_ordered(pick, args[3], old))
            builder.store(builder.select(better, args[3], old), ptr, align=8)
        return context.get_dummy_value()

    return types.none(lo, hi, idx, v, m), codegen

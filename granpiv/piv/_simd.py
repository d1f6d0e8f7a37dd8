"""Eight float32 lanes as one numba value (an LLVM ``<8 x float>``), for the fine fit's kernels.

LLVM vectorizes a loop only along its innermost dimension; the fine fit's block sums
(:func:`granpiv.piv._kernels._block_sums_t`) want the rows of a block side by side (one lane a
row, the columns in order within each lane) with the six running sums held in registers
across the columns.  Written as a loop over the lanes, the sums go through memory once a
column and each column pays the loop's set-up; with these values the lanes are explicit.

Each operation is the scalar one applied lane by lane (IEEE float32: ``+``, ``-``, ``*``);
inside a function compiled with ``fastmath`` the operations get its flags like any other
float operation (numba adds them to the whole module), so LLVM contracts a multiply and an
add into a fused one exactly where it does for the scalar expressions: the same numbers as
the scalar code, lane for lane.
"""

from __future__ import annotations

import operator

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, models, overload, register_model

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there

_LANES = 8


def _target_has_fma() -> bool:
    """Whether numba compiles for a processor that fuses multiply-adds (then the scalar
    kernels' contracted ``s + a * b`` is one fused operation, and :func:`fma8` computes the
    same numbers): the features numba's CPU target uses, ``NUMBA_CPU_FEATURES`` (``""`` for
    ``NUMBA_CPU_NAME=generic``) when set, else the host's."""
    from llvmlite import binding
    from numba.core import config

    if config.CPU_FEATURES is not None:
        return "+fma" in config.CPU_FEATURES.split(",")
    try:
        return bool(binding.get_host_cpu_features().get("fma", False))
    except RuntimeError:  # pragma: no cover (features unknown: take the scalar way)
        return False


#: whether :func:`fma8` gives the scalar kernels' numbers on the processor numba compiles for
HAS_FMA = _target_has_fma()
_VEC = ir.VectorType(ir.FloatType(), _LANES)


class F32x8(types.Type):
    """Eight float32 lanes (LLVM ``<8 x float>``)."""

    def __init__(self):
        super().__init__(name="F32x8")


f32x8 = F32x8()


@register_model(F32x8)
class _F32x8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VEC)


def _check_array(arr):
    if not (
        (isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.ndim == 1)
        or arr == _F32P
    ):  # pragma: no cover (typing-time guard)
        raise TypeError("a 1-d float32 array (or its data pointer, :func:`data_ptr`) is needed")


_F32P = types.CPointer(types.float32)


def _data(context, builder, ty, val):
    """The IR pointer to the first value of ``val``: an array's data, or the pointer itself."""
    if isinstance(ty, types.CPointer):
        return val
    return context.make_array(ty)(context, builder, val).data


@intrinsic
def data_ptr(typingctx, arr):
    """The data pointer of a C-contiguous float32 array, as a value :func:`load8`,
    :func:`store8`, :func:`prefetch` and indexing (``p[i]``, ``p[i] = x``) take: passed to a
    compiled function it is one word, with no reference count to keep.  The pointer does not
    keep the array alive: numba frees a function's own array after its last use, so take the
    pointer where the array is still used later (and keep ``i`` inside it)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.layout == "C"):
        return None

    def codegen(context, builder, sig, args):
        return _data(context, builder, sig.args[0], args[0])

    return _F32P(arr), codegen


@intrinsic
def load8(typingctx, arr, idx):
    """Lanes ``arr[idx], ..., arr[idx + 7]`` (a 1-d contiguous float32 array; no bounds
    check: the caller keeps ``idx + 7`` inside)."""
    _check_array(arr)

    def codegen(context, builder, sig, args):
        ptr = builder.gep(_data(context, builder, sig.args[0], args[0]), [args[1]])
        return builder.load(builder.bitcast(ptr, _VEC.as_pointer()), align=4)

    return f32x8(arr, idx), codegen


@intrinsic
def store8(typingctx, arr, idx, vec):
    """``arr[idx + i] = vec[i]`` for the 8 lanes (no bounds check)."""
    _check_array(arr)

    def codegen(context, builder, sig, args):
        ptr = builder.gep(_data(context, builder, sig.args[0], args[0]), [args[1]])
        builder.store(args[2], builder.bitcast(ptr, _VEC.as_pointer()), align=4)
        return context.get_dummy_value()

    return types.none(arr, idx, vec), codegen


def _splat(context, builder, val, ty):
    """The IR of eight lanes of the number ``val`` (numba type ``ty``) as float32."""
    val = context.cast(builder, val, ty, types.float32)
    vec = cgutils.get_null_value(_VEC)
    for i in range(_LANES):
        vec = builder.insert_element(vec, val, ir.Constant(ir.IntType(32), i))
    return vec


@intrinsic
def splat8(typingctx, x):
    """Eight lanes of the float32 ``x``."""

    def codegen(context, builder, sig, args):
        return _splat(context, builder, args[0], sig.args[0])

    return f32x8(x), codegen


@intrinsic
def select_in8(typingctx, lo, hi, x, a, b):
    """Lane by lane: ``a`` where ``lo <= x < hi`` (``x`` one number for every lane), else
    ``b`` (no arithmetic: the lanes of ``a`` or ``b`` as they are)."""
    if not all(isinstance(t, F32x8) for t in (lo, hi, a, b)):
        return None

    def codegen(context, builder, sig, args):
        xv = _splat(context, builder, args[2], sig.args[2])
        inside = builder.and_(
            builder.fcmp_ordered("<=", args[0], xv), builder.fcmp_ordered("<", xv, args[1])
        )
        return builder.select(inside, args[3], args[4])

    return f32x8(lo, hi, x, a, b), codegen


@intrinsic
def fma8(typingctx, a, b, c):
    """``a * b + c`` lane by lane, rounded once (LLVM's ``fma``: what a contracted ``c + a *
    b`` compiles to in the scalar kernels).  Explicit, so that no rewrite of what follows
    (a select) can split it."""
    if not all(isinstance(t, F32x8) for t in (a, b, c)):
        return None

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_VEC, [_VEC, _VEC, _VEC]), "llvm.fma.v8f32"
        )
        return builder.call(fn, list(args))

    return f32x8(a, b, c), codegen


def _binop(name):
    @intrinsic
    def op(typingctx, a, b):
        if not (isinstance(a, F32x8) and isinstance(b, F32x8)):
            return None

        def codegen(context, builder, sig, args):
            return getattr(builder, name)(args[0], args[1])

        return f32x8(a, b), codegen

    return op


_add8 = _binop("fadd")
_sub8 = _binop("fsub")
_mul8 = _binop("fmul")


def _overload_op(op, impl):
    @overload(op)
    def _ov(a, b):
        if isinstance(a, F32x8) and isinstance(b, F32x8):
            return lambda a, b: impl(a, b)
        return None


_overload_op(operator.add, _add8)
_overload_op(operator.sub, _sub8)
_overload_op(operator.mul, _mul8)


@intrinsic
def prefetch(typingctx, arr, idx):
    """Ask the processor to bring the cache line of the ``idx``-th value of ``arr``'s data
    (a C-contiguous array of any shape, counted flat) closer: a hint that never faults and
    changes no value (``idx`` may be past the end)."""

    def codegen(context, builder, sig, args):
        ptr = builder.gep(_data(context, builder, sig.args[0], args[0]), [args[1]])
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        # read, high temporal locality, data cache
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.none(arr, idx), codegen

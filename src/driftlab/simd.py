"""Vectors of :data:`LANES` (sixteen) numbers for compiled kernels: explicit SIMD code in numba.

numba compiles a loop to vector instructions only where LLVM's loop vectoriser can prove the
loop's arrays apart and fit its values into the registers; a loop that does much to many
arrays — a learner's whole step — stays scalar (``docs/decisions.md``, decisions 34 and 35).
Here a kernel works on sixteen streams at once by hand: :data:`f64v`, :data:`f32v`, :data:`i64v`,
:data:`i32v` and :data:`maskv` are numba types whose values are LLVM vectors (``<16 x double>``
…: four AVX2 registers of doubles, two of floats), with the arithmetic operators (``+ − * /``,
unary ``−``, comparisons; ``& | << >>`` on integers) element-wise, as each lane's scalar
operation would be — IEEE arithmetic, no contraction into fused multiply–adds — so that a vector
kernel agrees to the bit with the scalar code it restates.  An operand may be a number (it is
converted to the vector's element type and broadcast).  Functions:

- :func:`load` / :func:`store`: ``LANES`` consecutive elements of a contiguous array along its
  last axis, ``a[k, i:i + 16]`` as ``load(a, (k, i))``, without making a view of the array (which
  counts a reference, atomically); the caller keeps ``i + 16`` within the axis;
- :func:`load_pairs` / :func:`store_pairs`: rows ``i`` to ``i + 16`` of an ``(N, 2)`` array (a
  point per row, as the learners take errors) as two vectors, its columns, and back;
- :func:`splat`: a number in every lane (its numba type decides the vector's);
- :func:`where`: ``a`` where the mask is set, else ``b``; :func:`maximum`: the larger (as
  ``max(a, b)`` of two numbers, NaN-free);
- :func:`floor`, :func:`to_f32`, :func:`to_f64`, :func:`to_i32` (truncation, as ``np.int32`` of a
  float), :func:`bits` / :func:`from_bits` (the same bits as another type: ``f64v ↔ i64v``,
  ``f32v ↔ i32v``);
- :func:`lane`, :func:`any_lane`, :func:`all_lanes`, :func:`gather` (``table[index]`` per lane,
  one load each).

Sixteen lanes, because a kernel's long chains of dependent operations (a logarithm's) leave the
processor idle between them: with two registers a value (single precision) or more, independent
chains run side by side (``docs/decisions.md``, decisions 35 and 36).
"""

from __future__ import annotations

import operator

import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.typing.templates import AbstractTemplate, infer_global, signature
from numba.extending import intrinsic, lower_builtin, models, register_model

LANES = 16


class Vec(types.Type):
    """A numba type: :data:`LANES` lanes of ``dtype`` in one LLVM vector."""

    def __init__(self, dtype: types.Type) -> None:
        self.dtype = dtype
        super().__init__(name=f"vec{LANES}({dtype})")


f64v, f32v = Vec(types.float64), Vec(types.float32)
i64v, i32v = Vec(types.int64), Vec(types.int32)
maskv = Vec(types.boolean)
_BY_DTYPE = {v.dtype: v for v in (f64v, f32v, i64v, i32v, maskv)}


@register_model(Vec)
class _VecModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        element = ir.IntType(1) if fe_type.dtype == types.boolean else dmm.lookup(fe_type.dtype).get_value_type()
        super().__init__(dmm, fe_type, ir.VectorType(element, LANES))


def _is_float(vec: Vec) -> bool:
    return isinstance(vec.dtype, types.Float)


def _broadcast(context, builder, fromty, value, vec: Vec):
    """``value`` of numba type ``fromty`` as ``vec``'s LLVM vector (a scalar converted and splatted)."""
    if isinstance(fromty, Vec):
        return value
    scalar = context.cast(builder, value, fromty, vec.dtype)
    element = context.get_value_type(vec.dtype)
    undef = ir.Constant(ir.VectorType(element, LANES), ir.Undefined)
    one = builder.insert_element(undef, scalar, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(one, undef, ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES))


def _operands(args):
    """The vector type of a binary operation's operands (one a vector, the other a vector of the same
    type or a number), else ``None``."""
    a, b = args
    vec = a if isinstance(a, Vec) else b if isinstance(b, Vec) else None
    if vec is None or vec == maskv:
        return None
    other = b if vec is a else a
    if isinstance(other, Vec):
        return vec if other == vec else None
    return vec if isinstance(other, (types.Float, types.Integer)) else None


_FLOAT_OPS = {operator.add: "fadd", operator.sub: "fsub", operator.mul: "fmul", operator.truediv: "fdiv"}
_INT_OPS = {operator.add: "add", operator.sub: "sub", operator.mul: "mul", operator.and_: "and_",
            operator.or_: "or_", operator.lshift: "shl", operator.rshift: "ashr"}
_COMPARISONS = {operator.lt: "<", operator.le: "<=", operator.gt: ">", operator.ge: ">=", operator.eq: "==",
                operator.ne: "!="}


def _register_arithmetic(op) -> None:
    @infer_global(op)
    class _Typing(AbstractTemplate):
        def generic(self, args, kws):
            vec = _operands(args)
            if vec is None or op not in (_FLOAT_OPS if _is_float(vec) else _INT_OPS):
                return None
            return signature(vec, *args)

    def lower(context, builder, sig, args):
        vec = sig.return_type
        a, b = (_broadcast(context, builder, t, v, vec) for t, v in zip(sig.args, args))
        name = _FLOAT_OPS[op] if _is_float(vec) else _INT_OPS[op]
        return getattr(builder, name)(a, b)

    for ta, tb in ((Vec, Vec), (Vec, types.Number), (types.Number, Vec)):
        lower_builtin(op, ta, tb)(lower)


def _register_comparison(op) -> None:
    @infer_global(op)
    class _Typing(AbstractTemplate):
        def generic(self, args, kws):
            vec = _operands(args)
            return None if vec is None else signature(maskv, *args)

    def lower(context, builder, sig, args):
        vec = _operands(sig.args)
        a, b = (_broadcast(context, builder, t, v, vec) for t, v in zip(sig.args, args))
        if _is_float(vec):
            return builder.fcmp_ordered(_COMPARISONS[op], a, b)
        return builder.icmp_signed(_COMPARISONS[op], a, b)

    for ta, tb in ((Vec, Vec), (Vec, types.Number), (types.Number, Vec)):
        lower_builtin(op, ta, tb)(lower)


for _op in {**_FLOAT_OPS, **_INT_OPS}:
    _register_arithmetic(_op)
for _op in _COMPARISONS:
    _register_comparison(_op)


@infer_global(operator.neg)
class _NegTyping(AbstractTemplate):
    def generic(self, args, kws):
        (a,) = args
        return signature(a, a) if isinstance(a, Vec) and _is_float(a) else None


@lower_builtin(operator.neg, Vec)
def _neg(context, builder, sig, args):
    return builder.fneg(args[0])


def _check_array(arrty, index) -> Vec:
    """The vector type of an array's element (a contiguous array of a vector's element type indexed by
    as many integers as it has dimensions, a tuple of them beyond one)."""
    ndim = len(index) if isinstance(index, types.BaseTuple) else 1
    indices = index.types if isinstance(index, types.BaseTuple) else (index,)
    if not (isinstance(arrty, types.Array) and arrty.layout == "C" and arrty.dtype in _BY_DTYPE
            and arrty.dtype != types.boolean and arrty.ndim == ndim
            and all(isinstance(t, types.Integer) for t in indices)):
        raise numba.core.errors.TypingError(f"simd needs a contiguous array of a vector's element type, indexed by "
                                            f"one integer per axis, not {arrty}[{index}]")
    return _BY_DTYPE[arrty.dtype]


def _element_pointer(context, builder, sig, args, vec: Vec):
    """The address of ``arr[index]`` as a pointer to a vector (no view of the array is made: a view in
    a loop costs a reference count's atomic increment and decrement)."""
    arrty, indexty = sig.args[0], sig.args[1]
    arr = context.make_array(arrty)(context, builder, args[0])
    if isinstance(indexty, types.BaseTuple):
        indices = [context.cast(builder, builder.extract_value(args[1], j), t, types.intp)
                   for j, t in enumerate(indexty.types)]
    else:
        indices = [context.cast(builder, args[1], indexty, types.intp)]
    shape = cgutils.unpack_tuple(builder, arr.shape, arrty.ndim)
    strides = cgutils.unpack_tuple(builder, arr.strides, arrty.ndim)
    element = cgutils.get_item_pointer2(context, builder, arr.data, shape, strides, "C", indices)
    return builder.bitcast(element, ir.PointerType(context.get_value_type(vec)))


@intrinsic
def load(typingctx, arr, index):
    """``arr[index:index + LANES]`` as a vector; ``index`` an integer, or a tuple of one per axis (the last
    the first lane's: ``load(m, (k, a, i))`` is ``m[k, a, i:i + LANES]``)."""
    vec = _check_array(arr, index)

    def codegen(context, builder, sig, args):
        return builder.load(_element_pointer(context, builder, sig, args, vec), align=1)

    return vec(arr, index), codegen


@intrinsic
def store(typingctx, arr, index, value):
    """``arr[index:index + LANES] = value`` (a vector of the array's element type; ``index`` as :func:`load`'s)."""
    vec = _check_array(arr, index)
    if value != vec:
        raise numba.core.errors.TypingError(f"cannot store {value} into {arr}")

    def codegen(context, builder, sig, args):
        builder.store(args[2], _element_pointer(context, builder, sig, args, vec), align=1)
        return context.get_dummy_value()

    return types.none(arr, index, value), codegen


def _pairs_pointer(context, builder, arrty, arr, row, vec: Vec):
    """The address of ``arr[row, 0]`` (a C-contiguous 2-D array of two columns) as a pointer to
    ``2 × LANES`` of its elements."""
    array = context.make_array(arrty)(context, builder, arr)
    element = builder.gep(array.data, [builder.mul(context.cast(builder, row[1], row[0], types.intp),
                                                   ir.Constant(ir.IntType(64), 2))])
    pair = ir.VectorType(context.get_value_type(vec.dtype), 2 * LANES)
    return builder.bitcast(element, ir.PointerType(pair))


def _check_pairs(arrty, row) -> Vec:
    """The vector type of a ``load_pairs``/``store_pairs`` array (2-D, contiguous, a vector's element type)."""
    if not (isinstance(arrty, types.Array) and arrty.ndim == 2 and arrty.layout == "C"
            and arrty.dtype in _BY_DTYPE and arrty.dtype != types.boolean and isinstance(row, types.Integer)):
        raise numba.core.errors.TypingError(f"simd pairs need a contiguous (N, 2) array and a row, not {arrty}[{row}]")
    return _BY_DTYPE[arrty.dtype]


_EVEN, _ODD = list(range(0, 2 * LANES, 2)), list(range(1, 2 * LANES, 2))
_INTERLEAVED = [j // 2 + (j % 2) * LANES for j in range(2 * LANES)]


@intrinsic
def load_pairs(typingctx, arr, row):
    """``(arr[row:row + LANES, 0], arr[row:row + LANES, 1])`` of an ``(N, 2)`` array as two vectors (one
    load of the ``2 × LANES`` consecutive elements, split into its even and odd ones); the caller keeps
    ``row + LANES ≤ N`` and the second axis 2."""
    vec = _check_pairs(arr, row)

    def codegen(context, builder, sig, args):
        both = builder.load(_pairs_pointer(context, builder, sig.args[0], args[0], (sig.args[1], args[1]), vec),
                            align=1)
        columns = [builder.shuffle_vector(both, both, ir.Constant(ir.VectorType(ir.IntType(32), LANES), picks))
                   for picks in (_EVEN, _ODD)]
        return context.make_tuple(builder, sig.return_type, columns)

    return types.UniTuple(vec, 2)(arr, row), codegen


@intrinsic
def store_pairs(typingctx, arr, row, x, y):
    """``arr[row:row + LANES, 0] = x``, ``arr[row:row + LANES, 1] = y`` (:func:`load_pairs`' inverse)."""
    vec = _check_pairs(arr, row)
    if x != vec or y != vec:
        raise numba.core.errors.TypingError(f"cannot store {x}, {y} into {arr}")

    def codegen(context, builder, sig, args):
        both = builder.shuffle_vector(args[2], args[3],
                                      ir.Constant(ir.VectorType(ir.IntType(32), 2 * LANES), _INTERLEAVED))
        builder.store(both, _pairs_pointer(context, builder, sig.args[0], args[0], (sig.args[1], args[1]), vec),
                      align=1)
        return context.get_dummy_value()

    return types.none(arr, row, x, y), codegen


@intrinsic
def splat(typingctx, x):
    """``x`` in every lane (a float64 → :data:`f64v`, a float32 → :data:`f32v`, …)."""
    if x not in _BY_DTYPE:
        raise numba.core.errors.TypingError(f"no vector of {x}")
    vec = _BY_DTYPE[x]

    def codegen(context, builder, sig, args):
        return _broadcast(context, builder, sig.args[0], args[0], vec)

    return vec(x), codegen


@intrinsic
def where(typingctx, mask, a, b):
    """Per lane ``a if mask else b`` (``a``, ``b`` vectors of one type, or numbers broadcast to the other's;
    two numbers of one type make a vector of that type)."""
    vec = _operands((a, b)) or (_BY_DTYPE.get(a) if a == b else None)
    if mask != maskv or vec is None:
        raise numba.core.errors.TypingError(f"where({mask}, {a}, {b})")

    def codegen(context, builder, sig, args):
        x, y = (_broadcast(context, builder, t, v, vec) for t, v in zip(sig.args[1:], args[1:]))
        return builder.select(args[0], x, y)

    return vec(mask, a, b), codegen


@intrinsic
def maximum(typingctx, a, b):
    """Per lane ``max(a, b)`` for numbers that are not NaN (``a`` unless ``b > a``)."""
    vec = _operands((a, b))
    if vec is None:
        raise numba.core.errors.TypingError(f"maximum({a}, {b})")

    def codegen(context, builder, sig, args):
        x, y = (_broadcast(context, builder, t, v, vec) for t, v in zip(sig.args, args))
        above = builder.fcmp_ordered(">", y, x) if _is_float(vec) else builder.icmp_signed(">", y, x)
        return builder.select(above, y, x)

    return vec(a, b), codegen


@intrinsic
def floor(typingctx, x):
    """Per lane the largest integer not above ``x`` (a float vector)."""
    if not (isinstance(x, Vec) and _is_float(x)):
        raise numba.core.errors.TypingError(f"floor of {x}")

    def codegen(context, builder, sig, args):
        vector = context.get_value_type(x)
        name = f"llvm.floor.v{LANES}f{x.dtype.bitwidth}"
        fn = builder.module.declare_intrinsic(name, fnty=ir.FunctionType(vector, [vector]))
        return builder.call(fn, [args[0]])

    return x(x), codegen


def _conversion(targets: dict, how: str, doc: str):
    """An intrinsic converting a vector of each type in ``targets`` to its target by the LLVM
    instruction ``how`` (a method of llvmlite's IR builder)."""
    def make(typingctx, x):
        target = targets.get(x)
        if target is None:
            raise numba.core.errors.TypingError(f"cannot convert {x} by {how}")

        def codegen(context, builder, sig, args):
            return getattr(builder, how)(args[0], context.get_value_type(target))

        return target(x), codegen
    make.__doc__ = doc
    return intrinsic(make)


to_f32 = _conversion({f64v: f32v}, "fptrunc", "float64 lanes rounded to float32 (as ``np.float32(x)``).")
to_f64 = _conversion({f32v: f64v}, "fpext", "float32 lanes as float64 (exact).")
to_i32 = _conversion({f32v: i32v}, "fptosi", "float32 lanes truncated to int32 (as ``np.int32(x)``).")
bits = _conversion({f64v: i64v, f32v: i32v}, "bitcast",
                   "The integer vector with ``x``'s bits (:data:`f64v` → :data:`i64v`, :data:`f32v` → :data:`i32v`).")
from_bits = _conversion({i64v: f64v, i32v: f32v}, "bitcast",
                        "The float vector whose bits are ``x``'s (:data:`i64v` → :data:`f64v`, :data:`i32v` → "
                        ":data:`f32v`).")


@intrinsic
def lane(typingctx, x, j):
    """Lane ``j`` of ``x`` as a number."""
    if not isinstance(x, Vec):
        raise numba.core.errors.TypingError(f"lane of {x}")

    def codegen(context, builder, sig, args):
        return builder.extract_element(args[0], args[1])

    return x.dtype(x, types.intp), codegen


def _mask_test(name: str, comparison: str, packed_value: int, doc: str):
    """An intrinsic: a mask's lanes as the bits of one integer, compared with ``packed_value``."""
    def make(typingctx, mask):
        if mask != maskv:
            raise numba.core.errors.TypingError(f"{name} of {mask}")

        def codegen(context, builder, sig, args):
            packed = builder.bitcast(args[0], ir.IntType(LANES))
            return builder.icmp_unsigned(comparison, packed, ir.Constant(ir.IntType(LANES), packed_value))

        return types.boolean(mask), codegen
    make.__doc__ = doc
    return intrinsic(make)


any_lane = _mask_test("any_lane", "!=", 0, "Whether any lane of ``mask`` is set.")
all_lanes = _mask_test("all_lanes", "==", 2**LANES - 1, "Whether every lane of ``mask`` is set.")


@intrinsic
def gather(typingctx, table, index):
    """Per lane ``table[index]`` (a 1-D contiguous array of a vector's element type, an :data:`i64v`
    or :data:`i32v` of valid indices): one load a lane."""
    if index not in (i64v, i32v) or not isinstance(table, types.Array):
        raise numba.core.errors.TypingError(f"gather({table}, {index})")
    vec = _check_array(table, types.intp)

    def codegen(context, builder, sig, args):
        data = context.make_array(sig.args[0])(context, builder, args[0]).data
        out = ir.Constant(context.get_value_type(vec), ir.Undefined)
        for j in range(LANES):
            at = ir.Constant(ir.IntType(32), j)
            offset = builder.extract_element(args[1], at)
            if index == i32v:
                offset = builder.sext(offset, ir.IntType(64))
            out = builder.insert_element(out, builder.load(builder.gep(data, [offset])), at)
        return out

    return vec(table, index), codegen


@intrinsic
def zeros_like(typingctx, x):
    """A vector of ``x``'s type, every lane 0."""
    if not isinstance(x, Vec):
        raise numba.core.errors.TypingError(f"zeros_like of {x}")

    def codegen(context, builder, sig, args):
        return ir.Constant(context.get_value_type(x), None)

    return x(x), codegen


__all__ = ["LANES", "Vec", "all_lanes", "any_lane", "bits", "f32v", "f64v", "floor", "from_bits", "gather", "i32v",
           "i64v", "lane", "load", "load_pairs", "maskv", "maximum", "splat", "store", "store_pairs", "to_f32",
           "to_f64", "to_i32", "where", "zeros_like"]

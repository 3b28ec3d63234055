"""The counter-based generator of :mod:`driftlab.noise.counter`, compiled (numba).

Scalar functions for the fused per-frame kernels (inlined where they are called) and array
fillers for :class:`~driftlab.experiments.run_streams.RunStreams`.  The integer stages give
the reference's words bit for bit; the normals follow the same arithmetic in the same order
(the ziggurat, no fused multiply-add), so they are equal except where a wedge or tail test's
``exp``/``log`` differs in the last bit between NumPy and libm.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.kernel import JIT_OPTIONS
from driftlab.noise.counter import MAX_COLUMNS, ZIG_HEIGHT, ZIG_QUICK, ZIG_R, ZIG_SCALE

_U = np.uint64
_M13_A, _M13_B = _U(0xBF58476D1CE4E5B9), _U(0x94D049BB133111EB)
_NASAM_A, _NASAM_B = _U(0x9E6C63D0676A9A99), _U(0x9E6D62D06F6A9A9B)
_COLS = _U(MAX_COLUMNS)
_TWO_53 = 2.0**-53
_S11, _S12, _S23, _S25, _S27, _S30, _S31, _S39, _S47, _S17, _S51 = (
    _U(11), _U(12), _U(23), _U(25), _U(27), _U(30), _U(31), _U(39), _U(47), _U(17), _U(51))
_CHAIN = _U(0x9E3779B97F4A7C15)
_BYTE, _ONE, _S8 = _U(0xFF), _U(1), _U(8)

_jit = numba.njit(**JIT_OPTIONS)
_inline = numba.njit(inline="always", **JIT_OPTIONS)


@_inline
def mix13(z):
    z = (z ^ (z >> _S30)) * _M13_A
    z = (z ^ (z >> _S27)) * _M13_B
    return z ^ (z >> _S31)


@_inline
def nasam(x):
    x = x ^ ((x >> _S25) | (x << _S39)) ^ ((x >> _S47) | (x << _S17))
    x = x * _NASAM_A
    x = x ^ (x >> _S23) ^ (x >> _S51)
    x = x * _NASAM_B
    return x ^ (x >> _S23) ^ (x >> _S51)


@_inline
def counter_word(frame, column):
    """``mix13(frame·2²⁴ + column)``: the same for every run, so a kernel computes it once per frame."""
    return mix13(_U(frame) * _COLS + _U(column))


@_inline
def word(key, counter):
    return nasam(key ^ counter)


@_inline
def uniform(key, counter):
    return uniform_of(word(key, counter))


@_inline
def uniform_of(b):
    """The uniform on [0, 1) of word ``b`` (its top 53 bits; converted as a signed integer, which is faster)."""
    return float(np.int64(b >> _S11)) * _TWO_53


@_inline
def open_uniform(key, counter):
    return float((word(key, counter) >> _S12) * _U(2) + _U(1)) * _TWO_53


@_inline
def next_word(b):
    return nasam(b + _CHAIN)


@_inline
def open_uniform_of(b):
    return float((b >> _S12) * _U(2) + _U(1)) * _TWO_53


@_jit
def _magnitude_slow(b, x, layer):
    """|normal| of a first word outside its layer's core rectangle (wedge or tail), as the reference."""
    while True:
        if layer == 0:
            t = b
            while True:
                t = next_word(t)
                e1 = -math.log(open_uniform_of(t)) / ZIG_R
                t = next_word(t)
                e2 = -math.log(open_uniform_of(t))
                if e2 + e2 > e1 * e1:
                    return ZIG_R + e1
        b = next_word(b)
        y = ZIG_HEIGHT[layer] + float(np.int64(b >> _S11)) * _TWO_53 * (ZIG_HEIGHT[layer + 1] - ZIG_HEIGHT[layer])
        if y < math.exp(-0.5 * x * x):
            return x
        b = next_word(b)
        layer = int(b & _BYTE)
        m = b >> _S12
        x = float(np.int64(m)) * ZIG_SCALE[layer]
        if m < ZIG_QUICK[layer]:
            return x


@_inline
def normal(key, counter):
    """The standard normal of stream ``key`` at ``counter`` (:func:`normal_of`)."""
    return normal_of(word(key, counter))


@_inline
def normal_of(b):
    """The ziggurat of :func:`driftlab.noise.counter.normal` from first word ``b``, step for step
    (the sign from the first word's bit 8, applied without a branch: the product by ±1 is exact)."""
    layer = int(b & _BYTE)
    m = b >> _S12
    x = float(np.int64(m)) * ZIG_SCALE[layer]
    if m >= ZIG_QUICK[layer]:
        x = _magnitude_slow(b, x, layer)
    return x * (1.0 - 2.0 * float(np.int64((b >> _S8) & _ONE)))


@_inline
def exponential(key, counter):
    return -math.log(open_uniform(key, counter))


@_jit
def fill(kind, keys, frame, out):
    """``out[i, c]`` = the number of ``kind`` (0 uniform, 1 normal, 2 exponential) of stream
    ``keys[i]`` at (``frame``, ``c``)."""
    n, width = out.shape
    for c in range(width):
        counter = counter_word(frame, c)
        for i in range(n):
            if kind == 0:
                out[i, c] = uniform(keys[i], counter)
            elif kind == 1:
                out[i, c] = normal(keys[i], counter)
            else:
                out[i, c] = exponential(keys[i], counter)


@_jit
def words(keys, frame, out):
    """``out[i, c]`` = the uint64 word of stream ``keys[i]`` at (``frame``, ``c``)."""
    n, width = out.shape
    for c in range(width):
        counter = counter_word(frame, c)
        for i in range(n):
            out[i, c] = word(keys[i], counter)

"""driftlab.simd: every vector operation is the lane's scalar operation, to the bit (NumPy's on the same values)."""

import numba
import numpy as np
import pytest

from driftlab import simd

LANES = simd.LANES


@numba.njit
def _arithmetic(a, b, out):
    for i in range(0, a.shape[0], LANES):
        x, y = simd.load(a, i), simd.load(b, i)
        simd.store(out, (0, i), x + y)
        simd.store(out, (1, i), x - y)
        simd.store(out, (2, i), x * y)
        simd.store(out, (3, i), x / y)
        simd.store(out, (4, i), -x)
        simd.store(out, (5, i), 2.5 * x - y * 0.5)  # numbers broadcast
        simd.store(out, (6, i), simd.where(x < y, x, y))
        simd.store(out, (7, i), simd.maximum(x, y))
        simd.store(out, (8, i), simd.where(x >= 0.0, 1.0, -1.0))


def test_float_arithmetic_selects_and_maximum_are_numpys():
    rng = np.random.default_rng(3)
    a, b = rng.normal(0.0, 10.0, (2, 8 * LANES))
    b[::5] = a[::5]  # ties for the maximum and the comparisons
    out = np.empty((9, a.size))
    _arithmetic(a, b, out)
    expected = [a + b, a - b, a * b, a / b, -a, 2.5 * a - b * 0.5, np.where(a < b, a, b), np.where(b > a, b, a),
                np.where(a >= 0.0, 1.0, -1.0)]
    for got, want in zip(out, expected):
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


@numba.njit
def _conversions(x, as32, back, truncated, floored, bits, rebuilt):
    for i in range(0, x.shape[0], LANES):
        v = simd.load(x, i)
        single = simd.to_f32(v)
        simd.store(as32, i, single)
        simd.store(back, i, simd.to_f64(single))
        simd.store(truncated, i, simd.to_i32(single))
        simd.store(floored, i, simd.floor(single))
        b = simd.bits(v)
        simd.store(bits, i, (b >> 52) & 0x7FF)
        simd.store(rebuilt, i, simd.from_bits(b | 0))


def test_conversions_floor_and_bit_casts_are_numpys():
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.normal(0.0, 1e3, 6 * LANES), [0.5, -0.5, 1.5, -1.5, 1e-40, -0.0, 3.0, 2.0**31 - 200]])
    x = x[: x.size - x.size % LANES]
    single, back, floored = np.empty(x.size, np.float32), np.empty(x.size), np.empty(x.size, np.float32)
    truncated, exponent, rebuilt = np.empty(x.size, np.int32), np.empty(x.size, np.int64), np.empty(x.size)
    _conversions(x, single, back, truncated, floored, exponent, rebuilt)
    np.testing.assert_array_equal(single.view(np.int32), x.astype(np.float32).view(np.int32))
    np.testing.assert_array_equal(back, x.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(truncated, x.astype(np.float32).astype(np.int32))
    np.testing.assert_array_equal(floored, np.floor(x.astype(np.float32)))
    np.testing.assert_array_equal(exponent, (x.view(np.int64) >> 52) & 0x7FF)
    np.testing.assert_array_equal(rebuilt.view(np.int64), x.view(np.int64))


@numba.njit
def _lanes(x, table, index, picked, first, any_negative, all_negative):
    for i in range(0, x.shape[0], LANES):
        v = simd.load(x, i)
        simd.store(picked, i, simd.gather(table, simd.load(index, i)))
        first[i // LANES] = simd.lane(v, 0)
        any_negative[i // LANES] = simd.any_lane(v < 0.0)
        all_negative[i // LANES] = simd.all_lanes(v < 0.0)


def test_lanes_gather_and_mask_reductions():
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 1.0, (4, LANES))
    x[1] = -np.abs(x[1])  # every lane negative
    x[2] = np.abs(x[2])  # none
    x[3] = np.abs(x[3])
    x[3, LANES - 1] = -1.0  # only the last
    x = x.ravel()
    table = rng.random(50)
    index = rng.integers(0, 50, x.size)
    picked, first = np.empty(x.size), np.empty(4)
    any_negative, all_negative = np.empty(4, bool), np.empty(4, bool)
    _lanes(x, table, index, picked, first, any_negative, all_negative)
    np.testing.assert_array_equal(picked, table[index])
    np.testing.assert_array_equal(first, x[::LANES])
    blocks = x.reshape(4, LANES) < 0.0
    np.testing.assert_array_equal(any_negative, blocks.any(axis=1))
    np.testing.assert_array_equal(all_negative, blocks.all(axis=1))
    assert any_negative[3] and not all_negative[3] and all_negative[1] and not any_negative[2]


@numba.njit
def _rows(m, k, a, i):
    return simd.lane(simd.load(m, (k, a, i)), 1)


def test_loads_index_every_axis_and_reject_what_they_cannot_load():
    m = np.arange(3 * 2 * 4 * LANES, dtype=np.float64).reshape(3, 2, 4 * LANES)
    assert _rows(m, 2, 1, LANES) == m[2, 1, LANES + 1]

    @numba.njit
    def load_strided(x):
        return simd.lane(simd.load(x, 0), 0)

    with pytest.raises(numba.core.errors.TypingError, match="contiguous"):
        load_strided(np.zeros(4 * LANES)[::2])


@numba.njit
def _pairs(points, out):
    for i in range(0, points.shape[0], LANES):
        x, y = simd.load_pairs(points, i)
        simd.store_pairs(out, i, y * 2.0, x)


def test_pairs_are_an_n_by_2_arrays_columns_and_go_back_in_place():
    for dtype in (np.float64, np.float32):
        points = np.random.default_rng(6).normal(0.0, 1.0, (3 * LANES, 2)).astype(dtype)
        out = np.full((4 * LANES, 2), -7.0, dtype)  # a last block the loop does not reach stays as it was
        _pairs(points, out)
        np.testing.assert_array_equal(out[: 3 * LANES, 0], points[:, 1] * dtype(2.0))
        np.testing.assert_array_equal(out[: 3 * LANES, 1], points[:, 0])
        assert (out[3 * LANES:] == -7.0).all()

    @numba.njit
    def pairs_of_a_vector(x):
        return simd.lane(simd.load_pairs(x, 0)[0], 0)

    with pytest.raises(numba.core.errors.TypingError, match=r"\(N, 2\)"):
        pairs_of_a_vector(np.zeros(4 * LANES))

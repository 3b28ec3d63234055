"""A counter-based random generator: the numbers of (stream key, frame, column), NumPy reference.

The simulated arena draws its random numbers by *address* rather than in sequence: the number
a run gets at a draw site, frame and column is a hash of those, so it does not depend on
which other runs share the batch, nor on whether the site was drawn in the frames before
(:class:`~driftlab.experiments.run_streams.RunStreams`).  The same functions, compiled, run
inside the fused per-frame kernels (:mod:`driftlab.noise.counter_kernel`); this module is the
NumPy definition they are tested equal to.

The hash (64-bit words, all arithmetic modulo 2⁶⁴):

- a **run key** ``R`` folds the run's entropy words ``w₀, w₁, …`` (its seed and a hash of
  its configuration): ``h ← nasam(h ⊕ mix13(w_j + j))`` from ``h = 0``;
- a **site key** ``S`` is the first 8 bytes of BLAKE2b of the site's name;
- a **stream key** ``K = nasam(R ⊕ mix13(S))``, one per (run, site);
- the **bits** at (frame ``f``, column ``c``) are ``nasam(K ⊕ mix13(f·2²⁴ + c))``.

``mix13`` is Stafford's variant 13 of the MurmurHash3 finaliser (SplitMix64's output
function) and ``nasam`` is Pelle Evensen's "not another strange avalanche mixer" (2020),
both bijections of 64-bit words.  NASAM was built to be a counter-based generator on its own:
``nasam(counter · γ)`` passes PractRand beyond 2⁴⁵ bytes for every increment γ tried,
including the pathological ones that break SplitMix64 — so fed with already-scrambled
counters it has a wide margin.  Philox4x32-10 (Salmon et al. 2011, NumPy's and cuRAND's
counter-based generator) is the textbook choice, but costs four times as much per number in
the fused loop (≈ 9 ns against ≈ 2 ns per uniform measured here) for no quality the
simulation can see.  The within-stream counters are distinct (``frame < 2⁴⁰``, ``column <
2²⁴``) and every stage is a bijection, so a stream never repeats a word.

From the bits:

- **uniform** on [0, 1): the top 53 bits, ``(b >> 11)·2⁻⁵³`` (NumPy's convention);
- **open uniform** on (0, 1): ``(2·(b >> 12) + 1)·2⁻⁵³``, never 0 or 1 and symmetric
  (``1 − u`` is exact);
- **normal**: the ziggurat of Marsaglia and Tsang (2000), 256 layers, exact: bits 0–7 pick
  the layer, bits 12–63 the abscissa, bit 8 (of the first word) the sign; about 1 % of the draws fall outside a
  layer's core rectangle and need more words, chained as ``nasam(b + γ)`` from the first
  (γ the golden-ratio increment), so a normal still has an address of its own (its first
  word) and needs no other stream.  The fast path is integer arithmetic and one product, so
  NumPy and numba agree bit for bit except where a tail or wedge test's ``exp``/``log``
  differs in the last bit between NumPy and libm.  (An inverse-CDF transform, AS 241, was
  tried first: exact too, but ≈ 17 ns against ≈ 3 ns per normal in the fused loop.)
- **exponential**: ``−log(u)`` of the open uniform.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

from driftlab.errors import DriftlabError

#: Bits of the column in a counter (``counter = frame·2**COLUMN_BITS + column``).
COLUMN_BITS = 24
MAX_COLUMNS = 1 << COLUMN_BITS
MAX_FRAME = 1 << (64 - COLUMN_BITS)

_U = np.uint64
_M13_A, _M13_B = _U(0xBF58476D1CE4E5B9), _U(0x94D049BB133111EB)
_NASAM_A, _NASAM_B = _U(0x9E6C63D0676A9A99), _U(0x9E6D62D06F6A9A9B)
_TWO_53 = 2.0**-53

# The ziggurat of the half-normal density f(x) = exp(−x²/2) (Marsaglia & Tsang 2000): 256 layers of
# equal area V, the base one [0, X₀] (its rectangle [0, R] and the tail beyond R), layer i the
# rectangle [0, Xᵢ] × [f(Xᵢ), f(Xᵢ₊₁)], X₁ = R, X₂₅₆ = 0.
ZIG_LAYERS = 256
ZIG_R = 3.6541528853610088
_CHAIN = _U(0x9E3779B97F4A7C15)


def _ziggurat() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import math

    f = lambda x: math.exp(-0.5 * x * x)  # noqa: E731
    v = ZIG_R * f(ZIG_R) + math.sqrt(math.pi / 2) * math.erfc(ZIG_R / math.sqrt(2))
    x = [v / f(ZIG_R), ZIG_R]
    for _ in range(2, ZIG_LAYERS):
        x.append(math.sqrt(-2.0 * math.log(v / x[-1] + f(x[-1]))))
    x.append(0.0)
    edges = np.array(x)
    scale = edges[:-1] * 2.0**-52  # x = m·scale for the 52-bit integer m
    quick = np.array([int(edges[i + 1] / edges[i] * 2.0**52) for i in range(ZIG_LAYERS)], dtype=np.uint64)
    heights = np.array([f(e) for e in x])
    heights[-1] = 1.0
    return scale, quick, heights


#: Per layer: ``Xᵢ·2⁻⁵²``, the quick-accept bound ``⌊2⁵²·Xᵢ₊₁/Xᵢ⌋`` and (257 entries) ``f(Xᵢ)``.
ZIG_SCALE, ZIG_QUICK, ZIG_HEIGHT = _ziggurat()


def mix13(z: np.ndarray) -> np.ndarray:
    """Stafford's Mix13 (SplitMix64's finaliser) of uint64 words."""
    z = np.asarray(z, dtype=np.uint64)
    z = (z ^ (z >> _U(30))) * _M13_A
    z = (z ^ (z >> _U(27))) * _M13_B
    return z ^ (z >> _U(31))


def _ror(x: np.ndarray, r: int) -> np.ndarray:
    return (x >> _U(r)) | (x << _U(64 - r))


def nasam(x: np.ndarray) -> np.ndarray:
    """Evensen's NASAM mixer of uint64 words."""
    x = np.asarray(x, dtype=np.uint64)
    x = x ^ _ror(x, 25) ^ _ror(x, 47)
    x = x * _NASAM_A
    x = x ^ (x >> _U(23)) ^ (x >> _U(51))
    x = x * _NASAM_B
    return x ^ (x >> _U(23)) ^ (x >> _U(51))


def _limbs(word: int) -> list[int]:
    """A non-negative Python int as 64-bit limbs (one limb below 2**64)."""
    if word < 0:
        raise DriftlabError(f"run key words must be non-negative integers, got {word}")
    limbs = [word & 0xFFFFFFFFFFFFFFFF]
    word >>= 64
    while word:
        limbs.append(word & 0xFFFFFFFFFFFFFFFF)
        word >>= 64
    return limbs


def run_hashes(run_keys: Sequence[Sequence[int]] | np.ndarray) -> np.ndarray:
    """``(N,)`` uint64 run keys ``R`` of N runs' entropy words (module docstring).

    Equal word lists give equal keys.  Words of 2**64 or more are split into 64-bit limbs
    (low first), each counted as a word.
    """
    try:
        words = np.asarray(run_keys, dtype=np.uint64)
        if words.ndim != 2:  # (a negative or huge word raises OverflowError)
            raise ValueError
    except (ValueError, OverflowError, TypeError):
        return np.concatenate([_fold(np.array([_flatten(k)], dtype=np.uint64)) for k in run_keys])
    return _fold(words)


def _flatten(key: Sequence[int]) -> list[int]:
    return [limb for word in key for limb in _limbs(int(word))]


def _fold(words: np.ndarray) -> np.ndarray:
    h = np.zeros(words.shape[0], dtype=np.uint64)
    for j in range(words.shape[1]):
        h = nasam(h ^ mix13(words[:, j] + _U(j)))
    return h


def site_hash(name: str) -> np.uint64:
    """The site key ``S`` of a site's name: BLAKE2b's first 8 bytes (stable across processes)."""
    return np.uint64(int.from_bytes(hashlib.blake2b(name.encode("utf-8"), digest_size=8).digest(), "little"))


def stream_keys(runs: np.ndarray, site: np.uint64) -> np.ndarray:
    """``(N,)`` uint64 stream keys ``K`` of runs ``R`` (:func:`run_hashes`) at one site."""
    return nasam(np.asarray(runs, dtype=np.uint64) ^ mix13(np.array([site], dtype=np.uint64)))


def check_counter(frame: int, width: int) -> None:
    """DriftlabError unless ``frame < 2**40`` and ``width <= 2**24`` (the counter's fields)."""
    if not 0 <= frame < MAX_FRAME or not 0 <= width <= MAX_COLUMNS:
        raise DriftlabError(f"counter out of range: frame {frame} (< 2**40), {width} columns (<= 2**24)")


def counter_words(frame: int, width: int) -> np.ndarray:
    """``(width,)`` uint64 ``mix13(frame·2²⁴ + column)`` of one frame's columns."""
    check_counter(frame, width)
    return mix13(np.uint64(frame) * np.uint64(MAX_COLUMNS) + np.arange(width, dtype=np.uint64))


def bits(keys: np.ndarray, frame: int, width: int) -> np.ndarray:
    """``(N, width)`` uint64 words of streams ``keys`` at ``frame``, columns ``0 … width − 1``."""
    return nasam(np.asarray(keys, dtype=np.uint64)[:, None] ^ counter_words(frame, width)[None, :])


def uniform(words: np.ndarray) -> np.ndarray:
    """Uniforms on [0, 1) from the top 53 bits of ``words``."""
    return (words >> _U(11)).astype(np.float64) * _TWO_53


def open_uniform(words: np.ndarray) -> np.ndarray:
    """Uniforms on (0, 1), ``(2·(b >> 12) + 1)·2⁻⁵³``."""
    return ((words >> _U(12)) * _U(2) + _U(1)).astype(np.float64) * _TWO_53


def next_word(words: np.ndarray) -> np.ndarray:
    """The next word of a draw that needs more than one (ziggurat rejections): ``nasam(b + γ)``."""
    return nasam(np.asarray(words, dtype=np.uint64) + _CHAIN)


def normal(words: np.ndarray) -> np.ndarray:
    """Standard normals from ``words``: the ziggurat (module docstring), more words chained by :func:`next_word`."""
    w = np.asarray(words, dtype=np.uint64).ravel().copy()
    out = np.empty(w.shape)
    todo = np.arange(w.size)
    sign = ((w >> _U(8)) & _U(1)).astype(bool)  # the first word's: independent of the magnitude's bits
    while todo.size:
        b = w[todo]
        layer = (b & _U(0xFF)).astype(np.intp)
        m = b >> _U(12)
        x = m.astype(np.float64) * ZIG_SCALE[layer]
        quick = m < ZIG_QUICK[layer]
        out[todo[quick]] = x[quick]
        base = ~quick & (layer == 0)
        tail = todo[base]
        t = w[tail]
        while tail.size:  # beyond R (Marsaglia 1964): R + e₁/R with e₁, e₂ exponential and 2e₂ > (e₁/R)²
            t = next_word(t)
            e1 = -np.log(open_uniform(t)) / ZIG_R
            t = next_word(t)
            e2 = -np.log(open_uniform(t))
            ok = e2 + e2 > e1 * e1
            out[tail[ok]] = ZIG_R + e1[ok]
            tail, t = tail[~ok], t[~ok]
        wedge = ~quick & (layer > 0)
        b, x, layer, todo = next_word(b[wedge]), x[wedge], layer[wedge], todo[wedge]
        y = ZIG_HEIGHT[layer] + uniform(b) * (ZIG_HEIGHT[layer + 1] - ZIG_HEIGHT[layer])
        ok = y < np.exp(-0.5 * x * x)
        out[todo[ok]] = x[ok]
        todo = todo[~ok]
        w[todo] = next_word(b[~ok])
    return np.where(sign, -out, out).reshape(np.shape(words))


def exponential(words: np.ndarray) -> np.ndarray:
    """Standard exponentials from ``words`` (``−log`` of the open uniform)."""
    return -np.log(open_uniform(words))


def draw(kind: str, keys: np.ndarray, frame: int, width: int) -> np.ndarray:
    """``(N, width)`` numbers of ``kind`` ("uniform", "normal", "exponential") of streams ``keys`` at ``frame``."""
    transform = {"uniform": uniform, "normal": normal, "exponential": exponential}[kind]
    return transform(bits(keys, frame, width))


def is_counter_streams(rng: object) -> bool:
    """Whether ``rng`` hands out stream keys (``site_keys(name)`` and ``frame``), as
    :class:`~driftlab.experiments.run_streams.RunStreams` does, for the fused kernels."""
    return callable(getattr(rng, "site_keys", None))


def site(rng: object, name: str) -> dict[str, str]:
    """The keyword arguments that name a draw's site ``name`` on counter-based streams, and
    nothing on a plain ``numpy.random.Generator``: ``rng.standard_normal(n, **site(rng, "robot.slip"))``."""
    return {"site": name} if is_counter_streams(rng) else {}

"""Per-run random streams for a vectorised batch: a run's numbers do not depend on its batch.

:func:`~driftlab.experiments.arena_sim.simulate_arena` advances many runs as one batch, and its
models (:class:`~driftlab.robot.model.SpheroModel`, :class:`~driftlab.camera.CameraModel`)
draw with shape ``(N, ...)``.  With a plain NumPy generator, run *i*'s numbers would depend on
how many runs share the batch, and on the others' state (the robot model draws its start kick
only in the steps in which *some* robot starts).  A seed sweep batches many seeds' grids
together, or splits one grid across workers, so that would make results depend on the
executor.

:class:`RunStreams` stands in for the generator.  Every number has an **address**: the run,
the draw **site**, the **frame** (:meth:`RunStreams.tick` once per frame) and the column (the
position within the run's row), and is a hash of it — the counter-based generator of
:mod:`driftlab.noise.counter` (NASAM over Mix13-scrambled counters; normals by the
ziggurat).  Run *i*'s values at (site, frame, column) depend on its key (:func:`run_entropy`
of its seed and configuration), the site and the frame only: not on the batch, its size, the
other runs, or whether the site was drawn in other frames; and nothing has to be drawn and
thrown away to keep that so.

**Sites.**  A draw names its site with the keyword ``site="robot.slip"`` (the models do):
the name is the stream, stable across edits of the code.  Without a name the site is the
calling function and the text of the calling line (and the kind of number), as before — so
editing that line changes its numbers; calls from the same site in one frame get the
suffixes ``@1``, ``@2``…  A named site gives one row per frame: drawing it twice in a frame
gives the same numbers (a model that steps twice per frame must :meth:`~RunStreams.tick`).
The fused kernels take a named site's stream keys (:meth:`RunStreams.site_keys`) and the
frame, and compute the same numbers themselves.
"""

from __future__ import annotations

import functools
import hashlib
import linecache
import sys
from collections.abc import Sequence
from math import prod

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.kernel import fused
from driftlab.noise import counter

#: Kept for importers: the streams used to be drawn in blocks of this many frames.  Counter-based
#: streams have no blocks; a frame may be skipped at no cost.
BLOCK_FRAMES = 256

_KINDS = {"uniform": 0, "normal": 1, "exponential": 2}


@functools.lru_cache(maxsize=4096)
def _words(text: str) -> tuple[int, int]:
    """Two 32-bit words of a stable hash of ``text`` (Python's ``hash`` is salted per process)."""
    digest = hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(digest[:4], "little"), int.from_bytes(digest[4:], "little")


def run_entropy(seed: int, key: Sequence[object]) -> list[int]:
    """The entropy of one run's streams: its seed and a stable hash of its configuration ``key``."""
    return [int(seed), *_words(repr(tuple(key)))]


class RunStreams:
    """A ``numpy.random.Generator`` look-alike for a batch of runs, each drawing from its own streams.

    It offers the methods the arena's models call — ``standard_normal``, ``normal``, ``random``,
    ``uniform``, ``standard_exponential`` and ``integers`` — for sizes whose leading axis is
    the batch (one row per run), each with an optional ``site`` name (module docstring);
    :meth:`tick` starts the next frame.

    Args:
        run_keys: per run, its entropy (:func:`run_entropy`): equal keys give equal numbers.
            A list of integer lists, or an ``(N, W)`` integer array.
    """

    def __init__(self, run_keys: Sequence[Sequence[int]] | np.ndarray) -> None:
        if len(run_keys) == 0:
            raise DriftlabError("RunStreams needs at least one run")
        self._runs = counter.run_hashes(run_keys)
        self._n = len(self._runs)
        self._frame = 0
        self._keys: dict[str, np.ndarray] = {}
        self._names: dict[tuple, str] = {}
        self._used: dict[tuple, int] = {}  # unnamed call site -> calls in the current frame

    @property
    def n_runs(self) -> int:
        return self._n

    @property
    def frame(self) -> int:
        """The current frame (0 until the first :meth:`tick`)."""
        return self._frame

    def tick(self, frames: int = 1) -> None:
        """The next frame (or ``frames`` frames on: what a kernel that drew them itself ran)."""
        self._frame += frames
        self._used.clear()

    def site_keys(self, site: str) -> np.ndarray:
        """``(N,)`` uint64 stream keys of the named ``site`` (for kernels computing the numbers themselves)."""
        keys = self._keys.get(site)
        if keys is None:
            keys = self._keys[site] = counter.stream_keys(self._runs, counter.site_hash(site))
        return keys

    # -- the Generator methods the models call -------------------------------------------------

    def standard_normal(self, size: int | tuple[int, ...], *, site: str | None = None) -> np.ndarray:
        return self._draw("normal", size, site)

    def normal(self, loc: float = 0.0, scale: float = 1.0, size: int | tuple[int, ...] = (), *,
               site: str | None = None) -> np.ndarray:
        return loc + np.asarray(scale) * self._draw("normal", size, site)

    def random(self, size: int | tuple[int, ...], *, site: str | None = None) -> np.ndarray:
        return self._draw("uniform", size, site)

    def uniform(self, low: object = 0.0, high: object = 1.0, size: int | tuple[int, ...] = (), *,
                site: str | None = None) -> np.ndarray:
        low_, high_ = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        return low_ + (high_ - low_) * self._draw("uniform", size, site)

    def standard_exponential(self, size: int | tuple[int, ...], *, site: str | None = None) -> np.ndarray:
        return self._draw("exponential", size, site)

    def integers(self, low: int, high: int | None = None, size: int | tuple[int, ...] = (), *,
                 site: str | None = None) -> np.ndarray:
        low_, high_ = (0, low) if high is None else (low, high)
        u = self._draw("uniform", size, site)
        return np.minimum(low_ + np.floor(u * (high_ - low_)).astype(np.int64), high_ - 1)

    # -- machinery --------------------------------------------------------------------------------

    def _site_name(self, code: object, line: int, kind: str) -> str:
        """``function|source line|kind``: stable across processes and machines, and across
        edits that only move the line (the line number is the fallback without the source)."""
        key = (code, line, kind)
        name = self._names.get(key)
        if name is None:
            text = linecache.getline(code.co_filename, line).strip() or f"line {line}"  # type: ignore[attr-defined]
            name = f"{code.co_qualname}|{text}|{kind}"  # type: ignore[attr-defined]
            taken = set(self._names.values())
            base, k = name, 1
            while name in taken:  # two identical lines in one function
                k += 1
                name = f"{base}#{k}"
            self._names[key] = name
        return name

    def _draw(self, kind: str, size: int | tuple[int, ...], site: str | None) -> np.ndarray:
        shape = (size,) if isinstance(size, (int, np.integer)) else tuple(size)
        if not shape or shape[0] != self._n:
            raise DriftlabError(f"RunStreams draws one row per run: size {shape} must start with {self._n}")
        if site is None:
            caller = sys._getframe(2)
            call = (caller.f_code, caller.f_lineno, kind)
            repeat = self._used.get(call, 0)
            self._used[call] = repeat + 1
            site = self._site_name(*call) + (f"@{repeat}" if repeat else "")
        keys = self.site_keys(site)
        width = prod(shape[1:])
        if fused():
            import driftlab.noise.counter_kernel as counter_kernel

            counter.check_counter(self._frame, width)
            out = np.empty((self._n, width))
            counter_kernel.fill(_KINDS[kind], keys, self._frame, out)
            return out.reshape(shape)
        return counter.draw(kind, keys, self._frame, width).reshape(shape)

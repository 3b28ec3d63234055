"""Which implementation of the per-frame arena step runs: the fused kernels or the NumPy reference.

The simulated arena's hot loops (the robot model, the camera, the controller, the pass
detector, the random streams) each exist twice: a NumPy reference, written for reading, and a
fused loop compiled with numba, written for speed.  The two are tested equal on seeded
scenarios; the NumPy one is the definition.  The fused kernels run unless the environment says
otherwise::

    DRIFTLAB_KERNEL=numpy driftlab reproduce arena     # the reference

Kernels live in modules of their own (``*_kernel.py``) that import numba at the top; callers
import them only when :func:`kernel_name` is ``"numba"``, so numba's import cost is paid only
where a kernel runs.  Every kernel is compiled with :data:`JIT_OPTIONS`.

**Small batches run the reference.**  A per-frame step over a few robots (``driftlab drive``, the
ROS ``sphero_calc`` node: one to ten Spheros at 15–30 frames/s) costs well under a millisecond
in NumPy, and a kernel's first call in a process loads it from numba's cache or, on a new
machine, compiles it for seconds — a stall in the middle of a drive, with the robot rolling on
its last command.  So a step over fewer than :data:`FUSED_MIN_BATCH` robots runs the NumPy
reference unless a kernel was asked for by name (``DRIFTLAB_KERNEL=numba`` or
:func:`use_kernel`); :func:`fused` with the batch size decides.  The simulated arena's whole
frame loop (decision 27 in ``docs/decisions.md``) is fused at every size: there a kernel saves
Python's cost of every frame.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from driftlab.errors import DriftlabError

#: The implementations, the default first.
KERNELS = ("numba", "numpy")
#: Options of every ``numba.njit`` in the project: compiled once per machine (on-disk cache),
#: the GIL released, IEEE arithmetic as NumPy's (no fastmath: the reference must be matched).
JIT_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

#: The per-frame steps (robot model, camera, controller, pass stream, learner bank) run their
#: kernels from this many robots on; below it the NumPy reference (module docstring).  Measured
#: on this project's 2-core VM: a session step over 2 robots takes ≈ 0.6 ms in NumPy.
FUSED_MIN_BATCH = 64

#: :func:`use_kernel`'s choice, per thread (and asyncio task): one thread's simulation that names
#: its kernel does not change what another thread runs.
_override: ContextVar[str | None] = ContextVar("driftlab_kernel", default=None)


def kernel_name() -> str:
    """``"numba"`` or ``"numpy"``: :func:`use_kernel`'s choice, else ``$DRIFTLAB_KERNEL``, else numba."""
    name = _override.get() or os.environ.get("DRIFTLAB_KERNEL", KERNELS[0]).strip().lower() or KERNELS[0]
    if name not in KERNELS:
        raise DriftlabError(f"DRIFTLAB_KERNEL={name!r} is not one of {', '.join(KERNELS)}")
    return name


def fused(batch: int | None = None) -> bool:
    """Whether the numba kernels run: :func:`kernel_name` is ``"numba"`` and, for a step over
    ``batch`` robots, there are at least :data:`FUSED_MIN_BATCH` of them or a kernel was asked
    for by name (module docstring)."""
    if kernel_name() != "numba":
        return False
    return batch is None or batch >= FUSED_MIN_BATCH or _named()


def _named() -> bool:
    """Whether the kernel in force was chosen by name (:func:`use_kernel`, ``$DRIFTLAB_KERNEL``)."""
    return _override.get() is not None or bool(os.environ.get("DRIFTLAB_KERNEL", "").strip())


@contextmanager
def use_kernel(name: str) -> Iterator[None]:
    """Run the enclosed code (in this thread) with kernel ``name``, at every batch size (tests
    compare the two this way; the simulated arena names its kernel so)."""
    if name not in KERNELS:
        raise DriftlabError(f"unknown kernel {name!r}; expected one of {', '.join(KERNELS)}")
    token = _override.set(name)
    try:
        yield
    finally:
        _override.reset(token)


def at_every_size(function: Callable) -> Callable:
    """Decorator: ``function`` runs with the kernel in force named (:func:`use_kernel`), so that
    each of its steps runs that kernel whatever its batch size (the simulated arena's runs give
    the same numbers in a batch of 6 and of 600)."""

    @functools.wraps(function)
    def named(*args, **kwargs):
        with use_kernel(kernel_name()):
            return function(*args, **kwargs)

    return named

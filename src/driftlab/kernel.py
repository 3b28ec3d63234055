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
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from driftlab.errors import DriftlabError

#: The implementations, the default first.
KERNELS = ("numba", "numpy")
#: Options of every ``numba.njit`` in the project: compiled once per machine (on-disk cache),
#: the GIL released, IEEE arithmetic as NumPy's (no fastmath: the reference must be matched).
JIT_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

_override: str | None = None


def kernel_name() -> str:
    """``"numba"`` or ``"numpy"``: :func:`use_kernel`'s choice, else ``$DRIFTLAB_KERNEL``, else numba."""
    name = _override or os.environ.get("DRIFTLAB_KERNEL", KERNELS[0]).strip().lower() or KERNELS[0]
    if name not in KERNELS:
        raise DriftlabError(f"DRIFTLAB_KERNEL={name!r} is not one of {', '.join(KERNELS)}")
    return name


def fused() -> bool:
    """Whether the numba kernels run (:func:`kernel_name` is ``"numba"``)."""
    return kernel_name() == "numba"


@contextmanager
def use_kernel(name: str) -> Iterator[None]:
    """Run the enclosed code with kernel ``name`` (tests compare the two this way)."""
    global _override
    if name not in KERNELS:
        raise DriftlabError(f"unknown kernel {name!r}; expected one of {', '.join(KERNELS)}")
    before, _override = _override, name
    try:
        yield
    finally:
        _override = before

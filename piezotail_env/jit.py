"""All numba flags of the package, in one place (every ``@njit`` uses ``JIT_OPTIONS``)."""

from __future__ import annotations

from typing import Literal, TypedDict

__all__ = ["JIT_OPTIONS"]


class _JitOptions(TypedDict):
    """The keyword arguments of ``njit`` used here (typed, so ``njit(**JIT_OPTIONS)`` type-checks)."""

    cache: bool
    fastmath: bool
    nogil: bool
    error_model: Literal["python", "numpy"]


#: ``fastmath`` lets LLVM vectorise the Biot-Savart inner loop (about 2x); results agree with the
#: plain-numpy twins in ``tests/naive.py`` to ~1e-13. ``cache`` keeps the compiled kernels on disk.
JIT_OPTIONS: _JitOptions = {"cache": True, "fastmath": True, "nogil": True, "error_model": "numpy"}

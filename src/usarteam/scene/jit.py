"""The scene generator's compiled kernels' switch (as :mod:`usarteam.world.jit` for the world).

The generator's hot loops (rubble placement with its connectivity checks, the rasterising of
rubble objects) have two implementations: the numpy/Python reference in
:mod:`usarteam.scene.generator` and :mod:`usarteam.scene.render`, and numba kernels in
:mod:`usarteam.scene.kernels` that draw from the same ``numpy.random.Generator`` (numba runs
numpy's own algorithms on the generator's bit stream) in the same order and run the same
floating-point operations, so that a scene is the same bit for bit either way
(``tests/test_scene_digests.py`` checks both against pinned digests).

The kernels are used when :func:`enabled` is true: numba importable and the environment
variable ``USARTEAM_NUMBA`` not ``"0"`` (the switch :mod:`usarteam.world.jit` reads too).
:func:`numpy_only` switches them off for a block. Kernels are compiled on first use and cached
on disk (``cache=True``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import Any

try:  # pragma: no cover - exercised by whichever of the two is installed
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

__all__ = ["available", "enabled", "njit", "numpy_only"]

_ENV = "USARTEAM_NUMBA"
_state = {"on": _numba is not None and os.environ.get(_ENV, "1") != "0"}


def available() -> bool:
    """Whether numba is installed."""
    return _numba is not None


def enabled() -> bool:
    """Whether the scene kernels run (numba installed, not switched off)."""
    return _state["on"]


@contextlib.contextmanager
def numpy_only() -> Iterator[None]:
    """Run the block with the numpy/Python implementations (the reference) only."""
    before = _state["on"]
    _state["on"] = False
    try:
        yield
    finally:
        _state["on"] = before


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` with numba (``nopython``, cached, no fast-math: IEEE results), or
    return it unchanged when numba is missing (then :func:`enabled` is false)."""
    if _numba is None:  # pragma: no cover
        return func
    return _numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(func)

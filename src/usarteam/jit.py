"""The one switch of usarteam's compiled kernels: numba where it is installed, numpy otherwise.

The scene generator (:mod:`usarteam.scene.jit`), the world's sensing pipeline
(:mod:`usarteam.world.jit`) and the env step (``usarteam.envs._kernels``) each keep a numpy
reference and a numba kernel per hot loop; all of them read this switch, so
:func:`numpy_only` turns every kernel off at once. The kernels are used when :func:`enabled`
is true: numba importable and the environment variable ``USARTEAM_NUMBA`` not ``"0"``.
Kernels are compiled on first use (a run compiles only what it calls) and cached on disk next
to the sources (``cache=True``: once per checkout, then ~0.1 s per process); helpers called only
from other kernels are inlined into them (``njit(inline=True)``).

This module imports nothing of usarteam, so any layer may use it.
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
    """Whether the numba kernels run (numba installed, not switched off)."""
    return _state["on"]


@contextlib.contextmanager
def numpy_only() -> Iterator[None]:
    """Run the block with the numpy implementations (the reference) only."""
    before = _state["on"]
    _state["on"] = False
    try:
        yield
    finally:
        _state["on"] = before


def njit(func: Callable[..., Any] | None = None, *, inline: bool = False) -> Any:
    """Compile ``func`` with numba (``nopython``, cached, no fast-math: IEEE results), or
    return it unchanged when numba is missing (then :func:`enabled` is false and the caller's
    numpy path runs instead).

    ``@njit(inline=True)`` marks a helper that other kernels call: numba inlines its body
    into theirs (``inline="always"``), so it is not compiled on its own unless Python calls
    it too (each compiled function costs a fixed part of a second on the first run)."""
    if func is None:
        return lambda f: njit(f, inline=inline)
    if _numba is None:  # pragma: no cover
        return func
    return _numba.njit(
        cache=True,
        nogil=True,
        fastmath=False,
        error_model="numpy",
        inline="always" if inline else "never",
    )(func)

"""The compiled kernels' switch: numba where it is installed, the numpy code otherwise.

The hot loops of the sensing pipeline (the world step and visibility lookup, the depth
points, the plane fit per cell, the team-map merge, visits and bumps, the planners' frontiers
and distance map) have two implementations: vectorised numpy (the reference) and a numba
kernel that runs the very same floating-point operations in the same order, one call per stage
instead of a fixed number of numpy calls per scan (a scan holds a few robots, so numpy's
per-call cost dominated). The results are bit-identical (``tests/test_jit_kernels_exact.py``
and ``tests/test_pipeline_kernels_exact.py`` run both on the same inputs and compare every
byte).

The switch is :mod:`usarteam.jit` (one for every kernel of the package), re-exported here:
:func:`enabled` (numba importable and ``USARTEAM_NUMBA`` not ``"0"``), :func:`numpy_only`
(every kernel off for a block: tests, comparisons) and :func:`njit`.
"""

from usarteam.jit import available, enabled, njit, numpy_only

__all__ = ["available", "enabled", "njit", "numpy_only"]

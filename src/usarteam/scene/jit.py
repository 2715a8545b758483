"""The scene generator's compiled kernels' switch (as :mod:`usarteam.world.jit` for the world).

The generator's hot loops (rubble placement with its connectivity checks, the rasterising of
rubble objects) have two implementations: the numpy/Python reference in
:mod:`usarteam.scene.generator` and :mod:`usarteam.scene.render`, and numba kernels in
:mod:`usarteam.scene.kernels` that draw from the same ``numpy.random.Generator`` (numba runs
numpy's own algorithms on the generator's bit stream) in the same order and run the same
floating-point operations, so that a scene is the same bit for bit either way
(``tests/test_scene_digests.py`` checks both against pinned digests).

The switch is :mod:`usarteam.jit` (one for every kernel of the package), re-exported here:
:func:`enabled` (numba importable and ``USARTEAM_NUMBA`` not ``"0"``), :func:`numpy_only`
(every kernel off for a block, the world's too) and :func:`njit`.
"""

from usarteam.jit import available, enabled, njit, numpy_only

__all__ = ["available", "enabled", "njit", "numpy_only"]

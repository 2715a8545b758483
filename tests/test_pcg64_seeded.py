"""``usarteam.pcg64.seeded_words``: numpy's ``PCG64(seed)`` state, without the bit generator."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam import jit, pcg64

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")

_EDGES = [0, 1, 2, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**62, 2**63 - 2, 2**63 - 1, 12345]


def test_seeded_words_are_numpys() -> None:
    rng = np.random.default_rng(20261225)
    seeds = _EDGES + [int(s) for s in rng.integers(0, 2**63 - 1, 3000)]
    seeds += [int(s) for s in rng.integers(0, 2**32, 1000)]
    for seed in seeds:
        want = pcg64.state_words(np.random.PCG64(seed).state)
        got = pcg64.seeded_words(seed)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert (got == want).all(), seed


def test_seeded_words_numpy_int_seed() -> None:
    for seed in (np.int64(7), np.uint64(2**40 + 3)):
        want = pcg64.state_words(np.random.PCG64(int(seed)).state)
        assert (pcg64.seeded_words(seed) == want).all()

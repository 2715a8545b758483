"""The inline PCG64 (``usarteam.pcg64``) draws numpy's words and leaves numpy's state."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam import jit, pcg64

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


def _kernels() -> dict:
    """Small kernels drawing ``n`` values of each kind from the words ``st`` (updated)."""
    import numba

    @numba.njit
    def words64(st, n):
        out = np.empty(n, dtype=np.uint64)
        s = pcg64.load(st)
        for i in range(n):
            out[i], s = pcg64.next64(s)
        pcg64.store(st, s)
        return out

    @numba.njit
    def words32(st, n):
        out = np.empty(n, dtype=np.uint32)
        s = pcg64.load(st)
        for i in range(n):
            out[i], s = pcg64.next32(s)
        pcg64.store(st, s)
        return out

    @numba.njit
    def doubles(st, n):
        out = np.empty(n, dtype=np.float64)
        s = pcg64.load(st)
        for i in range(n):
            out[i], s = pcg64.next_double(s)
        pcg64.store(st, s)
        return out

    @numba.njit
    def bounded(st, spans):
        out = np.empty(spans.shape[0], dtype=np.uint64)
        s = pcg64.load(st)
        for i in range(spans.shape[0]):
            out[i], s = pcg64.bounded(s, spans[i])
        pcg64.store(st, s)
        return out

    @numba.njit
    def shuffle(st, x):
        s = pcg64.load(st)
        for i in range(x.shape[0] - 1, 0, -1):
            j, s = pcg64.interval(s, np.uint64(i))
            x[i], x[j] = x[j], x[i]
        pcg64.store(st, s)

    @numba.njit
    def block(st, base, turns):
        """``pcg64.outputs`` of ``turns`` rounds after ``st`` into a fresh array at ``base``,
        and the state of the last one."""
        w64 = np.zeros(base + pcg64.BLOCK_STATES * turns + 1, dtype=np.uint64)
        add = np.empty(pcg64.N_ADDENDS, dtype=np.uint64)
        pcg64.block_addends(st[2], st[3], add)
        last = np.empty(2, dtype=np.uint64)
        pcg64.outputs(w64, base, turns, st[0], st[1], add, last)
        return w64, last

    return {
        "block": block,
        "words64": words64,
        "words32": words32,
        "doubles": doubles,
        "bounded": bounded,
        "shuffle": shuffle,
    }


@pytest.fixture(scope="module")
def k() -> dict:
    return _kernels()


def _pair(seed: int, odd: bool) -> tuple[np.random.Generator, np.ndarray]:
    """A generator and its words; ``odd``: after one 32-bit draw (a half kept)."""
    rng = np.random.default_rng(seed)
    if odd:
        rng.random(dtype=np.float32)
    return rng, pcg64.words(rng)


@pytest.mark.parametrize("odd", [False, True])
def test_words_and_state_as_numpys(k: dict, odd: bool) -> None:
    for seed in (0, 1, 12345):
        rng, st = _pair(seed, odd)
        got = k["words64"](st, 1000)
        assert np.array_equal(got, rng.bit_generator.random_raw(1000))
        back = np.random.default_rng()
        pcg64.restore(back, st)
        assert back.bit_generator.state == rng.bit_generator.state

        rng, st = _pair(seed, odd)
        got = k["words32"](st, 1001)
        assert np.array_equal(got, rng.integers(0, 1 << 32, size=1001, dtype=np.uint32))
        pcg64.restore(back, st)
        assert back.bit_generator.state == rng.bit_generator.state

        rng, st = _pair(seed, odd)
        assert np.array_equal(k["doubles"](st, 1000), rng.random(1000))
        pcg64.restore(back, st)
        assert back.bit_generator.state == rng.bit_generator.state


@pytest.mark.parametrize("odd", [False, True])
def test_bounded_integers_as_numpys(k: dict, odd: bool) -> None:
    """Lemire's rejection on the 32-bit stream and its 64-bit path (``integers(0, span +
    1)``, one at a time), spans where rejection is frequent included."""
    spans = np.array(
        [
            *(0, 1, 2, 6, 12, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFE, 0xFFFFFFFF, 0xFFFFFFFF + 5),
            *(1 << 62, 3 << 62, (1 << 64) - 2, (1 << 64) - 1),
        ],
        dtype=np.uint64,
    )
    spans = np.tile(spans, 50)
    for seed in (3, 4):
        rng, st = _pair(seed, odd)
        got = k["bounded"](st, spans)
        # numpy's uint64 integers(0, span + 1): the same algorithms for the same spans
        want = [rng.integers(0, int(s) + 1, dtype=np.uint64) for s in spans]
        assert got.tolist() == [int(v) for v in want]
        back = np.random.default_rng()
        pcg64.restore(back, st)
        assert back.bit_generator.state == rng.bit_generator.state


def test_interval_shuffles_as_numpys(k: dict) -> None:
    """The masked rejection (``random_interval``) of ``Generator.shuffle``."""
    for n in (1, 2, 5, 33, 1000):
        rng, st = _pair(n, True)
        x = np.arange(n, dtype=np.int64)
        k["shuffle"](st, x)
        assert np.array_equal(x, rng.permutation(n))
        back = np.random.default_rng()
        pcg64.restore(back, st)
        assert back.bit_generator.state == rng.bit_generator.state


def test_blocks_of_outputs_are_numpys_words(k: dict) -> None:
    """:func:`pcg64.outputs`: the next ``32 * turns`` 64-bit words in order, from ``base``
    on (nothing written around them), and the state after the last."""
    for seed in (0, 5, 2**63 + 11):
        for base, turns in ((0, 1), (1, 2), (3, 9)):
            rng = np.random.default_rng(seed)
            rng.random(3)
            w64, last = k["block"](pcg64.words(rng), base, turns)
            n = pcg64.BLOCK_STATES * turns
            assert not w64[:base].any() and w64[base + n] == 0
            assert np.array_equal(w64[base : base + n], rng.bit_generator.random_raw(n))
            state = rng.bit_generator.state["state"]["state"]
            assert (int(last[0]) << 64) | int(last[1]) == state


def test_the_words_of_another_bit_generator_are_refused() -> None:
    with pytest.raises(ValueError, match="not a PCG64"):
        pcg64.words(np.random.Generator(np.random.MT19937(0)))


def test_the_bit_generators_c_state_is_read_and_written_in_place() -> None:
    """``bg_load`` reads a ``Generator``'s bit generator state (the buffered half
    included), draws on the registers are numpy's, and ``bg_store`` leaves the generator
    where numpy's own draws would: the same state dict and the same draws after."""
    import numba

    assert pcg64.raw_state_matches()

    @numba.njit
    def read(rng):
        return pcg64.bg_load(rng.bit_generator)

    @numba.njit
    def small_draws(rng, n, span):
        bg = rng.bit_generator
        s = pcg64.bg_load(bg)
        out = np.empty(n, dtype=np.uint64)
        for i in range(n):
            out[i], s = pcg64.bounded(s, np.uint64(span))
        pcg64.bg_store(bg, s)
        return out

    for seed, warm, n in ((0, 0, 1), (1, 3, 1000), (2, 1, 999), (3, 2, 7)):
        rng, ref = np.random.default_rng(seed), np.random.default_rng(seed)
        for g in (rng, ref):
            g.integers(0, 5, size=warm)  # an odd count leaves a buffered half
        st = rng.bit_generator.state
        expected = (
            st["state"]["state"] >> 64,
            st["state"]["state"] & (2**64 - 1),
            st["state"]["inc"] >> 64,
            st["state"]["inc"] & (2**64 - 1),
            st["has_uint32"],
            st["uinteger"],
        )
        assert tuple(int(w) for w in read(rng)) == expected
        got = small_draws(rng, n, 8).astype(np.int64) - 4
        np.testing.assert_array_equal(got, ref.integers(-4, 5, size=n))
        assert rng.bit_generator.state == ref.bit_generator.state
        np.testing.assert_array_equal(rng.random(5), ref.random(5))

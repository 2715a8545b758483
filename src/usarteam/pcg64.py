"""numpy's PCG64 inline in numba kernels: the same words as ``numpy.random.PCG64``, no calls.

A ``numpy.random.Generator`` handed to a numba kernel draws through its bit generator's
function pointers (one indirect call per word, about 10 ns). Here the generator's state is
handed over as words (:func:`words`), stepped by the kernel in registers, and written back
(:func:`restore`), so the generator ends where numpy's own draws would leave it.

PCG64 (numpy's ``pcg64.h``) is a 128-bit LCG, ``state = state * MULTIPLIER + inc (mod
2^128)``, with the XSL-RR output of the new state: the 64-bit xor of its halves rotated right
by its top 6 bits. The LCG step is an LLVM ``i128`` multiply-add (:func:`_lcg_step`, a numba
intrinsic: three 64-bit multiplies) rather than 64-bit halves split into 32-bit limbs.

Two forms of the state:

- the *words* ``uint64 [6]`` ``[state_hi, state_lo, inc_hi, inc_lo, has_uint32,
  uinteger]`` (:data:`N_WORDS`): the Python-side hand-over, an array a kernel keeps across
  calls;
- the *registers* ``(state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger)``, a tuple
  of six ``uint64`` a loop threads through the draws (:func:`load` from the words,
  :func:`store` back): ``word, s = next32(s)``.

A kernel that draws many words can step several states at once instead: :func:`jump` moves
a state ``k`` steps on in one multiply-add (by :func:`multiplier_power` and
:func:`increment_sum`), so ``k`` interleaved chains, each ``k`` steps at a time, give the
states of consecutive words without the latency of one chain of steps, and :func:`output`
is the word of a state.

The draws are numpy's: :func:`next64` (``pcg64_next64``), :func:`next32` (``pcg64_next32``:
the low half of a new 64-bit output, its high half kept for the next call),
:func:`next_double` (``(next64 >> 11) * 2^-53``), and on them :func:`bounded` (the draw of
``Generator.integers`` for 64-bit integers: :func:`bounded32`, Lemire's rejection on the
32-bit stream, or :func:`bounded64`, its 64-bit path) and :func:`interval` (the masked
rejection of ``Generator.shuffle``).
``tests/test_pcg64.py`` compares every one with numpy's.

This module imports nothing of usarteam but :mod:`usarteam.jit`, so every layer may use it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from usarteam.jit import njit

__all__ = [
    "MULTIPLIER",
    "N_WORDS",
    "bounded",
    "bounded32",
    "bounded64",
    "increment_sum",
    "interval",
    "jump",
    "load",
    "multiplier_power",
    "next32",
    "next64",
    "next_double",
    "output",
    "restore",
    "state_words",
    "store",
    "words",
]

MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341
"""PCG64's 128-bit LCG multiplier (numpy's ``PCG_DEFAULT_MULTIPLIER_128``)."""

N_WORDS = 6
"""Length of the words form: ``[state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger]``."""

_U64 = (1 << 64) - 1

try:  # the step as an LLVM i128 multiply-add (the kernels run only with numba)
    from llvmlite import ir as _ir
    from numba import types as _types
    from numba.extending import intrinsic as _intrinsic
except ImportError:  # pragma: no cover - without numba no kernel draws from here
    _intrinsic = None


if _intrinsic is not None:

    @_intrinsic
    def _lcg_step(typingctx: Any, state_hi: Any, state_lo: Any, inc_hi: Any, inc_lo: Any) -> Any:
        """``state * MULTIPLIER + inc (mod 2^128)`` on 64-bit halves: ``(hi, lo)`` of the
        new state. The halves are widened to one ``i128`` (LLVM lowers its multiply by the
        constant to one full 64x64 multiply and two low ones)."""
        u64 = _types.uint64
        sig = _types.UniTuple(u64, 2)(u64, u64, u64, u64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            i128 = _ir.IntType(128)
            shift = _ir.Constant(i128, 64)
            vals = [
                context.cast(builder, v, t, u64) for v, t in zip(args, signature.args, strict=True)
            ]
            s_hi, s_lo, i_hi, i_lo = (builder.zext(v, i128) for v in vals)
            state = builder.or_(builder.shl(s_hi, shift), s_lo)
            inc = builder.or_(builder.shl(i_hi, shift), i_lo)
            new = builder.add(builder.mul(state, _ir.Constant(i128, MULTIPLIER)), inc)
            lo = builder.trunc(new, _ir.IntType(64))
            hi = builder.trunc(builder.lshr(new, shift), _ir.IntType(64))
            return context.make_tuple(builder, signature.return_type, (hi, lo))

        return sig, codegen

    @_intrinsic
    def _mul_hi64(typingctx: Any, a: Any, b: Any) -> Any:
        """The high 64 bits of the 128-bit product ``a * b`` of two ``uint64``."""
        u64 = _types.uint64
        sig = u64(u64, u64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            i128 = _ir.IntType(128)
            x, y = (
                builder.zext(context.cast(builder, v, t, u64), i128)
                for v, t in zip(args, signature.args, strict=True)
            )
            prod = builder.mul(x, y)
            return builder.trunc(builder.lshr(prod, _ir.Constant(i128, 64)), _ir.IntType(64))

        return sig, codegen

    @_intrinsic
    def _mul_add128(
        typingctx: Any, a_hi: Any, a_lo: Any, b_hi: Any, b_lo: Any, c_hi: Any, c_lo: Any
    ) -> Any:
        """``a * b + c (mod 2^128)`` on 64-bit halves: ``(hi, lo)`` (LLVM ``i128``, three
        64-bit multiplies)."""
        u64 = _types.uint64
        sig = _types.UniTuple(u64, 2)(u64, u64, u64, u64, u64, u64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            i128 = _ir.IntType(128)
            shift = _ir.Constant(i128, 64)
            vals = [
                builder.zext(context.cast(builder, v, t, u64), i128)
                for v, t in zip(args, signature.args, strict=True)
            ]
            a, b, c = (builder.or_(builder.shl(vals[k], shift), vals[k + 1]) for k in (0, 2, 4))
            new = builder.add(builder.mul(a, b), c)
            lo = builder.trunc(new, _ir.IntType(64))
            hi = builder.trunc(builder.lshr(new, shift), _ir.IntType(64))
            return context.make_tuple(builder, signature.return_type, (hi, lo))

        return sig, codegen

else:  # pragma: no cover

    def _lcg_step(state_hi: int, state_lo: int, inc_hi: int, inc_lo: int) -> tuple[int, int]:
        """The step in Python integers (no kernel runs without numba)."""
        state = (int(state_hi) << 64) | int(state_lo)
        new = (state * MULTIPLIER + ((int(inc_hi) << 64) | int(inc_lo))) & ((1 << 128) - 1)
        return np.uint64(new >> 64), np.uint64(new & _U64)

    def _mul_hi64(a: int, b: int) -> np.uint64:
        """The high half of ``a * b`` in Python integers."""
        return np.uint64((int(a) * int(b)) >> 64)

    def _mul_add128(
        a_hi: int, a_lo: int, b_hi: int, b_lo: int, c_hi: int, c_lo: int
    ) -> tuple[int, int]:
        """``a * b + c (mod 2^128)`` in Python integers."""
        a = (int(a_hi) << 64) | int(a_lo)
        b = (int(b_hi) << 64) | int(b_lo)
        new = (a * b + ((int(c_hi) << 64) | int(c_lo))) & ((1 << 128) - 1)
        return np.uint64(new >> 64), np.uint64(new & _U64)


_ZERO = np.uint64(0)
_ONE = np.uint64(1)
_M32 = np.uint64(0xFFFFFFFF)


# ----------------------------------------------------------------------- the registers form


@njit(inline=True)
def load(st: np.ndarray) -> tuple:
    """The registers form of the words ``st`` (``uint64 [6]``)."""
    return st[0], st[1], st[2], st[3], st[4], st[5]


@njit(inline=True)
def store(st: np.ndarray, s: tuple) -> None:
    """Write the registers ``s`` back to the words ``st`` (the increment never changes)."""
    st[0] = s[0]
    st[1] = s[1]
    st[4] = s[4]
    st[5] = s[5]


@njit(inline=True)
def next64(s: tuple) -> tuple:
    """numpy's ``pcg64_next64``: ``(uint64 word, s)`` (the buffered half is kept)."""
    sh, sl, ih, il, has, buf = s
    hi, lo = _lcg_step(sh, sl, ih, il)
    x = hi ^ lo
    rot = hi >> np.uint64(58)
    value = (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))
    return value, (hi, lo, ih, il, has, buf)


@njit(inline=True)
def next32(s: tuple) -> tuple:
    """numpy's ``pcg64_next32``: ``(uint32 word, s)``, the buffered high half of the last
    64-bit output if there is one, else the low half of a new one (its high half kept)."""
    sh, sl, ih, il, has, buf = s
    if has != _ZERO:
        return np.uint32(buf), (sh, sl, ih, il, _ZERO, buf)
    value, s = next64(s)
    return np.uint32(value & _M32), (s[0], s[1], ih, il, _ONE, value >> np.uint64(32))


@njit(inline=True)
def next_double(s: tuple) -> tuple:
    """numpy's ``pcg64_next_double``: ``(float64 in [0, 1), s)``, ``(next64 >> 11) * 2^-53``."""
    value, s = next64(s)
    return np.float64(value >> np.uint64(11)) * (1.0 / 9007199254740992.0), s


@njit(inline=True)
def bounded32(s: tuple, span: np.uint32) -> tuple:
    """numpy's ``buffered_bounded_lemire_uint32``: ``(uint64 in [0, span], s)`` for ``span <
    0xFFFFFFFF``, by Lemire's multiply-and-reject on :func:`next32`."""
    excl = np.uint64(np.uint32(span) + np.uint32(1))
    word, s = next32(s)
    m = np.uint64(word) * excl
    leftover = m & _M32
    if leftover < excl:
        threshold = np.uint64((np.uint32(0xFFFFFFFF) - np.uint32(span)) % np.uint32(excl))
        while leftover < threshold:
            word, s = next32(s)
            m = np.uint64(word) * excl
            leftover = m & _M32
    return m >> np.uint64(32), s


@njit(inline=True)
def bounded64(s: tuple, span: np.uint64) -> tuple:
    """numpy's ``bounded_lemire_uint64``: ``(uint64 in [0, span], s)`` for ``span <
    2^64 - 1``, by Lemire's multiply-and-reject on :func:`next64`."""
    excl = np.uint64(span) + _ONE
    x, s = next64(s)
    leftover = x * excl
    if leftover < excl:
        threshold = (np.uint64(_U64) - np.uint64(span)) % excl
        while leftover < threshold:
            x, s = next64(s)
            leftover = x * excl
    return _mul_hi64(x, excl), s


@njit(inline=True)
def bounded(s: tuple, span: np.uint64) -> tuple:
    """numpy's ``random_bounded_uint64`` (unmasked), the draw of ``Generator.integers(low,
    low + span + 1)`` for 64-bit integers: ``(uint64 in [0, span], s)``; no draw for ``span
    == 0``, one 32-bit word for ``span == 0xFFFFFFFF``, one 64-bit word for ``2^64 - 1``,
    else :func:`bounded32` or :func:`bounded64`."""
    span = np.uint64(span)
    if span == _ZERO:
        return _ZERO, s
    if span < _M32:
        return bounded32(s, np.uint32(span))
    if span == _M32:
        word, s = next32(s)
        return np.uint64(word), s
    if span == np.uint64(_U64):
        return next64(s)
    return bounded64(s, span)


@njit(inline=True)
def interval(s: tuple, max_value: np.uint64) -> tuple:
    """numpy's ``random_interval``: ``(uint64 in [0, max_value], s)`` by masked rejection
    (32-bit words up to ``0xFFFFFFFF``, else 64-bit), as ``Generator.shuffle`` draws."""
    max_value = np.uint64(max_value)
    if max_value == _ZERO:
        return _ZERO, s
    mask = max_value
    for k in (1, 2, 4, 8, 16, 32):
        mask |= mask >> np.uint64(k)
    if max_value <= _M32:
        word, s = next32(s)
        value = np.uint64(word) & mask
        while value > max_value:
            word, s = next32(s)
            value = np.uint64(word) & mask
        return value, s
    value, s = next64(s)
    value &= mask
    while value > max_value:
        value, s = next64(s)
        value &= mask
    return value, s


# ------------------------------------------------------------------ several steps at once


def multiplier_power(k: int) -> tuple[np.uint64, np.uint64]:
    """``MULTIPLIER ** k (mod 2^128)`` as ``(hi, lo)``: the multiplier of ``k`` steps at
    once (:func:`jump`)."""
    m = pow(MULTIPLIER, int(k), 1 << 128)
    return np.uint64(m >> 64), np.uint64(m & _U64)


@njit(inline=True)
def increment_sum(inc_hi: np.uint64, inc_lo: np.uint64, k: int) -> tuple:
    """The addend of ``k`` steps at once (:func:`jump`): ``inc * (M^(k-1) + ... + M + 1)``,
    the state ``k`` steps on from zero; ``(hi, lo)``."""
    hi, lo = _ZERO, _ZERO
    for _ in range(k):
        hi, lo = _lcg_step(hi, lo, inc_hi, inc_lo)
    return hi, lo


@njit(inline=True)
def jump(
    state_hi: np.uint64,
    state_lo: np.uint64,
    mul_hi: np.uint64,
    mul_lo: np.uint64,
    add_hi: np.uint64,
    add_lo: np.uint64,
) -> tuple:
    """``state * mul + add (mod 2^128)``, ``(hi, lo)``: with ``mul`` of
    :func:`multiplier_power` and ``add`` of :func:`increment_sum` for the same ``k``, the
    state ``k`` steps on (``k = 1``: one step, as :func:`next64` takes)."""
    return _mul_add128(mul_hi, mul_lo, state_hi, state_lo, add_hi, add_lo)


@njit(inline=True)
def output(state_hi: np.uint64, state_lo: np.uint64) -> np.uint64:
    """The 64-bit word of a state (XSL-RR, as :func:`next64` returns for the state it steps
    to): the xor of its halves rotated right by its top 6 bits."""
    x = state_hi ^ state_lo
    rot = state_hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


# ------------------------------------------------------------------- hand-over with numpy


def state_words(state: dict) -> np.ndarray:
    """A PCG64 ``bit_generator.state`` dict as the words ``uint64 [6]``."""
    if state.get("bit_generator") != "PCG64":
        raise ValueError(f"not a PCG64 state: {state.get('bit_generator')!r}")
    s, inc = int(state["state"]["state"]), int(state["state"]["inc"])
    return np.array(
        [s >> 64, s & _U64, inc >> 64, inc & _U64, state["has_uint32"], state["uinteger"]],
        dtype=np.uint64,
    )


def words(rng: np.random.Generator | np.random.PCG64) -> np.ndarray:
    """The words ``uint64 [6]`` of a PCG64 generator (or bit generator)'s state, for a kernel
    to draw from in its place; :func:`restore` hands the state back."""
    bit_generator = getattr(rng, "bit_generator", rng)
    return state_words(bit_generator.state)


def restore(rng: np.random.Generator | np.random.PCG64, st: np.ndarray) -> None:
    """Set the state of ``rng`` (a PCG64 generator or bit generator) to the words ``st``:
    it then draws on from where the kernel stopped."""
    bit_generator = getattr(rng, "bit_generator", rng)
    hi, lo, inc_hi, inc_lo, has, buf = (int(v) for v in st[:N_WORDS])
    bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (hi << 64) | lo, "inc": (inc_hi << 64) | inc_lo},
        "has_uint32": has,
        "uinteger": buf,
    }

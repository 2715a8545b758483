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

A kernel handed the ``Generator`` itself can also run a loop of draws on the registers:
:func:`bg_load` reads them from the bit generator's C state (``rng.bit_generator`` in the
kernel) and :func:`bg_store` writes them back, so the draws before and after the loop go on
through the bit generator as usual (:func:`raw_state_matches` checks numpy's layout).

A kernel that wants many consecutive words takes them in blocks instead: :func:`outputs`
writes the 64-bit outputs of the next ``32 * turns`` states to an array. Its 32 consecutive
states (:data:`BLOCK_STATES`) step 32 steps at a time, as four LLVM vectors of 8 lanes (the
multiply on 32-bit limbs), so no step waits on the one before as in a chain of single steps;
its addends come from :func:`block_addends`.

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
    "BLOCK_STATES",
    "MULTIPLIER",
    "N_ADDENDS",
    "N_WORDS",
    "bg_load",
    "bg_store",
    "block_addends",
    "bounded",
    "bounded32",
    "bounded64",
    "increment_sum",
    "interval",
    "load",
    "next32",
    "next64",
    "next_double",
    "outputs",
    "raw_state_matches",
    "restore",
    "seeded_words",
    "state_words",
    "store",
    "words",
]

MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341
"""PCG64's 128-bit LCG multiplier (numpy's ``PCG_DEFAULT_MULTIPLIER_128``)."""

N_WORDS = 6
"""Length of the words form: ``[state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger]``."""

_U64 = (1 << 64) - 1

_LANES = 8  # lanes of one vector of :func:`outputs` (64-bit; 512 bits)
_VECTORS = 4  # its independent vectors: a step's latency is hidden behind the others'

BLOCK_STATES = _LANES * _VECTORS
"""States :func:`outputs` steps at once (its ``turns`` count whole rounds of them)."""

N_ADDENDS = 2 * _LANES + 4
"""Length of :func:`block_addends`'s array: the addends of 1..8 steps (``hi [0:8]``, ``lo
[8:16]``), of 8 steps (``[16:18]``) and of :data:`BLOCK_STATES` steps (``[18:20]``)."""

try:  # the step as an LLVM i128 multiply-add (the kernels run only with numba)
    from llvmlite import ir as _ir
    from numba import types as _types
    from numba.core import cgutils as _cgutils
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

    def _bg_pointers(context: Any, builder: Any, bg_type: Any, bg: Any) -> tuple:
        """``(pcg, flags)``: an ``i64*`` to the ``pcg64_random_t`` (``state`` low, high,
        ``inc`` low, high) and an ``i32*`` over ``pcg64_state`` (``has_uint32`` at 2,
        ``uinteger`` at 3) of the bit generator ``bg``."""
        i64, i32 = _ir.IntType(64), _ir.IntType(32)
        proxy = _cgutils.create_struct_proxy(bg_type)(context, builder, value=bg)
        base = builder.inttoptr(proxy.state_address, i64.as_pointer())
        pcg = builder.inttoptr(builder.load(base), i64.as_pointer())
        return pcg, builder.bitcast(base, i32.as_pointer())

    @_intrinsic
    def bg_load(typingctx: Any, bg: Any) -> Any:
        """The registers form read from the C state of a numba-typed PCG64 bit generator
        (``rng.bit_generator``): numpy's ``pcg64_state`` (``{pcg64_random_t *pcg_state; int
        has_uint32; uint32_t uinteger}``, its ``pcg_state`` two native ``__uint128_t``:
        ``state``, ``inc``). :func:`raw_state_matches` checks that layout against the
        generator's ``state`` dict."""
        if not isinstance(bg, _types.NumPyRandomBitGeneratorType):
            return None
        u64 = _types.uint64
        sig = _types.UniTuple(u64, 6)(bg)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            i64, i32 = _ir.IntType(64), _ir.IntType(32)
            pcg, flags = _bg_pointers(context, builder, signature.args[0], args[0])
            has = builder.zext(builder.load(builder.gep(flags, [_ir.Constant(i32, 2)])), i64)
            buf = builder.zext(builder.load(builder.gep(flags, [_ir.Constant(i32, 3)])), i64)
            lo, hi, ilo, ihi = (
                builder.load(builder.gep(pcg, [_ir.Constant(i32, k)])) for k in range(4)
            )
            return context.make_tuple(builder, signature.return_type, (hi, lo, ihi, ilo, has, buf))

        return sig, codegen

    @_intrinsic
    def bg_store(typingctx: Any, bg: Any, s: Any) -> Any:
        """Write the registers ``s`` back to the C state :func:`bg_load` read (the state and
        the buffered half; the increment never changes)."""
        if not isinstance(bg, _types.NumPyRandomBitGeneratorType):
            return None
        sig = _types.void(bg, s)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            i32 = _ir.IntType(32)
            words = [
                context.cast(builder, builder.extract_value(args[1], k), t, _types.uint64)
                for k, t in enumerate(signature.args[1])
            ]
            pcg, flags = _bg_pointers(context, builder, signature.args[0], args[0])
            builder.store(words[1], builder.gep(pcg, [_ir.Constant(i32, 0)]))
            builder.store(words[0], builder.gep(pcg, [_ir.Constant(i32, 1)]))
            builder.store(builder.trunc(words[4], i32), builder.gep(flags, [_ir.Constant(i32, 2)]))
            builder.store(builder.trunc(words[5], i32), builder.gep(flags, [_ir.Constant(i32, 3)]))
            return context.get_dummy_value()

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
    def outputs(
        typingctx: Any,
        w64: Any,
        base: Any,
        turns: Any,
        state_hi: Any,
        state_lo: Any,
        add: Any,
        last: Any,
    ) -> Any:
        """``w64[base + i]`` = the 64-bit output of the state ``i + 1`` steps after
        ``(state_hi, state_lo)`` (:func:`next64`'s words in order), for ``i < 32 * turns``
        (``turns >= 1``); ``last`` (``uint64 [2]``) gets the state of the last one
        ``(hi, lo)``. ``add``: :func:`block_addends` of the increment. The arrays are
        C-contiguous ``uint64``; ``w64`` holds ``base + 32 * turns`` at least (unchecked).

        The 32 states a round steps are four vectors of 8 lanes, states ``k + 1 .. k + 32``
        stepping 32 at a time; a lane's multiply by a constant is four 32x32 products (the
        low halves' 128-bit product) and two 64-bit ones (the cross terms)."""
        arrays = (w64, add, last)
        if not all(
            isinstance(a, _types.Array)
            and a.ndim == 1
            and a.layout == "C"
            and a.dtype == _types.uint64
            for a in arrays
        ):
            return None
        sig = _types.void(w64, base, turns, state_hi, state_lo, add, last)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return _outputs_codegen(context, builder, signature, args)

        return sig, codegen

    def _outputs_codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        """The LLVM code of :func:`outputs`."""
        i32, i64 = _ir.IntType(32), _ir.IntType(64)
        vec = _ir.VectorType(i64, _LANES)
        vec_ptr = vec.as_pointer()
        w_v, base_v, turns_v, sh_v, sl_v, add_v, last_v = args
        t_w, t_base, t_turns, t_sh, t_sl, t_add, t_last = signature.args

        def const(values: list[int]) -> Any:
            return _ir.Constant(vec, [int(v) for v in values])

        def splat(x: Any) -> Any:
            v = _ir.Constant(vec, _ir.Undefined)
            for k in range(_LANES):
                v = builder.insert_element(v, x, _ir.Constant(i32, k))
            return v

        def at(ptr: Any, offset: Any) -> Any:
            if isinstance(offset, int):
                offset = _ir.Constant(i64, offset)
            return builder.gep(ptr, [offset])

        def load_vec(ptr: Any, offset: int) -> Any:
            return builder.load(builder.bitcast(at(ptr, offset), vec_ptr), align=8)

        m32, s32 = const([0xFFFFFFFF] * _LANES), const([32] * _LANES)

        def mul_add(hi: Any, lo: Any, mults: list[int], c_hi: Any, c_lo: Any) -> tuple:
            """``(hi, lo) * mults[lane] + c (mod 2^128)``."""
            a_lo = [m & _U64 for m in mults]
            y0 = const([a & 0xFFFFFFFF for a in a_lo])
            y1 = const([a >> 32 for a in a_lo])
            x0, x1 = builder.and_(lo, m32), builder.lshr(lo, s32)
            p00, p01 = builder.mul(x0, y0), builder.mul(x0, y1)
            p10, p11 = builder.mul(x1, y0), builder.mul(x1, y1)
            mid = builder.add(builder.lshr(p00, s32), builder.and_(p01, m32))
            mid = builder.add(mid, builder.and_(p10, m32))
            lo64 = builder.or_(builder.and_(p00, m32), builder.shl(mid, s32))
            hi64 = builder.add(p11, builder.lshr(p01, s32))
            hi64 = builder.add(hi64, builder.add(builder.lshr(p10, s32), builder.lshr(mid, s32)))
            cross = builder.mul(hi, const(a_lo))
            cross = builder.add(cross, builder.mul(lo, const([m >> 64 for m in mults])))
            new_lo = builder.add(lo64, c_lo)
            carry = builder.zext(builder.icmp_unsigned("<", new_lo, lo64), vec)
            new_hi = builder.add(builder.add(hi64, cross), builder.add(c_hi, carry))
            return new_hi, new_lo

        def power(k: int) -> int:
            return pow(MULTIPLIER, k, 1 << 128)

        w_data = context.make_array(t_w)(context, builder, w_v).data
        add_data = context.make_array(t_add)(context, builder, add_v).data
        last_data = context.make_array(t_last)(context, builder, last_v).data
        base_i = context.cast(builder, base_v, t_base, _types.int64)
        turns_i = context.cast(builder, turns_v, t_turns, _types.int64)
        s_hi = splat(context.cast(builder, sh_v, t_sh, _types.uint64))
        s_lo = splat(context.cast(builder, sl_v, t_sl, _types.uint64))
        # The first vector: the states 1..8 steps on; each next one 8 steps on from it.
        hi, lo = mul_add(
            s_hi,
            s_lo,
            [power(k + 1) for k in range(_LANES)],
            load_vec(add_data, 0),
            load_vec(add_data, _LANES),
        )
        c8_hi, c8_lo = (splat(builder.load(at(add_data, 16 + k))) for k in (0, 1))
        cn_hi, cn_lo = (splat(builder.load(at(add_data, 18 + k))) for k in (0, 1))
        starts = [(hi, lo)]
        for _ in range(1, _VECTORS):
            hi, lo = mul_add(hi, lo, [power(_LANES)] * _LANES, c8_hi, c8_lo)
            starts.append((hi, lo))
        entry = builder.block
        loop = builder.append_basic_block("pcg64_outputs.loop")
        done = builder.append_basic_block("pcg64_outputs.done")
        builder.branch(loop)
        builder.position_at_end(loop)
        turn = builder.phi(i64)
        turn.add_incoming(_ir.Constant(i64, 0), entry)
        states = []
        for hi0, lo0 in starts:
            hi, lo = builder.phi(vec), builder.phi(vec)
            hi.add_incoming(hi0, entry)
            lo.add_incoming(lo0, entry)
            states.append((hi, lo))
        row = builder.add(base_i, builder.mul(turn, _ir.Constant(i64, BLOCK_STATES)))
        for g, (hi, lo) in enumerate(states):
            # XSL-RR, as next64
            x = builder.xor(hi, lo)
            rot = builder.lshr(hi, const([58] * _LANES))
            left = builder.and_(builder.sub(const([64] * _LANES), rot), const([63] * _LANES))
            word = builder.or_(builder.lshr(x, rot), builder.shl(x, left))
            ptr = at(w_data, builder.add(row, _ir.Constant(i64, _LANES * g)))
            builder.store(word, builder.bitcast(ptr, vec_ptr), align=8)
        for hi, lo in states:
            new_hi, new_lo = mul_add(hi, lo, [power(BLOCK_STATES)] * _LANES, cn_hi, cn_lo)
            hi.add_incoming(new_hi, loop)
            lo.add_incoming(new_lo, loop)
        next_turn = builder.add(turn, _ir.Constant(i64, 1))
        turn.add_incoming(next_turn, loop)
        builder.cbranch(builder.icmp_signed("<", next_turn, turns_i), loop, done)
        builder.position_at_end(done)
        lane = _ir.Constant(i32, _LANES - 1)
        builder.store(builder.extract_element(states[-1][0], lane), last_data)
        builder.store(builder.extract_element(states[-1][1], lane), at(last_data, 1))
        return context.get_dummy_value()

else:  # pragma: no cover

    def _lcg_step(state_hi: int, state_lo: int, inc_hi: int, inc_lo: int) -> tuple[int, int]:
        """The step in Python integers (no kernel runs without numba)."""
        state = (int(state_hi) << 64) | int(state_lo)
        new = (state * MULTIPLIER + ((int(inc_hi) << 64) | int(inc_lo))) & ((1 << 128) - 1)
        return np.uint64(new >> 64), np.uint64(new & _U64)

    def _mul_hi64(a: int, b: int) -> np.uint64:
        """The high half of ``a * b`` in Python integers."""
        return np.uint64((int(a) * int(b)) >> 64)

    def bg_load(bg: Any) -> tuple:
        """Kernels only (numba is not installed)."""
        raise RuntimeError("usarteam.pcg64.bg_load runs in numba kernels only")

    def bg_store(bg: Any, s: tuple) -> None:
        """Kernels only (numba is not installed)."""
        raise RuntimeError("usarteam.pcg64.bg_store runs in numba kernels only")

    def outputs(
        w64: np.ndarray,
        base: int,
        turns: int,
        state_hi: int,
        state_lo: int,
        add: np.ndarray,
        last: np.ndarray,
    ) -> None:
        """The words of the next ``32 * turns`` states, one step at a time (no kernel runs
        without numba)."""
        state = (int(state_hi) << 64) | int(state_lo)
        inc = int(add[0]) << 64 | int(add[_LANES])  # the addend of one step
        for i in range(BLOCK_STATES * int(turns)):
            state = (state * MULTIPLIER + inc) & ((1 << 128) - 1)
            hi, lo = state >> 64, state & _U64
            x, rot = hi ^ lo, hi >> 58
            w64[base + i] = ((x >> rot) | (x << ((64 - rot) & 63))) & _U64
        last[0], last[1] = state >> 64, state & _U64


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


# ----------------------------------------------------------------------------- the blocks


@njit(inline=True)
def increment_sum(inc_hi: np.uint64, inc_lo: np.uint64, k: int) -> tuple:
    """The addend of ``k`` steps at once: ``inc * (M^(k-1) + ... + M + 1)``, the state ``k``
    steps on from zero; ``(hi, lo)``."""
    hi, lo = _ZERO, _ZERO
    for _ in range(k):
        hi, lo = _lcg_step(hi, lo, inc_hi, inc_lo)
    return hi, lo


@njit(inline=True)
def block_addends(inc_hi: np.uint64, inc_lo: np.uint64, add: np.ndarray) -> None:
    """Fill ``add`` (``uint64 [N_ADDENDS]``) with the addends :func:`outputs` steps by, for
    the increment ``(inc_hi, inc_lo)``."""
    hi, lo = _ZERO, _ZERO
    for k in range(_LANES):
        hi, lo = _lcg_step(hi, lo, inc_hi, inc_lo)
        add[k] = hi
        add[_LANES + k] = lo
    add[2 * _LANES] = hi
    add[2 * _LANES + 1] = lo
    hi, lo = increment_sum(inc_hi, inc_lo, BLOCK_STATES)
    add[2 * _LANES + 2] = hi
    add[2 * _LANES + 3] = lo


# ------------------------------------------------------------------- hand-over with numpy


def raw_state_matches() -> bool:
    """Whether numpy's PCG64 keeps its C state as :func:`bg_load` and :func:`bg_store` read
    and write it (``pcg64_state``: a pointer to ``{__uint128_t state, inc}``, then
    ``has_uint32`` and ``uinteger`` as 32-bit words), checked on a fresh generator against its
    ``state`` dict; every pointer is checked to lie inside the generator object before it is
    read."""
    import ctypes

    bit = np.random.PCG64(20261225)
    np.random.Generator(bit).integers(0, 10)  # (a 32-bit draw: a buffered half)
    lo, hi = id(bit), id(bit) + type(bit).__basicsize__
    address = int(bit.ctypes.state_address)
    if not lo <= address <= hi - 16:
        return False
    head = (ctypes.c_uint64 * 2).from_address(address)
    if not lo <= int(head[0]) <= hi - 32:
        return False
    pcg = (ctypes.c_uint64 * 4).from_address(int(head[0]))
    st = bit.state
    return (
        (int(pcg[1]) << 64 | int(pcg[0])) == st["state"]["state"]
        and (int(pcg[3]) << 64 | int(pcg[2])) == st["state"]["inc"]
        and int(head[1]) & 0xFFFFFFFF == st["has_uint32"]
        and int(head[1]) >> 32 == st["uinteger"]
    )


def state_words(state: dict) -> np.ndarray:
    """A PCG64 ``bit_generator.state`` dict as the words ``uint64 [6]``."""
    if state.get("bit_generator") != "PCG64":
        raise ValueError(f"not a PCG64 state: {state.get('bit_generator')!r}")
    s, inc = int(state["state"]["state"]), int(state["state"]["inc"])
    return np.array(
        [s >> 64, s & _U64, inc >> 64, inc & _U64, state["has_uint32"], state["uinteger"]],
        dtype=np.uint64,
    )


def seeded_words(seed: int) -> np.ndarray:
    """The words ``uint64 [6]`` of ``numpy.random.PCG64(seed)`` for an int ``seed`` in
    ``[0, 2^63)``, computed without making the bit generator (:func:`_seeded_kernel`:
    ``SeedSequence(seed).generate_state(4, uint64)``, then PCG64's seeding)."""
    return _seeded_kernel(np.int64(seed))


_SS_INIT_A = np.uint64(0x43B0D7E5)  # numpy's SeedSequence constants (bit_generator.pyx)
_SS_MULT_A = np.uint64(0x931E8875)
_SS_INIT_B = np.uint64(0x8B51F9DD)
_SS_MULT_B = np.uint64(0x58F38DED)
_SS_MIX_L = np.uint64(0xCA01F9DD)
_SS_MIX_R = np.uint64(0x4973F715)
_M32 = np.uint64(0xFFFFFFFF)
_SHIFT16 = np.uint64(16)
_SHIFT32 = np.uint64(32)
_ONE = np.uint64(1)
_SHIFT63 = np.uint64(63)
_ZERO = np.uint64(0)


@njit
def _seeded_kernel(seed: np.int64) -> np.ndarray:
    """:func:`seeded_words`: numpy's ``SeedSequence`` of the entropy ``seed`` (its 32-bit
    words, least significant first: one below 2^32, else two; a pool of 4 mixed by the
    hash, 32-bit arithmetic in ``uint64`` masked), its ``generate_state(4, uint64)`` (8
    hashed words paired little-endian), then ``pcg64_set_seed``: ``inc = (words[2:4] << 1)
    | 1``, ``state = 0`` stepped, plus ``words[0:2]``, stepped."""
    s = np.uint64(seed)
    n_words = 1 if s <= _M32 else 2
    entropy = (s & _M32, s >> _SHIFT32)
    pool = np.empty(4, dtype=np.uint64)
    h = _SS_INIT_A
    for i in range(4):  # hashmix of each entropy word, of 0 past them
        v = entropy[i] if i < n_words else _ZERO
        v ^= h
        h = (h * _SS_MULT_A) & _M32
        v = (v * h) & _M32
        pool[i] = v ^ (v >> _SHIFT16)
    for i_src in range(4):  # every word mixed into every other
        for i_dst in range(4):
            if i_src != i_dst:
                v = pool[i_src] ^ h
                h = (h * _SS_MULT_A) & _M32
                v = (v * h) & _M32
                v ^= v >> _SHIFT16
                r = (_SS_MIX_L * pool[i_dst] - _SS_MIX_R * v) & _M32
                pool[i_dst] = r ^ (r >> _SHIFT16)
    out = np.zeros(N_WORDS, dtype=np.uint64)
    h = _SS_INIT_B
    for k in range(4):  # generate_state: two 32-bit words per 64-bit one
        word = _ZERO
        for half in range(2):
            v = pool[(2 * k + half) % 4] ^ h
            h = (h * _SS_MULT_B) & _M32
            v = (v * h) & _M32
            v ^= v >> _SHIFT16
            word |= v << (_SHIFT32 * np.uint64(half))
        out[k] = word
    inc_hi = (out[2] << _ONE) | (out[3] >> _SHIFT63)
    inc_lo = (out[3] << _ONE) | _ONE
    hi, lo = _lcg_step(_ZERO, _ZERO, inc_hi, inc_lo)
    lo2 = lo + out[1]
    hi = hi + out[0] + (_ONE if lo2 < lo else _ZERO)
    hi, lo = _lcg_step(hi, lo2, inc_hi, inc_lo)
    out[0], out[1], out[2], out[3] = hi, lo, inc_hi, inc_lo
    return out


def words(rng: np.random.Generator | np.random.PCG64) -> np.ndarray:
    """The words ``uint64 [6]`` of a PCG64 generator (or bit generator)'s state, for a kernel
    to draw from in its place; :func:`restore` hands the state back."""
    bit_generator = getattr(rng, "bit_generator", rng)
    return state_words(bit_generator.state)


def restore(rng: np.random.Generator | np.random.PCG64, st: np.ndarray) -> None:
    """Set the state of ``rng`` (a PCG64 generator or bit generator) to the words ``st``:
    it then draws on from where the kernel stopped."""
    bit_generator = getattr(rng, "bit_generator", rng)
    hi, lo, inc_hi, inc_lo, has, buf = st[:N_WORDS].tolist()  # (one call: Python ints)
    bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (hi << 64) | lo, "inc": (inc_hi << 64) | inc_lo},
        "has_uint32": has,
        "uinteger": buf,
    }

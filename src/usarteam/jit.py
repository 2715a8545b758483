"""The one switch of usarteam's compiled kernels: numba where it is installed, numpy otherwise.

The scene generator (:mod:`usarteam.scene.jit`), the world's sensing pipeline
(:mod:`usarteam.world.jit`) and the env step (``usarteam.envs._kernels``) each keep a numpy
reference and a numba kernel per hot loop; all of them read this switch, so
:func:`numpy_only` turns every kernel off at once. The kernels are used when :func:`enabled`
is true: numba importable and the environment variable ``USARTEAM_NUMBA`` not ``"0"``.
Kernels are compiled on first use (a run compiles only what it calls) and cached on disk
where numba puts its caches (the sources' ``__pycache__``, or under ``NUMBA_CACHE_DIR``: once per
checkout, then ~0.1 s per process); helpers called only from other kernels are inlined into
them (``njit(inline=True)``).

The cache of a kernel is stamped with :func:`reach_digest`: a digest of the code of every
function the kernel compiles in (its own, its callees' in any module of the package, theirs in
turn, the package's numba intrinsics' included) and of every global value they read (numba
freezes global arrays, numbers and enums into the machine code). numba's own stamp is the
kernel's source file alone, so editing a callee in another file (``map_step_kernel`` inlines
the kernels of ``mapping/team_map.py`` and ``mapping/grid.py``) would leave the caller's
machine code stale; with this stamp such an edit recompiles every kernel that reaches the
callee, and an unchanged tree loads every cache.

This module imports nothing of usarteam, so any layer may use it.
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
import os
import types
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

try:  # pragma: no cover - exercised by whichever of the two is installed
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

__all__ = ["available", "enabled", "njit", "numpy_only", "reach_digest", "reached"]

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
    kernel = _numba.njit(
        nogil=True,
        fastmath=False,
        error_model="numpy",
        inline="always" if inline else "never",
    )(func)
    if _is_kernel(kernel):  # not under NUMBA_DISABLE_JIT, where numba returns ``func``
        # What ``cache=True`` does (``Dispatcher.enable_caching``), with the reach's stamp.
        kernel._cache = _ReachCache(kernel.py_func)
    return kernel


# ------------------------------------------------------------------ the on-disk cache's stamp

_STAMP_TAG = "usarteam.jit reach 1"


def _is_kernel(value: object) -> bool:
    return _numba is not None and isinstance(value, _numba.core.dispatcher.Dispatcher)


def _intrinsic_defn(value: object) -> types.FunctionType | None:
    """The Python function of a ``numba.extending.intrinsic`` (its typing function, whose
    nested ``codegen`` emits the machine code), or ``None`` for any other value."""
    if _numba is None or not isinstance(value, _numba.core.extending._Intrinsic):
        return None
    defn = value._defn
    return defn if isinstance(defn, types.FunctionType) else None


def _code_parts(code: types.CodeType, parts: list[str], names: set[str]) -> None:
    """``code`` and its nested code objects as text (bytecode, constants, names, lines);
    the names it looks up (globals and attributes) go into ``names``."""
    parts.append(code.co_code.hex())
    parts.append(code.co_linetable.hex())
    parts.append(repr((code.co_firstlineno, code.co_varnames, code.co_names, code.co_freevars)))
    names.update(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _code_parts(const, parts, names)
        else:
            parts.append(_value_text(const))


def _value_text(value: object) -> str:
    """A value's text that is the same in every process (no ids, sets sorted)."""
    if value is None or isinstance(value, bool | int | float | complex | str | bytes):
        return f"{type(value).__name__}:{value!r}"
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            return f"ndarray:{value.dtype.str}:{value.shape}"
        data = hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()
        return f"ndarray:{value.dtype.str}:{value.shape}:{data}"
    if isinstance(value, np.generic):
        return f"{type(value).__name__}:{value.tobytes().hex()}"
    if isinstance(value, enum.Enum):
        return f"{_qualname(type(value))}.{value.name}={_value_text(value.value)}"
    if isinstance(value, tuple | list):
        return f"{_qualname(type(value))}({','.join(_value_text(v) for v in value)})"
    if isinstance(value, set | frozenset):
        return f"{type(value).__name__}{{{','.join(sorted(_value_text(v) for v in value))}}}"
    if isinstance(value, type) and issubclass(value, enum.Enum):
        members = ",".join(f"{m.name}={_value_text(m.value)}" for m in value)
        return f"enum {_qualname(value)}({members})"
    if isinstance(value, type | np.dtype):
        return f"type:{_qualname(value) if isinstance(value, type) else value.str}"
    if isinstance(value, types.ModuleType):
        return f"module:{value.__name__}"
    if _is_kernel(value):
        return f"kernel:{_qualname(value.py_func)}:{sorted(value.targetoptions.items())!r}"
    if _intrinsic_defn(value) is not None:
        return f"intrinsic:{_qualname(value)}"
    if callable(value) and hasattr(value, "__qualname__"):
        return f"callable:{getattr(value, '__module__', '')}.{value.__qualname__}"
    return f"object:{_qualname(type(value))}"


def _qualname(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', repr(obj))}"


def _function_part(func: types.FunctionType, package: str) -> tuple[str, list[types.FunctionType]]:
    """The digest of ``func``'s own code and of the global values it reads, and the
    functions of ``package`` it calls (kernels anywhere, plain functions of the package)."""
    parts = [_qualname(func)]
    names: set[str] = set()
    _code_parts(func.__code__, parts, names)
    children: list[types.FunctionType] = []
    values: list[tuple[str, object]] = []
    scope: dict[str, object] = func.__globals__
    values += [(n, scope[n]) for n in sorted(names) if n in scope]
    cells = func.__closure__ or ()
    values += [(f"<cell {i}>", c.cell_contents) for i, c in enumerate(cells)]
    values += [(f"<default {i}>", v) for i, v in enumerate(func.__defaults__ or ())]
    values += sorted((func.__kwdefaults__ or {}).items())
    modules: set[str] = set()
    while values:
        name, value = values.pop(0)
        if isinstance(value, types.ModuleType):
            # ``module.attr`` reads: the attributes of the package's modules it may name.
            mod_name = value.__name__
            if mod_name.split(".")[0] == package and mod_name not in modules:
                modules.add(mod_name)
                attrs = vars(value)
                values += [(f"{mod_name}.{n}", attrs[n]) for n in sorted(names) if n in attrs]
        defn = _intrinsic_defn(value)
        if _is_kernel(value):
            children.append(value.py_func)
        elif defn is not None:
            if (defn.__module__ or "").split(".")[0] == package:
                children.append(defn)
        elif isinstance(value, types.FunctionType):
            if (value.__module__ or "").split(".")[0] == package:
                children.append(value)
        elif isinstance(value, tuple | list):
            values += [(f"{name}[{i}]", v) for i, v in enumerate(value) if callable(v)]
        parts.append(f"{name}={_value_text(value)}")
    text = "\n".join(parts).encode()
    return hashlib.sha256(text).hexdigest(), children


def _walk(func: types.FunctionType) -> dict[str, str]:
    """``{qualified name: digest of its part}`` of ``func`` and every function it reaches."""
    package = (func.__module__ or "").split(".")[0]
    found: dict[int, tuple[str, str]] = {}
    todo = [func]
    while todo:
        f = todo.pop()
        if id(f) in found:
            continue
        digest, children = _function_part(f, package)
        found[id(f)] = (f"{_qualname(f)}:{f.__code__.co_firstlineno}", digest)
        todo += children
    return dict(found.values())


def reach_digest(kernel: Callable[..., Any]) -> str:
    """The stamp of ``kernel``'s on-disk cache: a digest of the code (bytecode, constants,
    names, line table) of the kernel and of every function it reaches through its globals,
    its closure, its defaults and the package modules it names (kernels of any module,
    plain functions of the kernel's own top-level package), and of the values of every
    global those functions read (arrays by their bytes, numbers, enums, tuples).

    An intrinsic of the package (``numba.extending.intrinsic``) is followed into its Python
    function: its code holds its ``codegen`` (a nested function), and the globals it reads
    count as a kernel's.

    The same code and values give the same digest in every process; a change in any of
    them (a callee's body, a constant imported from another module) gives another.
    Functions numba reaches in other ways (``numba.extending.overload`` implementations)
    are not covered: the package's kernels call only kernels and intrinsics.

    Args:
        kernel: A kernel made by :func:`njit`, or the Python function of one.
    """
    func = getattr(kernel, "py_func", kernel)
    parts = _walk(func)
    text = "\n".join(f"{k}={parts[k]}" for k in sorted(parts))
    return hashlib.sha256(f"{_STAMP_TAG}\n{text}".encode()).hexdigest()


def reached(kernel: Callable[..., Any]) -> list[str]:
    """The qualified names (``module.qualname``) of the functions :func:`reach_digest`
    covers for ``kernel``, itself included, sorted."""
    func = getattr(kernel, "py_func", kernel)
    return sorted({k.rsplit(":", 1)[0] for k in _walk(func)})


if _numba is not None:
    from numba.core.caching import FunctionCache as _FunctionCache

    class _ReachCache(_FunctionCache):
        """numba's per-function cache (index and data files where numba's locators put
        them) with :func:`reach_digest` as the index's stamp instead of the hash of the
        kernel's source file. The digest is taken on the first load or save, when the
        callees are defined (a kernel may be decorated before the helpers it calls)."""

        def __init__(self, py_func: types.FunctionType) -> None:
            super().__init__(py_func)
            self._stamped = False

        def _stamp(self) -> None:
            if not self._stamped:
                self._cache_file._source_stamp = (_STAMP_TAG, reach_digest(self._py_func))
                self._stamped = True

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            self._stamp()
            return super().load_overload(sig, target_context)

        def save_overload(self, sig: Any, data: Any) -> None:
            self._stamp()
            super().save_overload(sig, data)

"""Env states on disk: ``save_state`` / ``load_state`` for ``get_state()`` / ``set_state()``.

One ``.npz`` file (never pickled): every numpy array of the nested state under its key path
(``sim/world/rows``), and the rest (dicts, lists, ints, floats, strings, including the random
generators' 128-bit states) as one JSON document in the entry ``__json__``, in which each
array is replaced by a reference to its entry. Written through :func:`usarteam.files.atomic_write`
(temp file, fsync, rename: the old file or the whole new one).

Reading is bounded before anything is inflated: at most :data:`MAX_FILE_BYTES` on disk,
:data:`MAX_MEMBERS` zip members, each member's declared and actual size at most
:data:`MAX_MEMBER_BYTES` (all together :data:`MAX_TOTAL_BYTES`), each array's ``.npy`` header
read first (plain numeric or bool dtype, no pickled objects, a shape whose bytes match the
member), the JSON nested at most :data:`MAX_DEPTH` deep, every array referenced exactly once.
Every problem is one :class:`StateFileError` whose message is one line.

:func:`check_like` compares a state with a template (the env's own ``get_state()``): the same
keys, the same array dtypes and shapes (axis 0 free where the length varies), no NaN, and the
same kinds of scalars. The envs' ``set_state`` uses it, with ranges, before touching the env.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.files import atomic_write

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_MEMBERS",
    "MAX_MEMBER_BYTES",
    "MAX_TOTAL_BYTES",
    "STATE_FILE_VERSION",
    "StateFileError",
    "check_like",
    "load_state",
    "save_state",
]

STATE_FILE_VERSION = 1
"""Version of the file layout written by :func:`save_state`."""
MAX_FILE_BYTES = 256 * 2**20
"""Largest state file read (bytes on disk)."""
MAX_MEMBER_BYTES = 64 * 2**20
"""Largest array (or JSON document) in a state file, uncompressed."""
MAX_TOTAL_BYTES = 256 * 2**20
"""Largest sum of the uncompressed members."""
MAX_MEMBERS = 256
"""Most members (arrays) in a state file."""
MAX_DEPTH = 32
"""Deepest nesting of the state document."""
_JSON_KEY = "__json__"
_ARRAY_TAG = "__array__"
_DTYPE_KINDS = "biuf"  # bool, signed and unsigned integers, floats


class StateFileError(ValueError):
    """A state file (or state) that cannot be used; the message is one line naming the file
    (or the state entry) and the problem."""

    def __init__(self, message: str) -> None:
        text = " ".join(str(message).split())
        if not text.isprintable():
            text = repr(text)[1:-1]
        super().__init__(text if len(text) <= 300 else text[:297] + "...")


def _encode(value: Any, path: str, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _DTYPE_KINDS:
            raise ValueError(
                f"state entry {path!r} is a {value.dtype} array; only plain data is saved"
            )
        arrays[path] = value
        return {_ARRAY_TAG: path}
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str) or "/" in k or k == _ARRAY_TAG:
                raise ValueError(f"state key {k!r} under {path!r} must be a str without '/'")
            out[k] = _encode(v, f"{path}/{k}" if path else k, arrays)
        return out
    if isinstance(value, (list, tuple)):
        return [_encode(v, f"{path}/{i}", arrays) for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ValueError(f"state entry {path!r} is a {type(value).__name__}, not plain data")


def save_state(path: str | Path, state: dict[str, Any]) -> Path:
    """Write an env state (from ``get_state()``) to ``path`` (``.npz``), atomically.

    Raises:
        ValueError: The state holds something that is not plain data (nothing is written).
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    doc = {"version": STATE_FILE_VERSION, "state": _encode(state, "", arrays)}
    text = json.dumps(doc, allow_nan=True).encode("utf-8")
    entries = {**arrays, _JSON_KEY: np.frombuffer(text, dtype=np.uint8)}
    with atomic_write(path, "wb") as fh:
        np.savez(fh, **entries)
    return path


def _read_npy(path: Path, name: str, data: bytes) -> np.ndarray:
    """One ``.npy`` member, its header checked before any array is made."""
    buf = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(buf)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(buf)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(buf)
        else:
            raise ValueError(f"npy version {version}")
    except (ValueError, SyntaxError, TypeError, OverflowError, EOFError) as exc:
        raise StateFileError(f"{path}: member {name!r}: not a .npy array ({exc})") from None
    if dtype.kind not in _DTYPE_KINDS or dtype.hasobject or dtype.fields is not None:
        raise StateFileError(f"{path}: member {name!r}: dtype {dtype} is not plain numbers")
    if any(not isinstance(d, int) or d < 0 for d in shape):
        raise StateFileError(f"{path}: member {name!r}: bad shape {shape}")
    count = math.prod(shape)
    body = len(data) - buf.tell()
    if count * dtype.itemsize != body:
        raise StateFileError(
            f"{path}: member {name!r}: header says shape {_cut(shape)} of {dtype} "
            f"({count * dtype.itemsize} bytes) but {body} bytes follow"
        )
    arr = np.frombuffer(data, dtype=dtype, count=count, offset=buf.tell())
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return np.array(arr)  # own, writable, native order kept as saved


def _cut(value: Any, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _members(path: Path, raw: bytes) -> dict[str, bytes]:
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as exc:
        raise StateFileError(f"{path}: not a readable state file ({exc})") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            raise StateFileError(f"{path}: {len(infos)} members, more than {MAX_MEMBERS}")
        total = 0
        out: dict[str, bytes] = {}
        for info in infos:
            name = info.filename
            if not name.endswith(".npy") or name.removesuffix(".npy") in out:
                raise StateFileError(f"{path}: unexpected member {_cut(name)}")
            if info.file_size > MAX_MEMBER_BYTES:
                raise StateFileError(
                    f"{path}: member {_cut(name)} inflates to {info.file_size:,} bytes, more "
                    f"than {MAX_MEMBER_BYTES:,}"
                )
            total += info.file_size
            if total > MAX_TOTAL_BYTES:
                raise StateFileError(f"{path}: members inflate to more than {MAX_TOTAL_BYTES:,}")
            try:
                with zf.open(info) as fh:
                    data = fh.read(info.file_size + 1)  # never more than declared (+1 to see)
            except (
                zipfile.BadZipFile,
                OSError,
                ValueError,
                EOFError,
                NotImplementedError,  # an unknown zip version or compression method
                RuntimeError,  # an encrypted member
            ) as exc:
                raise StateFileError(f"{path}: member {_cut(name)} is corrupted ({exc})") from None
            if len(data) != info.file_size:
                raise StateFileError(
                    f"{path}: member {_cut(name)} holds {len(data)} bytes, its header says "
                    f"{info.file_size}"
                )
            out[name.removesuffix(".npy")] = data
    return out


def _decode(path: Path, value: Any, arrays: dict[str, np.ndarray], used: set[str]) -> Any:
    """The state with array references resolved; iterative, depth-bounded."""
    root: list[Any] = [None]
    todo: list[tuple[Any, Any, Any, int]] = [(value, root, 0, 0)]
    while todo:
        v, parent, slot, depth = todo.pop()
        if depth > MAX_DEPTH:
            raise StateFileError(f"{path}: state document nested deeper than {MAX_DEPTH}")
        if isinstance(v, dict):
            if _ARRAY_TAG in v:
                ref = v[_ARRAY_TAG]
                if set(v) != {_ARRAY_TAG} or not isinstance(ref, str) or ref not in arrays:
                    raise StateFileError(f"{path}: bad array reference {_cut(v)}")
                if ref in used:
                    raise StateFileError(f"{path}: array {ref!r} referenced twice")
                used.add(ref)
                parent[slot] = arrays[ref]
                continue
            out: dict[str, Any] = {}
            parent[slot] = out
            for k, x in v.items():
                todo.append((x, out, k, depth + 1))
        elif isinstance(v, list):
            lst: list[Any] = [None] * len(v)
            parent[slot] = lst
            for i, x in enumerate(v):
                todo.append((x, lst, i, depth + 1))
        else:
            parent[slot] = v
    return root[0]


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def load_state(path: str | Path) -> dict[str, Any]:
    """Read a state written by :func:`save_state`, ready for ``set_state()``.

    Raises:
        StateFileError: Missing, too large, truncated or corrupted file, a member that
            inflates beyond the limits or whose header lies, another version.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise StateFileError(f"{path}: no such state file") from None
    except IsADirectoryError:
        raise StateFileError(f"{path}: is a directory, not a state file") from None
    except OSError as exc:
        raise StateFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise StateFileError(f"{path}: larger than {MAX_FILE_BYTES:,} bytes")
    if raw.startswith(b"\x93NUMPY"):
        raise StateFileError(
            f"{path}: a single .npy array, not a state file (an .npz written by save_state)"
        )
    members = _members(path, raw)
    if _JSON_KEY not in members:
        raise StateFileError(f"{path}: no {_JSON_KEY} entry; not written by save_state")
    doc_arr = _read_npy(path, _JSON_KEY, members.pop(_JSON_KEY))
    if doc_arr.dtype != np.uint8 or doc_arr.ndim != 1:
        raise StateFileError(f"{path}: {_JSON_KEY} is not a byte string")
    arrays = {k: _read_npy(path, k, v) for k, v in members.items()}
    try:
        doc = json.loads(doc_arr.tobytes().decode("utf-8"), object_pairs_hook=_no_duplicates)
    except RecursionError:
        raise StateFileError(f"{path}: state document nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateFileError(f"{path}: corrupted state document ({exc})") from None
    if not isinstance(doc, dict) or set(doc) != {"version", "state"}:
        raise StateFileError(f"{path}: the state document is not {{version, state}}")
    version = doc["version"]
    if version != STATE_FILE_VERSION or isinstance(version, bool):
        raise StateFileError(
            f"{path}: state file version {_cut(version)}, expected {STATE_FILE_VERSION}"
        )
    used: set[str] = set()
    state = _decode(path, doc["state"], arrays, used)
    unused = sorted(set(arrays) - used)
    if unused:
        raise StateFileError(f"{path}: array {_cut(unused[0])} is not part of the state")
    if not isinstance(state, dict):
        raise StateFileError(f"{path}: the state is not a mapping")
    return state


def check_like(
    value: Any,
    template: Any,
    where: str = "state",
    *,
    free_length: Collection[str] = (),
    allow_inf: Collection[str] = (),
    optional: Collection[str] = (),
) -> None:
    """Check ``value`` has the structure of ``template`` (an env's own ``get_state()``).

    Args:
        value: The state to check.
        template: A state of the same env, same scene and team size.
        where: Name of the root in messages.
        free_length: Paths (``"sim/world/tags"``) of arrays whose axis 0 may differ.
        allow_inf: Paths of float arrays that may hold +-inf (never NaN).
        optional: Paths that may be missing.

    Raises:
        StateFileError: The first difference, naming its path.
    """
    todo: list[tuple[Any, Any, str]] = [(value, template, "")]
    while todo:
        v, t, path = todo.pop()
        label = f"{where}: {path or '(top level)'}"
        if isinstance(t, dict):
            if not isinstance(v, dict):
                raise StateFileError(f"{label} is a {type(v).__name__}, expected a mapping")
            missing = [k for k in t if k not in v and _join(path, k) not in optional]
            if missing:
                raise StateFileError(f"{label}: missing entry {missing[0]!r}")
            extra = [k for k in v if k not in t]
            if extra:
                raise StateFileError(f"{label}: unknown entry {_cut(extra[0])}")
            todo.extend((v[k], t[k], _join(path, k)) for k in t if k in v)
        elif isinstance(t, np.ndarray):
            if not isinstance(v, np.ndarray):
                raise StateFileError(f"{label} is a {type(v).__name__}, expected an array")
            if v.dtype != t.dtype:
                raise StateFileError(f"{label} has dtype {v.dtype}, expected {t.dtype}")
            ok = v.shape == t.shape or (
                path in free_length and v.ndim == t.ndim and v.shape[1:] == t.shape[1:]
            )
            if not ok:
                raise StateFileError(f"{label} has shape {_cut(v.shape)}, expected {t.shape}")
            if v.dtype.kind == "f":
                bad = np.isnan(v) if path in allow_inf else ~np.isfinite(v)
                if bad.any():
                    raise StateFileError(f"{label} holds {v[bad].flat[0]} (not allowed here)")
        elif isinstance(t, bool):
            if not isinstance(v, bool | np.bool_):
                raise StateFileError(f"{label} is {_cut(v)}, expected true or false")
        elif isinstance(t, int):
            if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
                raise StateFileError(f"{label} is {_cut(v)}, expected an integer")
        elif isinstance(t, float):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise StateFileError(f"{label} is {_cut(v)}, expected a finite number")
        elif isinstance(t, str):
            if not isinstance(v, str):
                raise StateFileError(f"{label} is {_cut(v)}, expected a string")
        elif isinstance(t, list):
            if not isinstance(v, list):
                raise StateFileError(f"{label} is a {type(v).__name__}, expected a list")
        elif t is None and v is not None:
            raise StateFileError(f"{label} is {_cut(v)}, expected null")


def _join(path: str, key: str) -> str:
    return f"{path}/{key}" if path else key

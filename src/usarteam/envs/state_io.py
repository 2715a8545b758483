"""Env states on disk: ``save_state`` / ``load_state`` for ``get_state()`` / ``set_state()``.

One ``.npz`` file (never pickled): every numpy array of the nested state under its key path
(``sim/world/rows``), and the rest (dicts, lists, ints, floats, strings, including the random
generators' 128-bit states) as one JSON document in the entry ``__json__``, in which each
array is replaced by a reference to its entry. Written atomically (temp file, fsync, rename).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["STATE_FILE_VERSION", "StateFileError", "load_state", "save_state"]

STATE_FILE_VERSION = 1
"""Version of the file layout written by :func:`save_state`."""
_JSON_KEY = "__json__"
_ARRAY_TAG = "__array__"


class StateFileError(ValueError):
    """A state file that cannot be read (the message names the file and the problem)."""


def _encode(value: Any, path: str, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise ValueError(f"state entry {path!r} is an object array; only plain data is saved")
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


def _decode(value: Any, arrays: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {_ARRAY_TAG}:
            return np.array(arrays[value[_ARRAY_TAG]])
        return {k: _decode(v, arrays) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v, arrays) for v in value]
    return value


def save_state(path: str | Path, state: dict[str, Any]) -> Path:
    """Write an env state (from ``get_state()``) to ``path`` (``.npz``), atomically.

    Raises:
        ValueError: The state holds something that is not plain data.
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    doc = {"version": STATE_FILE_VERSION, "state": _encode(state, "", arrays)}
    text = json.dumps(doc, allow_nan=True).encode("utf-8")
    entries = {**arrays, _JSON_KEY: np.frombuffer(text, dtype=np.uint8)}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **entries)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_state(path: str | Path) -> dict[str, Any]:
    """Read a state written by :func:`save_state`, ready for ``set_state()``.

    Raises:
        StateFileError: Missing, truncated or corrupted file, or another version.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise StateFileError(f"{path}: no such state file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise StateFileError(f"{path}: not a readable state file ({exc})") from None
    if _JSON_KEY not in arrays:
        raise StateFileError(f"{path}: no {_JSON_KEY} entry; not written by save_state")
    try:
        doc = json.loads(arrays.pop(_JSON_KEY).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StateFileError(f"{path}: corrupted state document ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != STATE_FILE_VERSION:
        version = doc.get("version") if isinstance(doc, dict) else None
        raise StateFileError(
            f"{path}: state file version {version!r}, expected {STATE_FILE_VERSION}"
        )
    try:
        return _decode(doc["state"], arrays)
    except KeyError as exc:
        raise StateFileError(f"{path}: array entry {exc} is missing") from None

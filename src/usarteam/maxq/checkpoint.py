"""Checkpoints of MAXQ tables as data: versioned, checksummed JSON, written atomically.

File layout (UTF-8)::

    {"format": "usarteam.maxq.tables", "version": 1, "payload_bytes": N, "sha256": "<hex>"}\\n
    <N bytes of payload JSON>

The sha256 is over the payload bytes exactly. The payload holds the hierarchy's fingerprint
(node names, kinds, templates, parameter names, children; see
:meth:`usarteam.maxq.hierarchy.Hierarchy.fingerprint`), caller metadata, and one or more named
table sets::

    {"hierarchy": {...}, "hierarchy_sha256": "...", "metadata": {...},
     "tables": {"<name>": {"V": {"<primitive>": [[key, value], ...]},
                           "C": {"<subtask>": {"<child>": [[key, value], ...]}},
                           "C_tilde": {"<subtask with pseudo-reward>": {...}},
                           "N": {"V": {...}, "C": {...}}}}}

``N`` holds the update counts of the V and C entries (``[[key, count], ...]``, C~ shares C's);
a file without it (written before counts were kept) loads with zero counts.

Keys are encoded as JSON: tuples become arrays (so a decoded array is always a tuple again),
ints, strs, bools and None stay as they are; numpy integers and bools are stored as Python
ones. Any other key type (floats, lists, objects) is refused when saving. Values must be finite.

Writing goes to a temporary file in the same directory, is fsynced, given the usual
permissions and then renamed over the target with :func:`os.replace`, so a crash leaves either
the old or the new file (:func:`checkpoint_bytes` gives the bytes to callers with their own
atomic writer). Loading checks the checksum and then validates the whole payload against the
hierarchy before returning anything (see :func:`load_checkpoint`): a file either loads
exactly as written (saving it again gives the same payload) or is refused. Every way a file
can be bad (missing, truncated, corrupted, wrong format or version, malformed payload, written
for another hierarchy) raises :class:`usarteam.maxq.errors.CheckpointError`, one line naming
the file and the entry.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import reprlib
import stat
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.maxq.errors import CheckpointError
from usarteam.maxq.hierarchy import Hierarchy, StateKey
from usarteam.maxq.tables import MaxQTables

FORMAT = "usarteam.maxq.tables"
"""The ``format`` field of the header."""
VERSION = 1
"""The checkpoint version this code writes and reads."""
DEFAULT_NAME = "default"
"""Name under which a single :class:`MaxQTables` is stored."""


def encode_key(key: Any) -> Any:
    """A state key as JSON data (tuples -> lists).

    Raises:
        CheckpointError: If the key holds anything but tuples, ints, strs, bools and None.
    """
    if key is None or isinstance(key, bool | int | str):
        return key
    if isinstance(key, tuple):
        return [encode_key(k) for k in key]
    if isinstance(key, np.bool_):
        return bool(key)
    if isinstance(key, np.integer):
        return int(key)
    raise CheckpointError(
        f"state key part {key!r} of type {type(key).__name__} cannot be saved: keys must be "
        "tuples, ints, strs, bools or None"
    )


def decode_key(data: Any) -> StateKey:
    """The inverse of :func:`encode_key` (lists -> tuples)."""
    if isinstance(data, list):
        return tuple(decode_key(d) for d in data)
    return data


def _entries(
    table: Mapping[StateKey, float] | Mapping[StateKey, int], where: str, count: bool = False
) -> list[list[Any]]:
    out: list[list[Any]] = []
    for key, value in table.items():
        try:
            enc = encode_key(key)
        except CheckpointError as exc:
            raise CheckpointError(f"{where}: {exc}") from None
        if count:
            out.append([enc, int(value)])
            continue
        v = float(value)
        if not np.isfinite(v):
            raise CheckpointError(f"{where}: value {v} at key {key!r} is not finite")
        out.append([enc, v])
    # Sorted by encoded key text so the same tables always give the same bytes.
    out.sort(key=lambda e: json.dumps(e[0]))
    return out


def _tables_to_data(tables: MaxQTables) -> dict[str, Any]:
    h = tables.hierarchy
    v_data: dict[str, Any] = {}
    c_data: dict[str, Any] = {}
    ct_data: dict[str, Any] = {}
    nv_data: dict[str, Any] = {}
    nc_data: dict[str, Any] = {}
    for node in h.nodes:
        i = node.index
        if node.is_primitive:
            v_data[node.name] = _entries(tables.V[i] or {}, f"V({node.name})")
            nv_data[node.name] = _entries(tables.NV[i] or {}, f"N V({node.name})", count=True)
            continue
        kids = [h.nodes[c].name for c in node.children]
        c_tab = tables.C[i] or []
        c_data[node.name] = {
            kids[k]: _entries(c_tab[k], f"C({node.name}, {kids[k]})") for k in range(len(kids))
        }
        n_tab = tables.NC[i] or []
        nc_data[node.name] = {
            kids[k]: _entries(n_tab[k], f"N C({node.name}, {kids[k]})", count=True)
            for k in range(len(kids))
        }
        if tables.has_pseudo(i):
            ct_tab = tables.C_tilde[i] or []
            ct_data[node.name] = {
                kids[k]: _entries(ct_tab[k], f"C~({node.name}, {kids[k]})")
                for k in range(len(kids))
            }
    return {"V": v_data, "C": c_data, "C_tilde": ct_data, "N": {"V": nv_data, "C": nc_data}}


def save_tables(
    path: str | os.PathLike[str],
    tables: MaxQTables | Mapping[str, MaxQTables],
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write tables to ``path`` atomically.

    Args:
        path: Target file (conventionally ``*.maxq.json``).
        tables: One table set (stored as ``"default"``) or several by name (e.g. per agent);
            all must belong to the same hierarchy.
        metadata: JSON-serialisable data stored alongside (training steps, seeds, ...).

    Returns:
        The path written.

    Raises:
        CheckpointError: If a key or value cannot be stored, or tables mix hierarchies.
    """
    path = Path(path)
    blob = checkpoint_bytes(tables, metadata, where=str(path))
    _write_atomic(path, blob)
    return path


def checkpoint_bytes(
    tables: MaxQTables | Mapping[str, MaxQTables],
    metadata: Mapping[str, Any] | None = None,
    *,
    where: str = "checkpoint",
) -> bytes:
    """The bytes :func:`save_tables` writes (header line and payload), for callers that
    write files through their own atomic writer.

    Raises:
        CheckpointError: If a key or value cannot be stored, or tables mix hierarchies.
    """
    path = where
    named = {DEFAULT_NAME: tables} if isinstance(tables, MaxQTables) else dict(tables)
    if not named:
        raise CheckpointError(f"{path}: nothing to save (no tables given)")
    hierarchies = {id(t.hierarchy) for t in named.values()}
    if len(hierarchies) != 1:
        raise CheckpointError(f"{path}: the table sets belong to different hierarchies")
    h = next(iter(named.values())).hierarchy
    payload = {
        "hierarchy": h.fingerprint(),
        "hierarchy_sha256": h.fingerprint_sha256(),
        "metadata": dict(metadata or {}),
        "tables": {str(name): _tables_to_data(t) for name, t in named.items()},
    }
    try:
        body = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: metadata is not JSON data: {exc}") from None
    data = body.encode("utf-8")
    header = {
        "format": FORMAT,
        "version": VERSION,
        "payload_bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    return json.dumps(header, sort_keys=True).encode("utf-8") + b"\n" + data


def _write_atomic(path: Path, blob: bytes) -> None:
    """Temp file in the same folder, fsync, usual permissions, rename, fsync the folder;
    the temp file is removed on any failure (the engine's own copy of the protocol, since
    it imports nothing outside :mod:`usarteam.maxq`)."""
    directory = path.parent if str(path.parent) else Path(".")
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mask = os.umask(0o022)
        os.umask(mask)
        mode = 0o666 & ~mask
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    # Make the rename itself durable where the platform allows it.
    with contextlib.suppress(OSError):
        dir_fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint."""

    tables: dict[str, MaxQTables]
    """Table sets by name (a single set is under ``"default"``)."""
    metadata: dict[str, Any] = field(default_factory=dict)
    """The caller's metadata as saved."""


MAX_KEY_DEPTH = 32
"""Deepest nesting of a state key (tuples in tuples) a checkpoint may hold."""
MAX_COUNT = 2**53
"""Largest update count a checkpoint may hold."""
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 4, 6, 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = 40
_PAYLOAD_FIELDS = ("hierarchy", "hierarchy_sha256", "metadata", "tables")
_SET_FIELDS = ("V", "C", "C_tilde", "N")


def _short(value: Any, limit: int = 60) -> str:
    """``repr`` of a (possibly huge or deeply nested) value, cut to one short line."""
    text = _REPR.repr(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text if text.isprintable() else repr(text)[1:-1]


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise CheckpointError(f"duplicate key {_short(key)} in a JSON object")
        out[key] = value
    return out


def _no_constant(name: str) -> Any:
    raise CheckpointError(f"{name} is not a finite number")


def _strict_json(path: Path, data: bytes) -> Any:
    """Parse strict JSON: no NaN/Infinity, no duplicate object keys, bounded nesting."""
    try:
        text = data.decode("utf-8")
        return json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant)
    except CheckpointError as exc:
        raise CheckpointError(f"{path}: corrupted payload: {exc}") from None
    except RecursionError:
        raise CheckpointError(f"{path}: corrupted payload: JSON nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError, int digit limit
        msg = " ".join(str(exc).split())[:120]
        raise CheckpointError(f"{path}: corrupted payload JSON: {msg}") from None


def _read_payload(path: Path) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read checkpoint: {exc.strerror or exc}") from None
    newline = raw.find(b"\n")
    if newline < 0:
        raise CheckpointError(
            f"{path}: not a MAXQ checkpoint or truncated inside the header (no header line)"
        )
    try:
        header = json.loads(raw[:newline].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise CheckpointError(f"{path}: header line is not JSON: not a MAXQ checkpoint") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        fmt = header.get("format") if isinstance(header, dict) else None
        raise CheckpointError(f"{path}: format {_short(fmt)} is not {FORMAT!r}")
    version = header.get("version")
    if version != VERSION or isinstance(version, bool):
        raise CheckpointError(
            f"{path}: checkpoint version {_short(version)}, this code reads version {VERSION}"
        )
    size = header.get("payload_bytes")
    digest = header.get("sha256")
    if not isinstance(size, int) or isinstance(size, bool) or not isinstance(digest, str):
        raise CheckpointError(f"{path}: header lacks payload_bytes/sha256: {_short(header, 120)}")
    data = raw[newline + 1 :]
    if len(data) < size:
        raise CheckpointError(f"{path}: truncated: {len(data)} of {size} payload bytes present")
    if len(data) > size:
        raise CheckpointError(
            f"{path}: corrupted: {len(data) - size} bytes of trailing data after the payload"
        )
    if hashlib.sha256(data).hexdigest() != digest:
        raise CheckpointError(f"{path}: corrupted: payload sha256 does not match the header")
    payload = _strict_json(path, data)
    if not isinstance(payload, dict):
        raise CheckpointError(f"{path}: corrupted: payload is not an object")
    missing = [f for f in _PAYLOAD_FIELDS if f not in payload]
    if missing:
        raise CheckpointError(f"{path}: corrupted: payload has no {missing[0]!r}")
    extra = sorted(set(payload) - set(_PAYLOAD_FIELDS))
    if extra:
        raise CheckpointError(f"{path}: corrupted: unknown payload field {_short(extra[0])}")
    return payload


def _hierarchy_difference(saved: Any, here: dict[str, Any]) -> str | None:
    if not isinstance(saved, dict) or not isinstance(saved.get("nodes"), list):
        return "the file holds no hierarchy fingerprint"
    if saved.get("root") != here["root"]:
        return f"root is {_short(saved.get('root'))} in the file, {here['root']!r} here"
    a, b = saved["nodes"], here["nodes"]
    for k in range(min(len(a), len(b))):
        if a[k] != b[k]:
            name = b[k]["name"]
            if not isinstance(a[k], dict):
                return f"node {k} ({name!r}) is {_short(a[k])} in the file"
            base = ("name", "kind", "template", "params", "children", "pseudo_reward")
            extra = sorted((set(a[k]) | set(b[k])) - set(base))
            for field_name in (*base, *extra):
                if a[k].get(field_name) != b[k].get(field_name):
                    return (
                        f"node {k} ({name!r}) has {field_name} {_short(a[k].get(field_name))} "
                        f"in the file, {_short(b[k].get(field_name))} here"
                    )
    if len(a) != len(b):
        return f"the file has {len(a)} nodes, this hierarchy {len(b)}"
    if saved != here:
        return "the fingerprints differ"
    return None


def _check_key(data: Any, where: str) -> StateKey:
    """An encoded state key: ints, strs, bools, None and lists of them, nested at most
    :data:`MAX_KEY_DEPTH` deep (checked without recursion); returns the decoded key."""
    todo: list[tuple[Any, int]] = [(data, 0)]
    while todo:
        value, depth = todo.pop()
        if isinstance(value, list):
            if depth >= MAX_KEY_DEPTH:
                raise CheckpointError(f"{where}: a key is nested deeper than {MAX_KEY_DEPTH}")
            todo.extend((v, depth + 1) for v in value)
        elif not (value is None or isinstance(value, bool | int | str)):
            raise CheckpointError(
                f"{where}: key part {_short(value)} is a {_json_type(value)}; keys hold only "
                "ints, strings, booleans, null and arrays of them"
            )
    return decode_key(data)


def _json_type(value: Any) -> str:
    return {dict: "object", list: "array", float: "number with a fraction", str: "string"}.get(
        type(value), type(value).__name__
    )


def _table(entries: Any, where: str, count: bool) -> dict[StateKey, Any]:
    if not isinstance(entries, list):
        raise CheckpointError(
            f"{where} is a {_json_type(entries)}, not a list of "
            f"[key, {'count' if count else 'value'}]"
        )
    out: dict[StateKey, Any] = {}
    for e in entries:
        if not (isinstance(e, list) and len(e) == 2):
            raise CheckpointError(f"{where} has a malformed entry {_short(e)}")
        value = e[1]
        if count:
            ok = isinstance(value, int) and not isinstance(value, bool)
            if not ok or not 0 <= value <= MAX_COUNT:
                raise CheckpointError(f"{where} has a malformed entry {_short(e)}")
        else:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise CheckpointError(
                    f"{where} has a malformed entry {_short(e)} (values are numbers)"
                )
            if isinstance(value, int) and abs(value) > 2**53:
                raise CheckpointError(
                    f"{where} has an integer value that no float holds exactly: {_short(e)}"
                )
            value = float(value)
            if not math.isfinite(value):
                raise CheckpointError(f"{where} has a value that is not finite: {_short(e)}")
        key = _check_key(e[0], where)
        if key in out:
            raise CheckpointError(f"{where} lists key {_short(e[0])} twice")
        out[key] = value
    return out


def _section(data: Any, where: str, names: list[str]) -> dict[str, Any]:
    """An object whose fields are exactly ``names`` (in any order)."""
    if not isinstance(data, dict):
        raise CheckpointError(f"{where} is a {_json_type(data)}, not an object")
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise CheckpointError(f"{where} names {_short(unknown[0])}, which is not in the hierarchy")
    return data


def _require(data: dict[str, Any], where: str, names: list[str]) -> None:
    for name in names:
        if name not in data:
            raise CheckpointError(f"{where} has no entry for {name!r}")


def _fill(path: Path, tables: MaxQTables, data: Any, name: str) -> None:
    """Validate one table set against the hierarchy and load it into ``tables``."""
    h = tables.hierarchy
    label = f"{path}: table set {_short(name)}"
    if not isinstance(data, dict):
        raise CheckpointError(f"{label} is a {_json_type(data)}, not an object")
    unknown = sorted(set(data) - set(_SET_FIELDS))
    if unknown:
        raise CheckpointError(f"{label}: unknown field {_short(unknown[0])}")
    for f in ("V", "C", "C_tilde"):
        if f not in data:
            raise CheckpointError(f"{label}: no {f} tables")
    prims = [n for n in h.nodes if n.is_primitive]
    subs = [n for n in h.nodes if not n.is_primitive]
    pseudo = [n for n in subs if tables.has_pseudo(n.index)]

    def kids(node: Any) -> list[str]:
        return [h.nodes[c].name for c in node.children]

    # Every table as read from the file: (where, target dict, loaded dict).
    loaded: list[tuple[str, dict[StateKey, Any], dict[StateKey, Any]]] = []

    def section_of(src: Any, where: str, nodes: list[Any], count: bool, targets: Any) -> None:
        sec = _section(src, f"{label}: {where}", [n.name for n in nodes])
        for node in nodes:  # malformed entries first, then completeness
            if node.name not in sec:
                continue
            if node.is_primitive:
                w = f"{where}({node.name})"
                loaded.append((w, targets(node)[0], _table(sec[node.name], f"{label}: {w}", count)))
                continue
            per = _section(sec[node.name], f"{label}: {where}({node.name})", kids(node))
            for k, kid in enumerate(kids(node)):
                if kid in per:
                    w = f"{where}({node.name}, {kid})"
                    loaded.append((w, targets(node)[k], _table(per[kid], f"{label}: {w}", count)))
        _require(sec, f"{label}: {where}", [n.name for n in nodes])
        for node in nodes:
            if not node.is_primitive:
                _require(sec[node.name], f"{label}: {where}({node.name})", kids(node))

    section_of(data["V"], "V", prims, False, lambda n: [tables.V[n.index]])
    section_of(data["C"], "C", subs, False, lambda n: tables.C[n.index])
    section_of(data["C_tilde"], "C~", pseudo, False, lambda n: tables.C_tilde[n.index])
    n_values = len(loaded)
    if "N" in data:
        counts = data["N"]
        if not isinstance(counts, dict) or set(counts) != {"V", "C"}:
            raise CheckpointError(f"{label}: update counts N must be an object with V and C")
        section_of(counts["V"], "N V", prims, True, lambda n: [tables.NV[n.index]])
        section_of(counts["C"], "N C", subs, True, lambda n: tables.NC[n.index])
    # Shared tables (one dict listed under several names) must agree; counted keys must
    # have values.
    first: dict[int, tuple[str, list[tuple[str, Any]]]] = {}
    for w, target, table in loaded:
        # Compared as JSON: a boolean and 0/1 are one Python dict key but not one JSON key.
        canon = sorted((json.dumps(encode_key(k)), v) for k, v in table.items())
        seen = first.get(id(target))
        if seen is not None and seen[1] != canon:
            raise CheckpointError(
                f"{label}: {w} and {seen[0]} are one shared table but hold different entries"
            )
        first.setdefault(id(target), (w, canon))
    values_of = {}
    for w, _, table in loaded[:n_values]:
        values_of[w] = table
    for w, _, table in loaded[n_values:]:
        vw = w.removeprefix("N ")
        missing = [k for k in table if k not in values_of.get(vw, {})]
        if missing:
            raise CheckpointError(
                f"{label}: {w} counts updates of key {_short(encode_key(missing[0]))}, which "
                f"{vw} has no value for"
            )
    for _, target, table in loaded:
        target.update(table)


def load_checkpoint(path: str | os.PathLike[str], hierarchy: Hierarchy) -> Checkpoint:
    """Load every table set of a checkpoint into fresh tables of ``hierarchy``.

    After the checksum, the payload is validated as a whole before anything is returned:
    strict JSON (no NaN or Infinity, no duplicate object keys), exactly the payload fields,
    the hierarchy fingerprint equal to ``hierarchy``'s and to its stored sha256, one V table
    per primitive, one C table per (subtask, child) and one C~ per subtask with a
    pseudo-reward (no more, no fewer), finite numeric values (not booleans), keys of data
    nested at most :data:`MAX_KEY_DEPTH` deep and each listed once, counts that are integers
    in ``[0, MAX_COUNT]`` for keys that have values, and shared tables that agree.

    Raises:
        CheckpointError: If the file is missing, truncated, corrupted, of another format or
            version, malformed in any of the ways above, or was written for a differently
            shaped hierarchy. The message is one line naming the file and the entry.
    """
    path = Path(path)
    payload = _read_payload(path)
    here = hierarchy.fingerprint()
    diff = _hierarchy_difference(payload["hierarchy"], here)
    if diff is not None:
        raise CheckpointError(f"{path}: written for a different hierarchy: {diff}")
    sha = payload["hierarchy_sha256"]
    if sha != hierarchy.fingerprint_sha256():
        raise CheckpointError(
            f"{path}: corrupted: hierarchy_sha256 {_short(sha)} does not match the stored hierarchy"
        )
    sets = payload["tables"]
    if not isinstance(sets, dict) or not sets:
        raise CheckpointError(f"{path}: corrupted: no table sets in the payload")
    metadata = payload["metadata"]
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{path}: corrupted: metadata is a {_json_type(metadata)}")
    out: dict[str, MaxQTables] = {}
    for name, data in sets.items():
        tables = MaxQTables(hierarchy)
        _fill(path, tables, data, name)
        out[name] = tables
    return Checkpoint(tables=out, metadata=metadata)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The metadata of a checkpoint (header, size and checksum verified), without its tables:
    what a caller reads to know which hierarchy to build before :func:`load_checkpoint`.

    Raises:
        CheckpointError: If the file is missing, truncated, corrupted or of another format or
            version, or its metadata is not an object.
    """
    path = Path(path)
    metadata = _read_payload(path)["metadata"]
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{path}: corrupted: metadata is a {_json_type(metadata)}")
    return metadata


def load_tables(
    path: str | os.PathLike[str], hierarchy: Hierarchy, name: str = DEFAULT_NAME
) -> MaxQTables:
    """Load one table set (default: the single set of :func:`save_tables`).

    Raises:
        CheckpointError: As :func:`load_checkpoint`, or if there is no set called ``name``.
    """
    ckpt = load_checkpoint(path, hierarchy)
    if name not in ckpt.tables:
        raise CheckpointError(f"{Path(path)}: no table set {name!r} (sets: {sorted(ckpt.tables)})")
    return ckpt.tables[name]


__all__ = [
    "DEFAULT_NAME",
    "FORMAT",
    "MAX_COUNT",
    "MAX_KEY_DEPTH",
    "VERSION",
    "Checkpoint",
    "checkpoint_bytes",
    "decode_key",
    "encode_key",
    "load_checkpoint",
    "load_tables",
    "read_metadata",
    "save_tables",
]

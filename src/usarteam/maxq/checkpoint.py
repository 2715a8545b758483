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

Writing goes to a temporary file in the same directory, is fsynced and then renamed over the
target with :func:`os.replace`, so a crash leaves either the old or the new file. Every way a
file can be bad on loading (missing, truncated, corrupted, wrong format or version, written for
another hierarchy) raises :class:`usarteam.maxq.errors.CheckpointError` naming the file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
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
    blob = json.dumps(header, sort_keys=True).encode("utf-8") + b"\n" + data
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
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
    return path


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint."""

    tables: dict[str, MaxQTables]
    """Table sets by name (a single set is under ``"default"``)."""
    metadata: dict[str, Any] = field(default_factory=dict)
    """The caller's metadata as saved."""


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
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise CheckpointError(f"{path}: header line is not JSON: not a MAXQ checkpoint") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        fmt = header.get("format") if isinstance(header, dict) else None
        raise CheckpointError(f"{path}: format {fmt!r} is not {FORMAT!r}")
    version = header.get("version")
    if version != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {version!r}, this code reads version {VERSION}"
        )
    size = header.get("payload_bytes")
    digest = header.get("sha256")
    if not isinstance(size, int) or not isinstance(digest, str):
        raise CheckpointError(f"{path}: header lacks payload_bytes/sha256: {header}")
    data = raw[newline + 1 :]
    if len(data) < size:
        raise CheckpointError(f"{path}: truncated: {len(data)} of {size} payload bytes present")
    if len(data) > size:
        raise CheckpointError(
            f"{path}: corrupted: {len(data) - size} bytes of trailing data after the payload"
        )
    if hashlib.sha256(data).hexdigest() != digest:
        raise CheckpointError(f"{path}: corrupted: payload sha256 does not match the header")
    try:
        payload = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupted payload JSON: {exc}") from None
    if not isinstance(payload, dict):
        raise CheckpointError(f"{path}: corrupted: payload is not an object")
    return payload


def _hierarchy_difference(saved: Any, here: dict[str, Any]) -> str | None:
    if not isinstance(saved, dict) or not isinstance(saved.get("nodes"), list):
        return "the file holds no hierarchy fingerprint"
    if saved.get("root") != here["root"]:
        return f"root is {saved.get('root')!r} in the file, {here['root']!r} here"
    a, b = saved["nodes"], here["nodes"]
    for k in range(min(len(a), len(b))):
        if a[k] != b[k]:
            name = b[k]["name"]
            if not isinstance(a[k], dict):
                return f"node {k} ({name!r}) is {a[k]!r} in the file"
            base = ("name", "kind", "template", "params", "children", "pseudo_reward")
            extra = sorted((set(a[k]) | set(b[k])) - set(base))
            for field_name in (*base, *extra):
                if a[k].get(field_name) != b[k].get(field_name):
                    return (
                        f"node {k} ({name!r}) has {field_name} {a[k].get(field_name)!r} in "
                        f"the file, {b[k].get(field_name)!r} here"
                    )
    if len(a) != len(b):
        return f"the file has {len(a)} nodes, this hierarchy {len(b)}"
    return None


def _fill(path: Path, tables: MaxQTables, data: Any, name: str) -> None:
    h = tables.hierarchy
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: table set {name!r} is not an object")

    def load_entries(target: dict[StateKey, float], entries: Any, where: str) -> None:
        if not isinstance(entries, list):
            raise CheckpointError(f"{path}: {where} is not a list of [key, value]")
        for e in entries:
            if not (isinstance(e, list) and len(e) == 2 and isinstance(e[1], int | float)):
                raise CheckpointError(f"{path}: {where} has a malformed entry {e!r}")
            target[decode_key(e[0])] = float(e[1])

    def load_counts(target: dict[StateKey, int], entries: Any, where: str) -> None:
        if not isinstance(entries, list):
            raise CheckpointError(f"{path}: {where} is not a list of [key, count]")
        for e in entries:
            ok = isinstance(e, list) and len(e) == 2 and isinstance(e[1], int)
            if not ok or isinstance(e[1], bool) or e[1] < 0:
                raise CheckpointError(f"{path}: {where} has a malformed entry {e!r}")
            target[decode_key(e[0])] = int(e[1])

    counts = data.get("N", {})
    if not isinstance(counts, dict):
        raise CheckpointError(f"{path}: update counts (N) of table set {name!r} are not an object")
    nv_data, nc_data = counts.get("V", {}), counts.get("C", {})
    if not isinstance(nv_data, dict) or not isinstance(nc_data, dict):
        raise CheckpointError(f"{path}: update counts (N) of table set {name!r} are malformed")
    for node in h.nodes:
        i = node.index
        if node.is_primitive:
            load_counts(tables.NV[i], nv_data.get(node.name, []), f"N V({node.name})")  # type: ignore[arg-type]
            continue
        per_child = nc_data.get(node.name, {})
        if not isinstance(per_child, dict):
            raise CheckpointError(f"{path}: N C({node.name}) is not an object")
        for k, c in enumerate(node.children):
            kid = h.nodes[c].name
            load_counts(tables.NC[i][k], per_child.get(kid, []), f"N C({node.name}, {kid})")  # type: ignore[index]

    v_data, c_data, ct_data = data.get("V", {}), data.get("C", {}), data.get("C_tilde", {})
    for node in h.nodes:
        i = node.index
        if node.is_primitive:
            load_entries(tables.V[i], v_data.get(node.name, []), f"V({node.name})")  # type: ignore[arg-type]
            continue
        kids = [h.nodes[c].name for c in node.children]
        for src, dst, label in ((c_data, tables.C[i], "C"), (ct_data, tables.C_tilde[i], "C~")):
            if label == "C~" and not tables.has_pseudo(i):
                continue
            per_child = src.get(node.name, {})
            if not isinstance(per_child, dict):
                raise CheckpointError(f"{path}: {label}({node.name}) is not an object")
            for k, kid in enumerate(kids):
                load_entries(dst[k], per_child.get(kid, []), f"{label}({node.name}, {kid})")  # type: ignore[index]


def load_checkpoint(path: str | os.PathLike[str], hierarchy: Hierarchy) -> Checkpoint:
    """Load every table set of a checkpoint into fresh tables of ``hierarchy``.

    Raises:
        CheckpointError: If the file is missing, truncated, corrupted, of another format or
            version, or was written for a differently shaped hierarchy.
    """
    path = Path(path)
    payload = _read_payload(path)
    diff = _hierarchy_difference(payload.get("hierarchy"), hierarchy.fingerprint())
    if diff is not None:
        raise CheckpointError(f"{path}: written for a different hierarchy: {diff}")
    sets = payload.get("tables")
    if not isinstance(sets, dict) or not sets:
        raise CheckpointError(f"{path}: corrupted: no table sets in the payload")
    out: dict[str, MaxQTables] = {}
    for name, data in sets.items():
        tables = MaxQTables(hierarchy)
        _fill(path, tables, data, name)
        out[name] = tables
    metadata = payload.get("metadata", {})
    return Checkpoint(tables=out, metadata=metadata if isinstance(metadata, dict) else {})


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
    "VERSION",
    "Checkpoint",
    "decode_key",
    "encode_key",
    "load_checkpoint",
    "load_tables",
    "save_tables",
]

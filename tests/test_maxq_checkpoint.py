"""Checkpoints: data only, versioned, checksummed, atomic; every bad file is one clear error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from usarteam.maxq import (
    AgentConfig,
    CheckpointError,
    Constant,
    Hierarchy,
    MaxQAgent,
    MaxQTables,
    Primitive,
    Subtask,
    load_checkpoint,
    load_tables,
    save_tables,
)
from usarteam.maxq.checkpoint import decode_key, encode_key, read_metadata
from usarteam.maxq.examples.taxi import TaxiRun, maxq_policy, taxi_hierarchy, taxi_model, train_maxq


@pytest.fixture(scope="module")
def trained() -> MaxQAgent:
    run = TaxiRun(max_steps=6_000, eval_every=6_000, stop_at_success=False)
    agent, _ = train_maxq(AgentConfig(learning_rate=Constant(0.3)), run, seed=3, model=taxi_model())
    return agent


@pytest.fixture()
def saved(tmp_path: Path, trained: MaxQAgent) -> Path:
    return save_tables(tmp_path / "taxi.maxq.json", trained.tables, metadata={"steps": 6000})


def test_round_trip_restores_tables_and_policy(saved: Path, trained: MaxQAgent) -> None:
    h = trained.hierarchy
    ckpt = load_checkpoint(saved, h)
    assert ckpt.metadata == {"steps": 6000}
    loaded = ckpt.tables["default"]
    assert loaded.V == trained.tables.V
    assert loaded.C == trained.tables.C
    assert loaded.size() == trained.tables.size() > 100
    clone = MaxQAgent(h, trained.config, np.random.default_rng(0), tables=loaded)
    assert np.array_equal(maxq_policy(clone), maxq_policy(trained))
    # Keys come back as the same Python values (tuples stay tuples).
    nav = h.index("Navigate(t=0)")
    assert set(loaded.C[nav][0]) == set(trained.tables.C[nav][0])
    assert all(isinstance(k, tuple) for k in loaded.C[nav][0])


def test_file_is_json_with_checksummed_header(saved: Path) -> None:
    header_line, payload = saved.read_bytes().split(b"\n", 1)
    header = json.loads(header_line)
    assert header["format"] == "usarteam.maxq.tables" and header["version"] == 1
    assert header["payload_bytes"] == len(payload)
    body = json.loads(payload)
    assert body["hierarchy"]["root"] == "Root"
    assert list(saved.parent.iterdir()) == [saved]  # no temporary file left behind


def test_several_named_table_sets(tmp_path: Path) -> None:
    h = taxi_hierarchy()
    a, b = MaxQTables(h), MaxQTables(h)
    a.V[h.index("Pickup")][(0, 0, 0)] = -1.0
    b.V[h.index("Pickup")][(0, 0, 1)] = -10.0
    path = save_tables(tmp_path / "team.json", {"agent0": a, "agent1": b})
    assert load_tables(path, h, name="agent1").V[h.index("Pickup")] == {(0, 0, 1): -10.0}
    with pytest.raises(CheckpointError, match="no table set 'default'"):
        load_tables(path, h)


def test_overwrite_is_atomic_replacement(saved: Path, trained: MaxQAgent) -> None:
    empty = MaxQTables(trained.hierarchy)
    save_tables(saved, empty)
    assert load_tables(saved, trained.hierarchy).size() == 0


def test_truncated_file(saved: Path, trained: MaxQAgent) -> None:
    data = saved.read_bytes()
    saved.write_bytes(data[: len(data) - 50])
    with pytest.raises(CheckpointError, match=r"taxi\.maxq\.json: truncated"):
        load_tables(saved, trained.hierarchy)
    saved.write_bytes(data[:10])
    with pytest.raises(CheckpointError, match=r"taxi\.maxq\.json"):
        load_tables(saved, trained.hierarchy)


def test_metadata_alone_is_checked_as_the_whole_file(saved: Path) -> None:
    assert read_metadata(saved) == {"steps": 6000}
    data = saved.read_bytes()
    saved.write_bytes(data[: len(data) - 50])
    with pytest.raises(CheckpointError, match=r"taxi\.maxq\.json: truncated"):
        read_metadata(saved)
    saved.write_bytes(data.replace(b"6000", b"6001", 1))
    with pytest.raises(CheckpointError, match="sha256"):
        read_metadata(saved)


def test_corrupted_file(saved: Path, trained: MaxQAgent) -> None:
    data = bytearray(saved.read_bytes())
    i = data.index(b"Navigate") + 2
    data[i] ^= 0x01
    saved.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupted: payload sha256"):
        load_tables(saved, trained.hierarchy)


def test_wrong_version(saved: Path, trained: MaxQAgent) -> None:
    header_line, payload = saved.read_bytes().split(b"\n", 1)
    header = json.loads(header_line)
    header["version"] = 99
    saved.write_bytes(json.dumps(header).encode() + b"\n" + payload)
    with pytest.raises(CheckpointError, match="version 99, this code reads version 1"):
        load_tables(saved, trained.hierarchy)


def test_wrong_hierarchy(saved: Path) -> None:
    other = Hierarchy(
        "Root",
        [
            Subtask("Root", ["Go"], terminal=lambda s, p: False, abstraction=lambda s, p: s),
            Primitive("Go"),
        ],
    )
    with pytest.raises(
        CheckpointError,
        match=r"different hierarchy: node 0 \('Root'\) has children \['Get', 'Put'\]",
    ):
        load_tables(saved, other)


def test_not_a_checkpoint_and_missing(tmp_path: Path) -> None:
    h = taxi_hierarchy()
    junk = tmp_path / "junk.json"
    junk.write_text('{"hello": 1}\n{}')
    with pytest.raises(CheckpointError, match=r"junk\.json: format None"):
        load_tables(junk, h)
    with pytest.raises(CheckpointError, match="cannot read"):
        load_tables(tmp_path / "absent.json", h)
    assert issubclass(CheckpointError, ValueError)


def test_keys_must_be_data(tmp_path: Path) -> None:
    h = taxi_hierarchy()
    t = MaxQTables(h)
    t.V[h.index("Pickup")][(1.5, 2)] = 0.0
    with pytest.raises(CheckpointError, match=r"V\(Pickup\).*1\.5 of type float"):
        save_tables(tmp_path / "bad.json", t)
    assert not list(tmp_path.iterdir())
    key = (1, ("a", None, True), np.int64(4))
    assert decode_key(json.loads(json.dumps(encode_key(key)))) == (1, ("a", None, True), 4)


def _rewrite_payload(path: Path, edit) -> None:
    """Re-save ``path`` with its payload edited (a valid header and checksum)."""
    import hashlib

    payload = json.loads(path.read_bytes().split(b"\n", 1)[1])
    edit(payload)
    body = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    header = {
        "format": "usarteam.maxq.tables",
        "version": 1,
        "payload_bytes": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
    }
    path.write_bytes(json.dumps(header).encode() + b"\n" + body)


def test_update_counts_round_trip_and_older_files_load_with_zero_counts(
    saved: Path, trained: MaxQAgent
) -> None:
    h = trained.hierarchy
    loaded = load_tables(saved, h)
    assert loaded.NV == trained.tables.NV and loaded.NC == trained.tables.NC
    assert sum(sum(d.values()) for d in trained.tables.NV if d) == trained.updates > 0
    # A file from before counts were kept: same values, zero counts.
    _rewrite_payload(saved, lambda p: p["tables"]["default"].pop("N"))
    old = load_tables(saved, h)
    assert old.V == trained.tables.V and old.C == trained.tables.C
    assert all(not d for d in old.NV if d is not None)

    # A bad count is one clear error naming the entry.
    def bad(p: dict) -> None:
        p["tables"]["default"]["N"] = {"V": {"North": [[[0, 1], -3]]}, "C": {}}

    _rewrite_payload(saved, bad)
    with pytest.raises(CheckpointError, match=r"N V\(North\) has a malformed entry"):
        load_tables(saved, h)


# --- issue 15: a valid checksum over a malformed payload is one CheckpointError -------------


def _with_body(path: Path, body: bytes) -> Path:
    import hashlib

    header = {
        "format": "usarteam.maxq.tables",
        "version": 1,
        "payload_bytes": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
    }
    path.write_bytes(json.dumps(header).encode() + b"\n" + body)
    return path


def _payload(path: Path) -> dict:
    return json.loads(path.read_bytes().split(b"\n", 1)[1])


def _first_entries(p: dict) -> list:
    return p["tables"]["default"]["C"]["Root"]["Get"]


MALFORMED = [
    (lambda p: p["tables"].update(default=[]), "table set 'default' is a array"),
    (lambda p: p["tables"].update(default=None), "table set 'default' is a NoneType"),
    (lambda p: p.update(tables=[]), "no table sets"),
    (lambda p: p["tables"]["default"].update(V=[]), "V is a array, not an object"),
    (lambda p: p["tables"]["default"].update(V=None), "V is a NoneType"),
    (lambda p: p["tables"]["default"].pop("V"), "no V tables"),
    (lambda p: p["tables"]["default"].update(V={}), "V has no entry for"),
    (lambda p: p["tables"]["default"].update(C={}), "C has no entry for"),
    (lambda p: p["tables"]["default"]["C"]["Root"].pop("Get"), "C(Root) has no entry for 'Get'"),
    (lambda p: p["tables"]["default"]["C"]["Root"].update(Fly=[]), "names 'Fly'"),
    (lambda p: p["tables"]["default"]["V"].update(Teleport=[]), "names 'Teleport'"),
    (lambda p: _first_entries(p).append([{"a": 1}, 0.5]), "key part"),
    (lambda p: _first_entries(p).append([[0.5], 0.5]), "key part 0.5"),
    (lambda p: _first_entries(p).append([_nest(900), 0.5]), "nested deeper than 32"),
    (lambda p: _first_entries(p).append([[99, 99], 10**400]), "no float holds exactly"),
    (lambda p: _first_entries(p).append([[99, 99], 10**30]), "no float holds exactly"),
    (lambda p: _first_entries(p).append([[99, 99], True]), "values are numbers"),
    (lambda p: _first_entries(p).append([[99, 99], "1.0"]), "values are numbers"),
    (lambda p: _first_entries(p).append([[99, 99]]), "malformed entry"),
    (lambda p: _first_entries(p).append(list(_first_entries(p)[0])), "twice"),
    (lambda p: p.update(hierarchy_sha256="0" * 64), "hierarchy_sha256"),
    (lambda p: p.pop("hierarchy_sha256"), "no 'hierarchy_sha256'"),
    (lambda p: p.update(extra=1), "unknown payload field 'extra'"),
    (lambda p: p.update(metadata=[1]), "metadata is a array"),
    (lambda p: p["tables"]["default"]["N"]["V"].update(North=[[[0], 1]]), "has no value for"),
    (lambda p: p["tables"]["default"].update(N={"V": {}}), "N must be an object with V and C"),
]


def _nest(depth: int) -> list:
    out: list = [1]
    for _ in range(depth):
        out = [out]
    return out


@pytest.mark.parametrize(("edit", "needle"), MALFORMED)
def test_malformed_payload_is_one_checkpoint_error(saved: Path, trained, edit, needle) -> None:
    p = _payload(saved)
    edit(p)
    _with_body(saved, json.dumps(p, sort_keys=True, separators=(",", ":")).encode())
    with pytest.raises(CheckpointError) as info:
        load_tables(saved, trained.hierarchy)
    msg = str(info.value)
    assert needle in msg and "\n" not in msg and len(msg) < 400, msg
    assert msg.startswith(str(saved))


@pytest.mark.parametrize(
    ("new", "needle"),
    [
        (b"NaN", "NaN is not a finite number"),
        (b"Infinity", "Infinity is not a finite number"),
        (b"-Infinity", "-Infinity is not a finite number"),
        (b"1" * 5000, "corrupted payload JSON"),
        (b"[" * 5000 + b"]" * 5000, "deeply"),
        (b'{"a":1,"a":2}', "duplicate key 'a'"),
    ],
)
def test_non_json_numbers_and_duplicates_are_refused(saved: Path, trained, new, needle):
    p = _payload(saved)
    _first_entries(p).append([[98, 98], 12345.678])
    body = json.dumps(p, sort_keys=True, separators=(",", ":")).encode()
    _with_body(saved, body.replace(b"12345.678", new, 1))
    with pytest.raises(CheckpointError, match=needle):
        load_tables(saved, trained.hierarchy)


def test_all_nan_model_never_loads(saved: Path, trained) -> None:
    body = saved.read_bytes().split(b"\n", 1)[1]
    import re

    nan = re.sub(rb"(?<=,)-?\d+\.\d+(e-?\d+)?(?=\])", b"NaN", body)
    assert nan != body
    _with_body(saved, nan)
    with pytest.raises(CheckpointError, match="not a finite number"):
        load_tables(saved, trained.hierarchy)


def test_a_file_that_loads_saves_back_to_the_same_payload(saved: Path, trained, tmp_path) -> None:
    loaded = load_checkpoint(saved, trained.hierarchy)
    again = save_tables(tmp_path / "again.json", loaded.tables["default"], loaded.metadata)
    assert _payload(again) == _payload(saved)


def test_shared_tables_must_agree_as_json(tmp_path: Path) -> None:
    """``false`` and ``0`` are one Python dict key; in a shared table they must not merge."""
    h = Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                ["A", "B"],
                lambda s, p: False,
                lambda s, p: s,
                shared_completions=[("A", "B")],
            ),
            Primitive("A"),
            Primitive("B"),
        ],
    )
    t = MaxQTables(h)
    t.C[0][0][(0, 0)] = 1.5
    path = save_tables(tmp_path / "s.json", t)
    assert load_tables(path, h).C[0][1] == {(0, 0): 1.5}
    payload = _payload(path)
    payload["tables"]["default"]["C"]["Root"]["B"] = [[[0, False], 1.5]]
    _with_body(path, json.dumps(payload, sort_keys=True, separators=(",", ":")).encode())
    with pytest.raises(CheckpointError, match=r"C\(Root, B\) and C\(Root, A\) are one shared"):
        load_tables(path, h)

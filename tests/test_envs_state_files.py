"""Env state files and set_state (issue 15): bounded reads, every array checked before the env
changes, one StateFileError line for every bad file or state."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from usarteam.envs import StateFileError, load_state, parallel_env, save_state, state_io


@pytest.fixture(scope="module")
def env_and_state():
    env = parallel_env(scenario="cluttered-96", n_robots=2)
    env.reset(seed=2)
    for _ in range(6):
        env.step({a: 2 for a in env.agents})
    return env, env.get_state()


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and msg.isprintable() and len(msg) <= 300, msg
    return msg


def _npz(path: Path, entries: dict[str, np.ndarray], doc: object) -> Path:
    text = json.dumps(doc).encode()
    with path.open("wb") as fh:
        np.savez(fh, **entries, __json__=np.frombuffer(text, dtype=np.uint8))
    return path


def test_plain_npy_nested_json_and_huge_header(tmp_path: Path) -> None:
    npy = tmp_path / "a.npz"
    np.save(npy.open("wb"), np.arange(3))
    with pytest.raises(StateFileError) as info:
        load_state(npy)
    assert "a single .npy array" in _one_line(info)

    deep = tmp_path / "deep.npz"
    deep_text = '{"version": 1, "state": {"x": ' + "[" * 5000 + "]" * 5000 + "}}"
    with deep.open("wb") as fh:
        np.savez(fh, __json__=np.frombuffer(deep_text.encode(), dtype=np.uint8))
    with pytest.raises(StateFileError) as info:
        load_state(deep)
    assert "nested" in _one_line(info)

    header = tmp_path / "huge.npz"
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
    )
    with zipfile.ZipFile(header, "w") as zf:
        zf.writestr("x.npy", buf.getvalue() + b"\0" * 16)
        zf.writestr("__json__.npy", _json_member({"version": 1, "state": {}}))
    with pytest.raises(StateFileError) as info:
        load_state(header)
    assert "header says shape (1000000000000,)" in _one_line(info)


def _json_member(doc: object) -> bytes:
    out = io.BytesIO()
    np.save(out, np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8))
    return out.getvalue()


def test_member_inflating_beyond_the_cap_is_not_read(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(state_io, "MAX_MEMBER_BYTES", 1_000_000)
    bomb = tmp_path / "bomb.npz"
    arr = io.BytesIO()
    np.save(arr, np.zeros(2_000_000, dtype=np.uint8))
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("x.npy", arr.getvalue())
        zf.writestr("__json__.npy", _json_member({"version": 1, "state": {}}))
    assert bomb.stat().st_size < 20_000
    with pytest.raises(StateFileError) as info:
        load_state(bomb)
    assert "inflates to 2,000,128 bytes, more than 1,000,000" in _one_line(info)


def test_object_arrays_and_unreferenced_members(tmp_path: Path) -> None:
    p = _npz(tmp_path / "x.npz", {"a": np.arange(3)}, {"version": 1, "state": {}})
    with pytest.raises(StateFileError, match="array 'a' is not part of the state"):
        load_state(p)
    p = _npz(tmp_path / "y.npz", {}, {"version": 1, "state": {"a": {"__array__": "b"}}})
    with pytest.raises(StateFileError, match="bad array reference"):
        load_state(p)
    p = _npz(tmp_path / "z.npz", {}, {"version": 2, "state": {}})
    with pytest.raises(StateFileError, match="version 2"):
        load_state(p)


def _edited(state: dict, path: str, value) -> dict:
    import copy

    out = copy.deepcopy(state)
    parts = path.split("/")
    d = out
    for part in parts[:-1]:
        d = d[part]
    if value is _DROP:
        del d[parts[-1]]
    else:
        d[parts[-1]] = value
    return out


_DROP = object()

BAD_STATES = [
    ("sim/world/rows", np.array([np.nan, 1.0]), "dtype float64, expected int64"),
    ("sim/world/rows", np.array([99, 1], dtype=np.int64), "sim/world/rows holds 99"),
    ("sim/world/rows", np.array([1, 1, 1], dtype=np.int64), "shape (3,)"),
    ("sim/world/headings", np.array([9, 1], dtype=np.int64), "headings holds 9"),
    ("sim/world/current", np.array([6, 1], dtype=np.int64), "current holds 6"),
    ("sim/world/tick", -4, "tick holds -4"),
    ("sim/world/tick", 2.5, "expected an integer"),
    ("sim/world/tick", True, "expected an integer"),
    ("sim/map/merged", np.full((32, 12), 7, dtype=np.uint8), "merged holds 7"),
    ("sim/map/candidate_conf", np.full((32, 12), np.nan, dtype=np.float32), "holds nan"),
    ("sim/map/votes", _DROP, "missing entry 'votes'"),
    ("sim/map/extra", np.zeros(2), "unknown entry 'extra'"),
    ("sim/world/tags", np.array([[0, 1, 99, 0.0]]), "tags[:, 2] holds 99"),
    ("sim/world/rng_state", {"bit_generator": "MT19937"}, "sim/world/rng_state"),
    ("sim/world/rng_state/bit_generator", "MT19937", "not a PCG64"),
    ("np_random/state/state", -1, "not a valid generator state"),
    ("sim/obs/local_map", np.full((2, 4, 11, 11), 9, dtype=np.uint8), "observation space"),
    ("steps", "7", "expected an integer"),
    ("n_robots", 0, "n_robots is 0"),
    ("scene_seed", -3, "scene_seed is -3"),
    ("version", 99, "version 99"),
    ("agents", ["robot_0", "robot_0"], "agents"),
    ("agents", ["robot_9"], "agents"),
]


@pytest.mark.parametrize(("path", "value", "needle"), BAD_STATES)
def test_bad_states_are_refused_before_the_env_changes(env_and_state, path, value, needle):
    env, state = env_and_state
    before = env.get_state()
    with pytest.raises(StateFileError) as info:
        env.set_state(_edited(state, path, value))
    assert needle in _one_line(info)
    after = env.get_state()
    assert after["steps"] == before["steps"]
    np.testing.assert_array_equal(after["sim"]["world"]["rows"], before["sim"]["world"]["rows"])


def test_round_trip_through_a_file_still_works(env_and_state, tmp_path: Path) -> None:
    _, state = env_and_state
    path = save_state(tmp_path / "s.npz", state)
    other = parallel_env(n_robots=3)
    other.set_state(load_state(path))
    assert other.get_state()["steps"] == state["steps"]
    assert [p.name for p in tmp_path.iterdir()] == ["s.npz"]

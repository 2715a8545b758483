"""Scenario files: the examples load; every kind of bad file gives one line naming it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from usarteam.scene import CellClass, ScenarioError, load_scene, resolve_scene
from usarteam.scene.render import victim_cells

REPO = Path(__file__).resolve().parents[1]
HANDMADE = REPO / "scenarios" / "small-handmade.yaml"
GENERATED = REPO / "scenarios" / "generated-288.yaml"


def test_handmade_example_loads() -> None:
    scene = load_scene(HANDMADE)
    assert scene.name == "small-handmade" and scene.shape == (16, 24)
    assert len(scene.subscenes) == 2 and len(scene.doorways) == 3 and len(scene.victims) == 2
    assert scene.area_m2 == 96.0
    assert scene.region[13, 11] == scene.hall_region
    for v in scene.victims:
        for r, c in victim_cells(v):
            assert scene.terrain[r, c] == CellClass.NON_CLIMBABLE
    obj = scene.objects[1]  # the non-climbable pile
    assert (
        scene.terrain[obj.row0 : obj.row1, obj.col0 : obj.col1] == CellClass.NON_CLIMBABLE
    ).all()
    assert scene.accessible[13, 11]
    again = load_scene(HANDMADE)
    np.testing.assert_array_equal(scene.albedo, again.albedo)
    assert load_scene(HANDMADE, seed=9).albedo.tobytes() != scene.albedo.tobytes()


def test_generator_example_loads_and_seed_overrides() -> None:
    a = load_scene(GENERATED)
    assert a.name == "generated-288" and a.seed == 2026 and len(a.subscenes) == 5
    b = load_scene(GENERATED, seed=4)
    assert b.seed == 4 and a.terrain.tobytes() != b.terrain.tobytes()
    assert resolve_scene(str(GENERATED), seed=4).terrain.tobytes() == b.terrain.tobytes()


def _write(tmp_path: Path, data: dict | str) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _handmade() -> dict:
    return yaml.safe_load(HANDMADE.read_text())


def _error(path: Path) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scene(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    assert isinstance(info.value, ValueError)
    return msg


def _edit(fn) -> dict:
    data = _handmade()
    fn(data)
    return data


BAD_CASES = [
    # (edit, field path in the message, value in the message)
    (
        lambda d: d["subscenes"][1].update(row1=400),
        "subscenes[1].row1",
        "400 is outside the scene (rows=16)",
    ),
    (
        lambda d: d["subscenes"][0].update(col1=0),
        "subscenes[0].col1",
        "0 must be greater than col0=1",
    ),
    (lambda d: d["subscenes"][0].update(row0=-2), "subscenes[0].row0", "-2"),
    (lambda d: d["subscenes"][0].update(row0="three"), "subscenes[0].row0", "'three'"),
    (lambda d: d["subscenes"][0].update(colour="red"), "subscenes[0].colour", "unknown field"),
    (lambda d: d["objects"][0].pop("height_m"), "objects[0].height_m", "missing"),
    (lambda d: d["objects"][2].update(kind="sofa"), "objects[2].kind", "'sofa'"),
    (
        lambda d: d["objects"][0].update(col1=16),
        "objects[0]",
        "[2, 3, 5, 16] is not inside one sub-scene",
    ),
    (lambda d: d["victims"][0].update(covered_fraction=0.9), "victims[0].covered_fraction", "0.9"),
    (lambda d: d["victims"][0].update(heading=9), "victims[0].heading", "9 is not a heading"),
    (lambda d: d["victims"][0].update(heading="UP"), "victims[0].heading", "'UP'"),
    (lambda d: d["victims"][1].update(row=13), "victims[1]", "(13, 20) is not inside a sub-scene"),
    (
        lambda d: d["victims"][0].update(row=1, col=1, heading="E"),
        "victims[0].heading",
        "feet cell (1, 0)",
    ),
    (lambda d: d["distractors"][0].update(row=20), "distractors[0].row", "20 is outside the scene"),
    (lambda d: d["starts"][0].update(row=11, col=1), "starts[0]", "(11, 1) is in a wall"),
    (lambda d: d["starts"].append({"row": 13, "col": 11}), "starts[6]", "used twice"),
    (lambda d: d.update(starts=[]), "starts", "at least one"),
    (lambda d: d["doorways"][0].update(row0=10), "doorways[0]", "is not in a wall"),
    (
        lambda d: d["doorways"][2].update(row0=0, row1=1, col0=5, col1=7),
        "doorways[2]",
        "touches 1 regions",
    ),
    (lambda d: d.update(doorways=[d["doorways"][1]]), "subscenes[0]", "has no doorway"),
    (lambda d: d.update(doorways=d["doorways"][2:]), "subscenes[0]", "is not joined to the hall"),
    (
        lambda d: d["subscenes"][1].update(col0=14),
        "subscenes[1]",
        "overlaps or touches subscenes[0]",
    ),
    (lambda d: d.pop("hall"), "hall", "missing"),
    (
        lambda d: d.update(generator={"area_m2": 100, "n_subscenes": 2}),
        "rows",
        "not allowed together",
    ),
    (lambda d: d.update(rows="many"), "rows", "'many'"),
]


@pytest.mark.parametrize(("edit", "where", "what"), BAD_CASES)
def test_bad_explicit_files(tmp_path: Path, edit, where: str, what: str) -> None:
    msg = _error(_write(tmp_path, _edit(edit)))
    assert f": {where}: " in msg, msg
    assert what in msg, msg


def test_unreachable_victim(tmp_path: Path) -> None:
    data = _handmade()
    # Box the first victim in with furniture on every side.
    data["objects"] += [
        {"kind": "furniture", "row0": 4, "col0": 7, "row1": 5, "col1": 10, "height_m": 0.8},
        {"kind": "furniture", "row0": 7, "col0": 7, "row1": 8, "col1": 10, "height_m": 0.8},
        {"kind": "furniture", "row0": 5, "col0": 7, "row1": 7, "col1": 8, "height_m": 0.8},
        {"kind": "furniture", "row0": 5, "col0": 9, "row1": 6, "col1": 10, "height_m": 0.8},
    ]
    msg = _error(_write(tmp_path, data))
    assert ": victims[0]: (5, 8) has no accessible neighbour" in msg


def test_start_on_an_obstacle(tmp_path: Path) -> None:
    data = _handmade()
    data["starts"][0] = {"row": 6, "col": 10}  # on the non-climbable pile
    assert ": starts[0]: cell (6, 10) is NON_CLIMBABLE" in _error(_write(tmp_path, data))


def test_bad_generator_files(tmp_path: Path) -> None:
    p = _write(tmp_path, {"generator": {"area_m2": 100, "n_subscenes": 2, "clutter": [0.6]}})
    assert ": generator.clutter: [0.6]: List should have at least 2 items" in _error(p)
    p = _write(tmp_path, {"generator": {"area_m2": 30, "n_subscenes": 4}})
    assert ": generator: no layout fits area_m2=30.0" in _error(p)
    p = _write(tmp_path, {"generator": {"area_m2": 100, "n_subscenes": 2, "rooms": 3}})
    assert ": generator.rooms: unknown field" in _error(p)
    p = _write(tmp_path, {"seed": "x", "generator": {"area_m2": 100, "n_subscenes": 2}})
    assert ": seed: 'x': " in _error(p)


def test_file_level_problems(tmp_path: Path) -> None:
    assert _error(tmp_path / "missing.yaml").endswith("missing.yaml: no such scenario file")
    assert "YAML syntax error" in _error(_write(tmp_path, "rows: [1, 2\ncols: 3\n"))
    assert _error(_write(tmp_path, "")).endswith(": empty scenario file")
    assert "must be a mapping" in _error(_write(tmp_path, "- 1\n- 2\n"))
    assert ": rows: missing" in _error(_write(tmp_path, {"name": "x"}))
    msg = _error(_write(tmp_path, "rows: 3\n\tcols: 4\n"))
    assert msg.startswith(str(tmp_path / "bad.yaml") + ":") and "YAML syntax error" in msg
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scene(tmp_path)

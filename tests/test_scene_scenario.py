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


# --- the reproducers of issue 15: limits before work, strict types, no duplicates -----------


def _bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for k in range(1, levels + 1):
        refs = ", ".join([f"*a{k - 1}"] * 9)
        lines.append(f"a{k}: &a{k} [{refs}]")
    return "\n".join(lines) + "\n"


def test_alias_bomb_is_refused_quickly(tmp_path: Path) -> None:
    text = _bomb()
    assert len(text) < 3000
    msg = _error(_write(tmp_path, text))
    assert "aliases" in msg or "YAML nodes" in msg
    assert len(msg) < 300


def test_many_small_aliases_are_fine_but_expanded_size_is_capped(tmp_path: Path) -> None:
    data = _handmade()
    text = yaml.safe_dump(data, sort_keys=False)
    text = text.replace("starts:\n", "x_anchor: &h {row: 13, col: 11, heading: N}\nstarts:\n", 1)
    assert ": x_anchor: unknown field" in _error(_write(tmp_path, text))
    # Few aliases, each standing for a big subtree: refused by the expanded-size limit.
    big = "a0: &a0 [" + ", ".join(["1"] * 400) + "]\n"
    for k in range(1, 5):
        big += f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 20) + "]\n"
    assert "YAML nodes" in _error(_write(tmp_path, big))


def test_deep_nesting_is_one_line(tmp_path: Path) -> None:
    msg = _error(_write(tmp_path, "rows: " + "[" * 500 + "]" * 500 + "\n"))
    assert "nested deeper than" in msg
    msg = _error(_write(tmp_path, "rows: " + "{a: " * 300 + "1" + "}" * 300 + "\n"))
    assert "nested deeper than" in msg


@pytest.mark.parametrize(
    ("edit", "where", "what"),
    [
        (lambda d: d.update(seed=-1), "seed", "-1"),
        (lambda d: d.update(seed=True), "seed", "True"),
        (lambda d: d.update(seed=2**64), "seed", ""),
        (lambda d: d.update(rows=True), "rows", "True"),
        (lambda d: d.update(rows=16.0), "rows", "16.0"),
        (lambda d: d["victims"][0].update(row="5"), "victims[0].row", "'5'"),
        (lambda d: d["victims"][0].update(heading=True), "victims[0].heading", "True"),
        (lambda d: d["objects"][0].update(height_m=float("nan")), "objects[0].height_m", "nan"),
        (lambda d: d.update(name="evil\nname"), "name", "printable"),
        (lambda d: d.update(name="\x1b[31mred"), "name", "printable"),
        (lambda d: d.update(rows=1000, cols=1000), "rows", "less than or equal to 200"),
        (lambda d: d.update(rows=200, cols=200), "rows x cols", "40,000 cells"),
    ],
)
def test_strict_types_and_limits(tmp_path: Path, edit, where: str, what: str) -> None:
    msg = _error(_write(tmp_path, _edit(edit)))
    assert f": {where}: " in msg, msg
    assert what in msg, msg
    assert msg.isprintable(), msg


def test_duplicate_victims_and_distractors_are_refused(tmp_path: Path) -> None:
    msg = _error(_write(tmp_path, _edit(lambda d: d["victims"].append(dict(d["victims"][0])))))
    assert ": victims[2]: cell (5, 8) is already taken by victims[0]'s body" in msg
    five_hundred = _edit(lambda d: d.update(victims=[dict(d["victims"][0]) for _ in range(500)]))
    assert "victims[1]: cell (5, 8) is already taken" in _error(_write(tmp_path, five_hundred))
    on_victim = _edit(lambda d: d["distractors"].append({"row": 6, "col": 8, "kind": "wood"}))
    assert "distractors[2]: cell (6, 8) is already taken by victims[0]" in _error(
        _write(tmp_path, on_victim)
    )
    twice = _edit(lambda d: d["distractors"].append(dict(d["distractors"][0])))
    assert "distractors[2]: cell (1, 2) is already taken by distractors[0]" in _error(
        _write(tmp_path, twice)
    )


def test_duplicate_yaml_keys_are_refused(tmp_path: Path) -> None:
    text = HANDMADE.read_text().replace("seed: 3 ", "seed: 3\nseed: 4 ", 1)
    assert "duplicate key 'seed'" in _error(_write(tmp_path, text))


def test_size_limits_before_reading_everything(tmp_path: Path) -> None:
    msg = _error(Path("/dev/zero"))
    assert "larger than 1,000,000 bytes" in msg
    huge = tmp_path / "bad.yaml"
    huge.write_bytes(b"# " + b"x" * 1_000_000 + b"\n")
    assert "larger than" in _error(huge)
    huge.write_bytes(b"name: \xff\xfe\n")
    assert "not UTF-8" in _error(huge)


def test_seed_argument_is_checked(tmp_path: Path) -> None:
    for bad in (-1, True, 2**63):
        with pytest.raises(ScenarioError, match="seed"):
            load_scene(HANDMADE, seed=bad)

"""benchmarks/learning.py's model files (``--model NAME=FILE``) and benchmarks/model_selection.py's
selection rule."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from usarteam.control.model import shipped_model_path

_BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name: str) -> ModuleType:
    if str(_BENCH) not in sys.path:
        sys.path.insert(0, str(_BENCH))
    spec = importlib.util.spec_from_file_location(name, _BENCH / f"{name}.py")
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {name}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


L = _load("learning")
S = _load("model_selection")
SHIELDED = str(shipped_model_path("shielded"))
PAPER = str(shipped_model_path("paper"))


def test_parse_models_accepts_files_of_the_controllers_configuration() -> None:
    assert L.parse_models([f"shielded={SHIELDED}", f"paper={PAPER}"]) == {
        "shielded": SHIELDED,
        "paper": PAPER,
    }


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        (f"paper={SHIELDED}", "trained with the 'shielded' configuration"),
        (f"shielded={PAPER}", "trained with the 'paper' configuration"),
        (f"frontier={SHIELDED}", "only ['paper', 'shielded'] run a model"),
        (f"zero-shielded={SHIELDED}", "only ['paper', 'shielded'] run a model"),
        ("shielded=/nonexistent/model.json", "no such model file"),
        ("shielded", "expected NAME=FILE"),
    ],
)
def test_a_wrong_model_is_one_clear_error_line(
    spec: str, says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert L.main(["--model", spec, "--sizes", "--cluttered", "--layouts", "1"]) == 2
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    assert says in out


def test_a_file_that_is_not_a_model_is_one_clear_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.maxq.json"
    bad.write_text("{}")
    assert L.main(["--model", f"shielded={bad}", "--sizes", "--cluttered"]) == 2
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and str(bad) in out


def test_a_model_file_runs_as_its_controller_and_is_recorded() -> None:
    job = ("shielded", "study-5", 5, 11000, 15.0)
    shipped = L.run_one(job)
    given = L.run_one(job, {"shielded": SHIELDED})
    record = given.pop("model")
    assert record["path"] == SHIELDED and len(record["sha256"]) == 64
    assert given == shipped  # the shipped file given by path: the same mission


def test_the_tables_do_not_mix_missions_of_two_models(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row: dict[str, Any] = {
        "job": ["shielded", "study-5", 5, 11000, 15.0],
        "time_s": 15.0,
        "coverage": 30.0,
        "victims": 10.0,
        "collisions": 0,
        "help": 0,
        "ended_by": "time_limit",
    }
    a = tmp_path / "a.jsonl"
    a.write_text(json.dumps(row) + "\n")
    b = tmp_path / "b.jsonl"
    b.write_text(json.dumps(row | {"model": L.model_record(SHIELDED)}) + "\n")
    assert L.main(["--from-jsonl", str(a), str(b), "--png", str(tmp_path / "p.png")]) == 2
    assert "different models" in capsys.readouterr().out


def _row(label: str, scene: str, seed: int, time_s: float, cov: float, vic: float) -> dict:
    n = int(scene.split("-")[1]) if scene.startswith("study-") else 1
    return {
        "label": label,
        "job": ["shielded", scene, n, seed, 1500.0],
        "time_s": time_s,
        "coverage": cov,
        "victims": vic,
    }


def test_selection_takes_the_fastest_eligible_model() -> None:
    rows = []
    for seed in (11000, 11001):
        rows += [
            _row("s0", "study-5", seed, 200.0, 100.0, 99.0),
            _row("s0", "study-10", seed, 300.0, 100.0, 99.0),
            _row("s0", "cluttered-96", seed, 400.0, 100.0, 80.0),
            # faster but one mission short of full coverage (cluttered counts too)
            _row("s1", "study-5", seed, 150.0, 100.0, 99.0),
            _row("s1", "study-10", seed, 250.0, 100.0, 99.0),
            _row("s1", "cluttered-96", seed, 400.0, 99.0 if seed == 11001 else 100.0, 80.0),
            # faster but 1.5 points of victims below the reference
            _row("s2", "study-5", seed, 160.0, 100.0, 97.5),
            _row("s2", "study-10", seed, 260.0, 100.0, 97.5),
            _row("s2", "cluttered-96", seed, 300.0, 100.0, 80.0),
            # faster, 0.5 point below: eligible
            _row("s3", "study-5", seed, 190.0, 100.0, 98.5),
            _row("s3", "study-10", seed, 290.0, 100.0, 98.5),
            _row("s3", "cluttered-96", seed, 500.0, 100.0, 80.0),
        ]
    out, chosen = S.select(rows, ["s0", "s1", "s2", "s3"], "s0")
    assert [out[k]["eligible"] for k in ("s0", "s1", "s2", "s3")] == [True, False, False, True]
    assert out["s3"]["study_time"] == pytest.approx(240.0)
    assert chosen == "s3"


def test_selection_refuses_the_evaluation_layouts(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--model", f"s0={SHIELDED}", "--first-seed", "11998", "--layouts", "4"]
    assert S.main(argv) == 2
    assert "tuning layouts only" in capsys.readouterr().out

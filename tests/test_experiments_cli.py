"""``usarteam experiment``: one-line errors, a small real run, resume and refusal."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from usarteam.cli import main


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--sizes", "0"], "team sizes must be positive"),
        (["--sizes", "5,5"], "given twice"),
        (["--sizes", "5,ten"], "comma-separated team sizes"),
        (["--participants", "0"], "expected a positive integer"),
        (["--workers", "-2"], "expected a positive integer"),
        (["--seed", "-1"], "non-negative integer"),
        (["--backend", "slurm"], "invalid choice"),
    ],
)
def test_bad_values_are_one_error_line(argv, needle, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "ratio", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1] and err[-1].startswith("usarteam experiment: error:")


def test_unknown_experiment_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["experiment", "everything"])
    assert "invalid choice: 'everything'" in capsys.readouterr().err


def test_address_without_ray_is_one_line(capsys, tmp_path: Path) -> None:
    code = main(["experiment", "ratio", "--address", "auto", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["usarteam: error: --address 'auto' needs --backend ray"]
    assert not any(tmp_path.iterdir())


def test_a_small_scale_run_resumes_and_refuses_another_seed(tmp_path: Path, capsys) -> None:
    args = [
        "experiment",
        "scale",
        "--participants",
        "1",
        "--sizes",
        "1",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "scale: 3 trials (0 already stored, 3 run)" in out
    store = tmp_path / "results" / "scale.jsonl"
    recs = [json.loads(line) for line in store.read_text().splitlines()]
    assert sorted(r["mode"] for r in recs) == ["auto", "semi", "teleop"]
    assert {r["scene"] for r in recs} == {"grown-1"}
    people = [r for r in recs if r["participant"] is not None]
    assert {r["participant"] for r in people} == {"P01"}
    assert all(r["operator"] and r["operator"]["trial"] == r["order"] for r in people)
    assert sorted(r["order"] for r in people) == [0, 1]
    assert main(args) == 0
    assert "3 already stored, 0 run" in capsys.readouterr().out
    before = store.read_bytes()
    assert main([*args, "--seed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another configuration" in err[0]
    assert store.read_bytes() == before

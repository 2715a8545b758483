"""Training the team controller: the command's outputs, convergence, determinism, team sizes."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from usarteam.control.hierarchy import build_hierarchy
from usarteam.control.training import TrainConfig, detect_convergence, train
from usarteam.maxq import load_checkpoint


def test_convergence_is_where_the_curve_stays_in_the_band() -> None:
    rising = np.concatenate([np.linspace(0.0, 5.0, 10), np.full(20, 5.0)])
    got = detect_convergence(rising, 1000, tolerance=0.15, smoothing=1)
    # In the band (15 % of the range: 0.75) around the plateau 5.0 from the 9th window (4.44) on.
    assert got == 10_000 - 1000
    noisy_tail = np.concatenate([np.full(10, 0.0), np.full(10, 5.0), [0.0]])
    assert detect_convergence(noisy_tail, 1000, smoothing=1) is None
    assert detect_convergence([1.0, 2.0], 1000) is None


def _config(tmp_path: Path, **kw) -> TrainConfig:
    base = dict(
        robots=2,
        trials=2,
        seed=3,
        area_m2=96.0,
        subscenes=2,
        max_time_s=40.0,
        window_primitives=50,
        out=tmp_path / "m.maxq.json",
    )
    base.update(kw)
    return TrainConfig(**base)


def test_train_writes_model_csv_and_plot_and_is_deterministic(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = train(_config(tmp_path / "a"), progress=False)
    b = train(_config(tmp_path / "b"), progress=False)
    assert a.total_primitives == sum(t.primitives for t in a.trials) > 0
    assert [t.robots for t in a.trials] == [2, 2]
    h = build_hierarchy()
    ta = load_checkpoint(a.model_path, h)
    tb = load_checkpoint(b.model_path, h)
    assert ta.tables["default"].V == tb.tables["default"].V
    # The same command writes the same bytes wherever it writes them (`make model` is
    # checked by cmp): no wall time and no output path in the file.
    assert a.model_path.read_bytes() == b.model_path.read_bytes()
    assert ta.tables["default"].size() == a.table_entries > 0
    assert ta.metadata["total_primitives"] == a.total_primitives
    rows = list(csv.DictReader(a.csv_path.open()))
    assert [r["kind"] for r in rows].count("trial") == 2
    assert sum(r["kind"] == "window" for r in rows) == len(a.window_rewards)
    assert a.png_path.stat().st_size > 1000


def test_train_on_several_team_sizes_scales_the_scenes(tmp_path: Path) -> None:
    res = train(_config(tmp_path, team_sizes=(2, 4), trials=3), progress=False)
    assert [t.robots for t in res.trials] == [2, 4, 2]
    with pytest.raises(ValueError, match="team sizes must be >= 1"):
        train(_config(tmp_path, team_sizes=(0,)), progress=False)


@pytest.mark.parametrize("look_sides", [False, True])
def test_training_runs_the_camera_rule_it_is_told(tmp_path: Path, monkeypatch, look_sides) -> None:
    import usarteam.control.training as training

    seen: list[bool] = []
    real = training.SemiAutonomousController

    def recording(config, *args, **kwargs):
        seen.append(config.look_sides)
        return real(config, *args, **kwargs)

    monkeypatch.setattr(training, "SemiAutonomousController", recording)
    result = train(_config(tmp_path, trials=1, look_sides=look_sides), progress=False)
    assert seen == [look_sides]
    assert (
        load_checkpoint(result.model_path, build_hierarchy()).metadata["config"]["look_sides"]
        is look_sides
    )

"""The study's analysis against hand-worked examples: TP, ANOVAs, slopes, loading, report."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from usarteam.cli import main
from usarteam.experiments import stats
from usarteam.experiments.records import TrialRecord
from usarteam.experiments.report import write_report
from usarteam.experiments.stats import AnalysisError, TPConfig, task_performance


def test_task_performance_hand_worked() -> None:
    # Rates over exploration time: S/E, (C + 1)/E, V/E, then normalised over the trials.
    #   A: S 1.0, C 0.01, V 1.0 -> S_h 1, C_h (0.04/0.01)/4 = 1,    V_h 1     -> TP 1
    #   B: S 0.4, C 0.02, V .45 -> S_h .4, C_h (0.04/0.02)/4 = 0.5, V_h .45  -> TP 0.45
    #   C: S 1.0, C 0.04, V 1.0 -> S_h 1, C_h 1/4 = 0.25,           V_h 1    -> TP 0.75
    tp = task_performance([100, 80, 50], [0, 3, 1], [100, 90, 50], [100, 200, 50])
    assert tp == pytest.approx([1.0, 0.45, 0.75])
    w = task_performance(
        [100, 80, 50], [0, 3, 1], [100, 90, 50], [100, 200, 50], TPConfig(weights=(1, 0, 0))
    )
    assert w == pytest.approx([1.0, 0.4, 1.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"weights": (0.5, 0.5, 0.5)}, "sum to 1"),
        ({"weights": (1.2, -0.2, 0.0)}, "non-negative"),
        ({"collision_offset": 0.0}, "positive"),
    ],
)
def test_tp_config_refuses_bad_values(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        TPConfig(**kwargs)


def _frame(cells: dict[tuple[str, int], list[float]], metric: str = "exploration_time_s"):
    rows = []
    for (mode, n), values in cells.items():
        for i, v in enumerate(values):
            rows.append({"mode": mode, "robots": n, "participant": f"P{i}", metric: v})
    return pd.DataFrame(rows)


def test_two_way_anova_hand_worked() -> None:
    # Balanced 2 x 2 x 3: cell means 2, 3, 6, 10; grand mean 5.25.
    # SS_mode = 6 (2.75^2 * 2) = 90.75; SS_size = 6 (1.25^2 * 2) = 18.75;
    # SS_inter = 3 * 4 * 0.75^2 = 6.75; SS_error = 4 cells * 2 = 8 on 8 df.
    df = _frame(
        {
            ("semi", 5): [1, 2, 3],
            ("semi", 10): [2, 3, 4],
            ("teleop", 5): [5, 6, 7],
            ("teleop", 10): [9, 10, 11],
        }
    )
    rows = {r.effect: r for r in stats.two_way_anova(df, ["exploration_time_s"])}
    assert rows["mode"].f_value == pytest.approx(90.75)
    assert (rows["mode"].df1, rows["mode"].df2) == (1, 8)
    assert rows["robots"].f_value == pytest.approx(18.75)
    assert rows["mode * robots"].f_value == pytest.approx(6.75)
    assert rows["mode"].effect_size == pytest.approx(90.75 / (90.75 + 8))


def test_repeated_measures_with_two_levels_is_the_paired_t_squared() -> None:
    semi = np.array([3.0, 5.0, 4.0, 6.0, 5.5])
    tele = np.array([6.0, 9.0, 5.0, 10.0, 8.0])
    df = pd.DataFrame(
        [{"participant": f"P{i}", "mode": "semi", "robots": 5, "x": v} for i, v in enumerate(semi)]
        + [
            {"participant": f"P{i}", "mode": "teleop", "robots": 5, "x": v}
            for i, v in enumerate(tele)
        ]
    )
    d = tele - semi
    t = d.mean() / (d.std(ddof=1) / np.sqrt(d.size))
    (row,) = stats.repeated_measures_anova(df, ["x"])
    assert row.f_value == pytest.approx(t**2)
    assert (row.df1, row.df2) == (1, 4)
    (pw,) = stats.power_analysis(df, ["x"])
    assert pw.effect_size_dz == pytest.approx(abs(d.mean()) / d.std(ddof=1))
    assert 0 < pw.achieved_power <= 1
    assert pw.participants_for_80pct is not None and pw.participants_for_80pct >= 2


def _paired_frame(diffs: np.ndarray) -> pd.DataFrame:
    rows = []
    for i, dv in enumerate(diffs):
        rows.append({"participant": f"P{i}", "mode": "semi", "robots": 5, "x": 10.0})
        rows.append({"participant": f"P{i}", "mode": "teleop", "robots": 5, "x": 10.0 - dv})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("dz", [0.5, 8.95])
def test_power_is_the_noncentral_t_survival_even_for_huge_effects(dz: float) -> None:
    from scipy import stats as sps

    z = np.linspace(-1.0, 1.0, 21)
    z = (z - z.mean()) / z.std(ddof=1)
    (pw,) = stats.power_analysis(_paired_frame(dz + z), ["x"])
    assert pw.effect_size_dz == pytest.approx(dz)
    # One-tailed paired t-test: P(T' > t_crit) with T' noncentral t (df n-1, nc dz sqrt(n)).
    expected = sps.nct.sf(sps.t.isf(0.05, 20), 20, dz * np.sqrt(21))
    assert pw.achieved_power == pytest.approx(expected)
    assert pw.participants_for_80pct is not None


def test_slopes_of_exact_lines() -> None:
    df = _frame(
        {
            ("semi", 5): [100, 100],
            ("semi", 10): [130, 130],
            ("semi", 20): [190, 190],
            ("teleop", 5): [300, 300],
            ("teleop", 10): [650, 650],
            ("teleop", 20): [1350, 1350],
        }
    )
    fits = {f.mode: f for f in stats.time_fits(df)}
    assert fits["semi"].slope_s_per_robot == pytest.approx(6.0)
    assert fits["teleop"].slope_s_per_robot == pytest.approx(70.0)
    a, b, _c = fits["semi"].quadratic
    assert a == pytest.approx(0.0, abs=1e-9) and b == pytest.approx(6.0)


def _records(n_participants: int = 4) -> list[TrialRecord]:
    rng = np.random.default_rng(5)
    out = []
    for p in range(n_participants):
        for mode in ("semi", "teleop"):
            for k, n in enumerate((5, 10)):
                t = (100 + 7 * n if mode == "semi" else 60 * n) * rng.uniform(0.8, 1.2)
                m = {
                    "coverage_pct": 100.0 if mode == "semi" else float(rng.uniform(80, 99)),
                    "victims_found_pct": 100.0 if mode == "semi" else float(rng.uniform(85, 99)),
                    "victims_total": 12,
                    "collisions": int(rng.integers(0, 3 if mode == "semi" else 30)),
                    "false_tags": 0,
                    "exploration_time_s": float(t),
                    "operator_control_time_s": float(t * (0.1 if mode == "semi" else 1.0)),
                    "interaction_effort": 0.1 if mode == "semi" else 1.0,
                }
                out.append(
                    TrialRecord(
                        experiment="ratio",
                        key=f"P{p}/{mode}/{n}",
                        fingerprint="f",
                        participant=f"P{p}",
                        mode=mode,
                        robots=n,
                        scene=f"study-{n}",
                        seed=p,
                        order=k,
                        metrics=m,
                    )
                )
    return out


def test_load_records_skips_a_cut_last_line_and_names_a_bad_one(tmp_path) -> None:
    recs = _records(2)
    f = tmp_path / "ratio.jsonl"
    f.write_text("".join(r.to_json_line() + "\n" for r in recs) + recs[0].to_json_line()[:40])
    assert len(stats.load_records(tmp_path)) == len(recs)
    lines = [r.to_json_line() for r in recs]
    lines[2] = '{"experiment": "ratio"}'
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(AnalysisError, match=r"ratio.jsonl:3: field"):
        stats.load_records(tmp_path)
    with pytest.raises(AnalysisError, match="no such"):
        stats.load_records(tmp_path / "missing")


def test_report_writes_markdown_and_self_contained_html(tmp_path) -> None:
    res = tmp_path / "results"
    res.mkdir()
    (res / "ratio.jsonl").write_text("".join(r.to_json_line() + "\n" for r in _records(4)))
    files = write_report(tmp_path)
    md = files.markdown.read_text()
    assert "Table 2 replica" in md and "paper 101 (76-162)" in md
    assert "Two-way ANOVA" in md and "Repeated-measures ANOVA" in md
    html = files.html.read_text()
    assert html.count("data:image/png;base64,") == len(files.figures) == 3
    assert any("slope" in f for f in files.findings)
    assert not list(tmp_path.rglob("*.tmp*"))


def test_cli_report_errors_are_one_line(tmp_path, capsys) -> None:
    assert main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such results folder" in err[0]
    (tmp_path / "x.jsonl").write_text(_records(1)[0].to_json_line() + "\n")
    assert main(["report", str(tmp_path), "--weights", "1,1,1"]) == 2
    assert "sum to 1" in capsys.readouterr().err


def test_two_way_anova_with_one_team_size_is_a_one_way_anova() -> None:
    # Means 1.25 and 2.25: SS between 1.0 (df 1), SS within 0.25 (df 2): F = 1.0 / 0.125 = 8.
    d = pd.DataFrame(
        {"mode": ["a", "b", "a", "b"], "robots": [5] * 4, "exploration_time_s": [1, 2, 1.5, 2.5]}
    )
    (row,) = stats.two_way_anova(d)
    assert (row.effect, row.df1, row.df2) == ("mode", 1.0, 2.0)
    assert row.f_value == pytest.approx(8.0)
    # One trial per mode: no error degrees of freedom, no F.
    assert stats.two_way_anova(d.iloc[:2]) == []

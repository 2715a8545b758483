"""Human studies: the plan, the crash-safe log, the questionnaire, the export to the report."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from usarteam.experiments.human_study import (
    StudyError,
    StudyLog,
    export_study,
    load_questionnaire,
    study_plan,
)
from usarteam.experiments.report import write_report


def test_plan_counterbalances_modes_and_randomises_sizes() -> None:
    plans = [study_plan(i, seed=3) for i in range(8)]
    for i, plan in enumerate(plans):
        assert plan[0].training and plan[0].order == 0
        trials = plan[1:]
        assert [c.order for c in trials] == list(range(1, 9))
        first = trials[0].mode
        assert first == ("teleop" if i % 2 == 0 else "semi")
        assert [c.mode for c in trials] == [first] * 4 + [trials[4].mode] * 4
        for block in (trials[:4], trials[4:]):
            assert sorted(c.robots for c in block) == [5, 10, 15, 20]
            assert all(c.scene == f"study-{c.robots}" for c in block)
    orders = {tuple(c.robots for c in p[1:5]) for p in plans}
    assert len(orders) > 1  # the size order differs between participants
    assert study_plan(2, seed=3) == plans[2]  # same seed, same plan
    with pytest.raises(StudyError, match="team sizes"):
        study_plan(0, sizes=(7,))
    with pytest.raises(StudyError, match=">= 0"):
        study_plan(-1)


def test_default_questionnaire_has_the_papers_items(tmp_path) -> None:
    q = load_questionnaire()
    ids = [i.id for i in q.items]
    assert "overall_experience" in ids and "felt_stressed" in ids
    assert "semi-autonomous" in q.items[0].statement("semi")
    assert q.check_answer("felt_stressed", 4) == 4
    for bad in (0, 6, True, "3"):
        with pytest.raises(StudyError):
            q.check_answer("felt_stressed", bad)
    f = tmp_path / "q.yaml"
    f.write_text("items:\n  - id: a\n    text: x\n  - id: a\n    text: y\n")
    with pytest.raises(StudyError, match="duplicate item id"):
        load_questionnaire(f)
    f.write_text("items: [\n")
    with pytest.raises(StudyError, match="not valid YAML"):
        load_questionnaire(f)
    f.write_text("items:\n  - id: a\n    text: x\n    colour: red\n")
    with pytest.raises(StudyError, match="colour"):
        load_questionnaire(f)


def test_a_killed_server_loses_at_most_the_last_second(tmp_path) -> None:
    db = tmp_path / "study.sqlite"
    script = textwrap.dedent(
        f"""
        import sys, time
        from usarteam.experiments.human_study import StudyLog, study_plan
        log = StudyLog({str(db)!r}, flush_interval_s=0.2)
        t = log.start_trial("P01", study_plan(0)[1])
        for i in range(10):
            log.log_command(t, i * 0.5, "drive", {{"robot": 0, "primitive": "FORWARD"}})
        print("written", flush=True)
        time.sleep(60)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "written"
        time.sleep(1.0)  # longer than the flush interval
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    con = sqlite3.connect(db)
    assert con.execute("SELECT COUNT(*) FROM events").fetchone()[0] == 10
    con.close()


def test_export_feeds_the_report(tmp_path) -> None:
    db = tmp_path / "study.sqlite"
    q = load_questionnaire()
    with StudyLog(db) as log:
        log.set_meta("seed", 0)
        for p in range(3):
            pid = f"P{p:02d}"
            for cond in study_plan(p, sizes=(5, 10)):
                t = log.start_trial(pid, cond)
                log.log_command(t, 1.0, "take_control", {"robot": 0})
                log.log_state(t, 1.0, {"coverage_pct": 10.0})
                semi = cond.mode == "semi"
                time_s = (100 + 8 * cond.robots if semi else 60 * cond.robots) + p * 7
                metrics = {
                    "coverage_pct": 100.0 if semi else 90.0 - p,
                    "victims_found_pct": 100.0 if semi else 95.0 - p,
                    "victims_total": 12,
                    "collisions": p if semi else 10 + 3 * p,
                    "false_tags": 0,
                    "exploration_time_s": float(time_s),
                    "interaction_effort": 0.1 + 0.01 * p if semi else 1.0,
                }
                log.end_trial(t, metrics, "operator")
            for mode in ("semi", "teleop"):
                log.answer(
                    pid,
                    mode,
                    "overall_experience",
                    q.check_answer("overall_experience", 4 if mode == "semi" else 3),
                )
                log.answer(pid, mode, "felt_stressed", 2 if mode == "semi" else 3)
    rec_path, _q_path, n = export_study(db, tmp_path / "out")
    assert n == 3 * 4  # the training runs are not exported
    lines = [json.loads(x) for x in rec_path.read_text().splitlines()]
    assert {x["source"] for x in lines} == {"human"} and {x["experiment"] for x in lines} == {
        "study"
    }
    files = write_report(tmp_path / "out")
    md = files.markdown.read_text()
    assert "(`study`)" in md and "Table 4" in md
    assert any("overall experience higher in semi**: holds" in f for f in files.findings)
    with pytest.raises(StudyError, match="no such study database"):
        export_study(tmp_path / "missing.sqlite", tmp_path / "o")

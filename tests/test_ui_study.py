"""Study mode at the server: the participant's flow over the websocket, what the SQLite log
holds, resuming a participant, the questionnaire checked on the server, export and report."""

from __future__ import annotations

import json
import sqlite3

import pytest
from fastapi.testclient import TestClient

from usarteam.cli import main
from usarteam.experiments.human_study import (
    StudyError,
    StudyLog,
    export_study,
    load_questionnaire,
    study_plan,
)
from usarteam.ui.server import ConsoleHost
from usarteam.ui.session import load_spec_scene
from usarteam.ui.study import StudyConfig, StudyRunner, create_study_app

TOKEN = "study-tab-0001"
CONFIG = StudyConfig(
    sizes=(5,), max_time_s=8.0, training_time_s=4.0, training_robots=2, state_interval_s=0.1
)


@pytest.fixture(scope="module")
def scenes():
    cache: dict = {}

    def load(spec):
        key = (spec.scene_name(), spec.scene_seed)
        if key not in cache:
            cache[key] = load_spec_scene(spec)
        return cache[key]

    return load


def _runner(db, scenes, config=CONFIG, speed=8.0) -> StudyRunner:
    host = ConsoleHost(None, speed=speed, scene_loader=scenes)
    return StudyRunner(host, StudyLog(db, flush_interval_s=0.2), load_questionnaire(), config)


LAST_STUDY: dict[int, dict] = {}
"""The newest ``study`` message each test socket got (a screen change may come before the
reply to the request that caused it)."""


def _recv_until(ws, pred, limit: int = 20000) -> dict:
    seen: list[str] = []
    for _ in range(limit):
        msg = ws.receive_json()
        for st in (msg, msg.get("study")):
            if isinstance(st, dict) and st.get("type") == "study":
                old = LAST_STUDY.get(id(ws))
                if old is None or st["version"] >= old["version"]:
                    LAST_STUDY[id(ws)] = st
        if pred(msg):
            return msg
        if msg["type"] not in ("state", "camera", "map", "trails"):
            seen.append(json.dumps(msg)[:200])
    raise AssertionError(f"message not received; other messages: {seen[-5:]}")


def _send(ws, msg_id: int, **msg) -> dict:
    ws.send_text(json.dumps({"id": msg_id, **msg}))
    return _recv_until(ws, lambda m: m["type"] in ("ack", "error") and m.get("id") == msg_id)


def _phase(ws, phase: str) -> dict:
    def reached(m: dict) -> bool:
        last = LAST_STUDY.get(id(ws))
        return last is not None and last["phase"] == phase

    if not reached({}):
        _recv_until(ws, reached)
    return LAST_STUDY[id(ws)]


def _answers(q, value: int = 3) -> dict[str, int]:
    return {i.id: value for i in q.items}


def _rows(db, sql: str, *params) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute(sql, params).fetchall()
    finally:
        con.close()


def test_a_participant_goes_through_the_whole_study(tmp_path, scenes) -> None:
    db = tmp_path / "study.sqlite"
    runner = _runner(db, scenes, speed=4.0)
    q = runner.questionnaire
    with runner, TestClient(create_study_app(runner)) as client:
        page = client.get("/").text
        assert '<script src="/static/study.js"></script>' in page
        assert client.get("/static/study.js").status_code == 200
        with client.websocket_connect("/ws") as ws:
            assert _send(ws, 1, type="hello", token=TOKEN)["role"] == "operator"
            st = _send(ws, 2, type="study_status")["study"]
            assert st["phase"] == "welcome" and st["participant"] is None
            # The ID is checked: a path, control characters, too long; nothing changes.
            for i, bad in enumerate(("../etc/passwd", "P 01", "a\x00b", "x" * 40, "")):
                err = _send(ws, 10 + i, type="study_begin", participant=bad)
                assert err["type"] == "error" and "\n" not in err["message"], bad
            assert runner.phase == "welcome"
            err = _send(ws, 20, type="study_next")
            assert err["type"] == "error" and "welcome" in err["message"]
            st = _send(ws, 21, type="study_begin", participant="P01")["study"]
            assert st["phase"] == "between" and st["participant"] == "P01"
            plan = study_plan(0, sizes=(5,), training_robots=2)
            assert st["condition"]["training"] and st["condition"]["robots"] == 2
            assert st["condition"]["time_limit_s"] == 4.0 and st["total"] == 2
            # The training run: the participant starts it, pauses, takes a robot over, drives.
            assert _send(ws, 30, type="study_next")["type"] == "ack"
            assert runner.phase == "trial" and runner.host.session.pacer.paused is False
            assert _send(ws, 31, type="pause")["type"] == "ack"
            assert _send(ws, 32, type="take_control", robot=1)["type"] == "ack"
            assert _send(ws, 33, type="drive", robot=1, action="forward")["type"] == "ack"
            assert _send(ws, 34, type="hand_back", robot=1)["type"] == "ack"
            for i, kind in enumerate(("set_speed", "new_mission")):
                extra = {"speed": 4.0} if kind == "set_speed" else {}
                err = _send(ws, 35 + i, type=kind, **extra)
                assert err["type"] == "error" and "fixed" in err["message"]
            assert _send(ws, 38, type="resume")["type"] == "ack"
            st = _phase(ws, "between")  # the training run's time limit ended it
            assert st["condition"]["order"] == 1 and st["condition"]["number"] == 1
            assert st["condition"]["mode"] == plan[1].mode == "teleop"  # index 0: teleop first
            # Trial 1 (teleop), ended by the participant; trial 2 (semi) by its time limit.
            _send(ws, 40, type="study_next")
            assert _send(ws, 41, type="take_control", robot=3)["type"] == "ack"
            assert _send(ws, 42, type="end_mission")["type"] == "ack"
            st = _phase(ws, "between")
            assert st["condition"]["new_block"] and st["condition"]["mode"] == "semi"
            _send(ws, 43, type="study_next")
            st = _phase(ws, "questionnaire")
            assert st["completed"] == 2
            qs = st["questionnaire"]
            assert qs["mode"] == "teleop" and qs["modes_left"] == ["teleop", "semi"]
            assert [i["id"] for i in qs["items"]] == [i.id for i in q.items]
            assert "teleoperation" in qs["items"][0]["text"]
            # Answers are checked on the server: every item, on the scale, the asked mode.
            good = _answers(q, 2)
            bad_sets = [
                (
                    "teleop",
                    {k: v for k, v in good.items() if k != "felt_stressed"},
                    "felt_stressed",
                ),
                ("teleop", {**good, "felt_stressed": 6}, "1-5"),
                ("teleop", {**good, "made_up": 3}, "unknown questionnaire item"),
                ("semi", good, "asks about 'teleop'"),
            ]
            for i, (mode, answers, why) in enumerate(bad_sets):
                err = _send(ws, 50 + i, type="study_answers", mode=mode, answers=answers)
                assert err["type"] == "error" and why in err["message"], err
            err = _send(ws, 55, type="study_answers", mode="teleop", answers={"a": "3"})
            assert err["type"] == "error"  # strict types: "3" is not an answer
            assert _rows(db, "SELECT COUNT(*) FROM answers") == [(0,)]
            st = _send(ws, 60, type="study_answers", mode="teleop", answers=good)["study"]
            assert st["questionnaire"]["mode"] == "semi"
            st = _send(ws, 61, type="study_answers", mode="semi", answers=_answers(q, 4))["study"]
            assert st["phase"] == "done"
    runner.log.close()

    # The log: three trials with their conditions, metrics and ends.
    trials = _rows(db, "SELECT id, participant, condition, ended_by, metrics FROM trials")
    assert [(t[1], json.loads(t[2])["order"], t[3]) for t in trials] == [
        ("P01", 0, "time_limit"),
        ("P01", 1, "operator"),
        ("P01", 2, "time_limit"),
    ]
    for t, cond in zip(trials, plan, strict=True):
        assert json.loads(t[2]) == cond.to_dict()
        m = json.loads(t[4])
        assert m["mode"] == cond.mode and m["robots"] == cond.robots
        assert {"coverage_pct", "victims_found_pct", "collisions", "exploration_time_s"} <= set(m)
    assert json.loads(trials[0][4])["exploration_time_s"] == pytest.approx(4.0)
    # Every command, in order, with wall and simulated time.
    events = _rows(
        db, "SELECT command, args, sim_s, wall FROM events WHERE trial = ?", trials[0][0]
    )
    assert [e[0] for e in events] == [
        "start",
        "pause",
        "take_control",
        "drive",
        "hand_back",
        "resume",
    ]
    assert json.loads(events[3][1]) == {"robot": 1, "primitive": "FORWARD"}
    assert [e[3] for e in events] == sorted(e[3] for e in events)
    ev1 = _rows(db, "SELECT command FROM events WHERE trial = ?", trials[1][0])
    assert [e[0] for e in ev1] == ["start", "take_control", "end_mission"]
    # State summaries during each trial, the last one at its end.
    for t in trials:
        states = _rows(db, "SELECT sim_s, summary FROM states WHERE trial = ? ORDER BY wall", t[0])
        assert len(states) >= (1 if t[3] == "operator" else 2), t
        last = json.loads(states[-1][1])
        assert set(last) >= {
            "coverage_pct",
            "victims_tagged",
            "collisions",
            "modes",
            "open_requests",
            "selected_robot",
            "active_robot",
        }
        assert last["coverage_pct"] == pytest.approx(json.loads(t[4])["coverage_pct"], abs=0.06)
        assert len(last["modes"]) == json.loads(t[2])["robots"]
    teleop_modes = {
        json.loads(s)["modes"]
        for (s,) in _rows(db, "SELECT summary FROM states WHERE trial = ?", trials[1][0])
    }
    assert teleop_modes == {"MMMMM"}  # teleoperation: every robot MAN
    answers = _rows(db, "SELECT mode, item, value FROM answers WHERE participant = 'P01'")
    assert len(answers) == 2 * len(q.items)
    assert {(m, v) for m, _, v in answers} == {("teleop", 2), ("semi", 4)}

    # Export: the two analysed trials (not the training run) and the answers, for the report.
    rec_path, q_path, n = export_study(db, tmp_path / "out")
    assert n == 2
    recs = [json.loads(x) for x in rec_path.read_text().splitlines()]
    assert [(r["participant"], r["mode"], r["robots"], r["order"]) for r in recs] == [
        ("P01", "teleop", 5, 1),
        ("P01", "semi", 5, 2),
    ]
    assert q_path.read_text().count("\n") == 1 + 2 * len(q.items)


def test_a_returning_participant_continues_at_the_first_unfinished_condition(
    tmp_path, scenes
) -> None:
    db = tmp_path / "study.sqlite"
    runner = _runner(db, scenes, speed=20.0)
    runner.begin("P07")
    assert runner.index == 0
    s = runner.next_trial()
    while not s.done:
        runner.host.tick(budget_s=0.5)
    assert runner.phase == "between" and runner.current.order == 1
    runner.next_trial()  # trial 1 starts ... and the server stops in the middle of it
    runner.host.tick(budget_s=0.05)
    runner.close()
    runner.log.close()
    # The next session: the same ID resumes at trial 1 (redone from its start).
    again = _runner(db, scenes, speed=20.0)
    st = again.begin("P07")
    assert st["phase"] == "between" and st["condition"]["order"] == 1
    assert again.index == 0 and st["completed"] == 0
    # Another participant gets the next index (the other mode first).
    other = _runner(tmp_path / "study.sqlite", scenes)
    with pytest.raises(StudyError, match="begun"):
        again.begin("P08")
    assert other.begin("P08")["condition"]["training"]
    assert other.index == 1 and other.plan[1].mode == "semi"
    # Another plan on the same database is refused (it would mix two designs).
    with pytest.raises(StudyError, match="plan settings"):
        _runner(db, scenes, config=StudyConfig(sizes=(5, 10)))
    # The index given for a returning participant must be theirs.
    fixed = StudyRunner(
        ConsoleHost(None, scene_loader=scenes),
        StudyLog(db),
        load_questionnaire(),
        StudyConfig(sizes=(5,), training_robots=2, participant="P07", index=3),
    )
    with pytest.raises(StudyError, match="has index 0"):
        fixed.begin("P07")
    with pytest.raises(StudyError, match="admits only participant 'P07'"):
        fixed.begin("P09")
    for r in (again, other, fixed):
        r.log.close()


def test_an_observer_tab_sees_the_screens_but_cannot_answer(tmp_path, scenes) -> None:
    runner = _runner(tmp_path / "s.sqlite", scenes)
    with (
        runner,
        TestClient(create_study_app(runner)) as client,
        client.websocket_connect("/ws") as a,
        client.websocket_connect("/ws") as b,
    ):
        assert _send(a, 1, type="hello", token=TOKEN)["role"] == "operator"
        assert _send(b, 1, type="hello", token="other-tab-0002")["role"] == "observer"
        err = _send(b, 2, type="study_begin", participant="P01")
        assert err["type"] == "error" and "observes" in err["message"]
        _send(a, 2, type="study_begin", participant="P01")
        assert _phase(b, "between")["participant"] == "P01"  # broadcast to every tab
    runner.log.close()


def _cli(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors: usage line + one error line
        return int(exc.code)


def test_cli_study_rejects_bad_values_with_one_line(tmp_path, capsys) -> None:
    db = ["--db", str(tmp_path / "s.sqlite")]
    cases = [
        ([*db, "--sizes", "5,7"], "team sizes must be among"),
        ([*db, "--sizes", "5,x"], "comma-separated team sizes"),
        ([*db, "--participant", "../P1"], "participant ID"),
        ([*db, "--speed", "500"], "speed"),
        ([*db, "--max-time-s", "-1"], "positive number of seconds"),
        ([*db, "--questionnaire", str(tmp_path / "none.yaml")], "no such questionnaire"),
        (["export", "--db", str(tmp_path / "no.sqlite"), "--out", str(tmp_path)], "no such"),
    ]
    for argv, why in cases:
        assert _cli(["study", *argv]) == 2, argv
        # One error line (argparse puts its usage above it).
        err = [x for x in capsys.readouterr().err.splitlines() if "error:" in x]
        assert len(err) == 1 and why in err[0], (argv, err)
    bad_db = tmp_path / "bad.sqlite"
    bad_db.write_bytes(b"not a database" * 100)
    assert _cli(["study", "--db", str(bad_db), "--sizes", "5"]) == 2
    assert "not a usable study database" in capsys.readouterr().err


def test_a_failing_log_is_shown_and_the_command_still_stands(tmp_path, scenes, monkeypatch) -> None:
    runner = _runner(tmp_path / "s.sqlite", scenes, speed=1.0)
    with (
        runner,
        TestClient(create_study_app(runner)) as client,
        client.websocket_connect("/ws") as ws,
    ):
        _send(ws, 1, type="hello", token=TOKEN)
        _send(ws, 2, type="study_begin", participant="P01")
        _send(ws, 3, type="study_next")
        _send(ws, 4, type="pause")

        def broken(*args, **kwargs):
            raise StudyError("s.sqlite: cannot write the study log (disk I/O error)")

        monkeypatch.setattr(runner.log, "log_command", broken)
        ws.send_text(json.dumps({"id": 5, "type": "take_control", "robot": 0}))
        got: dict[str, dict] = {}

        def both(m: dict) -> bool:
            if m["type"] == "ack" and m["id"] == 5:
                got["ack"] = m
            if m["type"] == "error" and m["about"] == "study_log":
                got["error"] = m
            return len(got) == 2

        _recv_until(ws, both)  # the command's ack, and the log's error shown on every tab
        assert "cannot write the study log" in got["error"]["message"]
        assert runner.host.session.console.active_robot == 0
    runner.log.close()

"""End to end: a participant's study in a real headless Chromium (Debian's), driven by Playwright.

A tiny plan (one team size, so a training run and one trial per mode, with a short training
time limit and a fast clock) taken through the browser: the start page, the training run, a
teleoperation trial driven with the keyboard and ended by the participant, a semi-autonomous
trial, the questionnaire for each mode, the end page; then the export and ``usarteam report``.
Screenshots of a between-trials screen and of the questionnaire go to ``USARTEAM_UI_SHOTS``
when set (the ones in docs/ are made that way).
"""

from __future__ import annotations

import json
import sqlite3

from helpers_ui import running_server
from test_ui_e2e import _shot, _wait, browser  # noqa: F401 - the module's Chromium fixture
from usarteam.cli import main
from usarteam.experiments.human_study import StudyLog, load_questionnaire
from usarteam.ui.server import ConsoleHost
from usarteam.ui.session import load_spec_scene
from usarteam.ui.study import StudyConfig, StudyRunner, create_study_app


def _version(page) -> int:
    return page.evaluate("window.usarStudy.status ? window.usarStudy.status.version : -1")


def _phase(page, phase: str, after: int = -1) -> None:
    """Wait for the study screen ``phase`` newer than version ``after``."""
    page.wait_for_function(
        f"window.usarStudy.status && window.usarStudy.status.phase === '{phase}' "
        f"&& window.usarStudy.status.version > {after}",
        timeout=60_000,
    )


def _end_mission(page) -> None:
    page.keyboard.press("Shift+E")
    page.wait_for_selector("#end-yes")
    page.keyboard.press("Enter")


def test_a_study_in_chromium_to_the_questionnaire_and_the_report(
    browser,  # noqa: F811
    tmp_path,
    capsys,
) -> None:
    cache: dict = {}

    def scenes(spec):
        key = spec.scene_name()
        if key not in cache:
            cache[key] = load_spec_scene(spec)
        return cache[key]

    db = tmp_path / "study.sqlite"
    log = StudyLog(db)
    q = load_questionnaire()
    host = ConsoleHost(None, speed=8.0, scene_loader=scenes)
    config = StudyConfig(sizes=(5,), training_time_s=2.0, max_time_s=600.0, training_robots=2)
    runner = StudyRunner(host, log, q, config)
    with runner, running_server(host, app=create_study_app(runner)) as url:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        _phase(page, "welcome")
        # A bad ID is refused on the server, with the reason on the page.
        page.fill("#study-participant", "../../etc")
        page.click("#study-begin")
        page.wait_for_function("document.getElementById('study-error').textContent.length > 0")
        assert "participant ID" in page.inner_text("#study-error")
        assert runner.phase == "welcome"
        page.fill("#study-participant", "P01")
        page.keyboard.press("Enter")
        _phase(page, "between")
        box = page.inner_text("#study-box")
        assert "Training run" in box and "short practice run" in box and "does not count" in box
        # The training run ends by its time limit.
        v = _version(page)
        page.click("#study-next")
        _phase(page, "between", v + 1)
        box = page.inner_text("#study-box")
        assert "Trial 1 of 2" in box and "teleoperation mode, 5 robots" in box
        # Trial 1, teleoperation: take robot 2 over, drive it forward with the keyboard.
        v = _version(page)
        page.click("#study-next")
        _phase(page, "trial", v)
        page.wait_for_function("window.usarConsole.state && window.usarConsole.state.mission")
        page.wait_for_function(
            "window.usarConsole.mission && window.usarConsole.mission.mode === 'teleop'"
        )
        assert page.is_hidden("#study")
        for _ in range(2):
            page.keyboard.press("Tab")
        page.keyboard.press("t")
        _wait(lambda: host.session.console.active_robot == 2, "the takeover")
        page.keyboard.press("w")
        _wait(
            lambda: any(e[1] == "drive" for e in host.session.console.log.events),
            "a drive command",
        )
        v = _version(page)
        _end_mission(page)
        _phase(page, "between", v)
        box = page.inner_text("#study-box")
        assert "Trial 2 of 2" in box and "A new block begins" in box and "semi-autonomous" in box
        _shot(page, tmp_path, "study-between.png")
        # Trial 2, semi-autonomous: the robots explore; the participant ends it.
        v = _version(page)
        page.click("#study-next")
        _phase(page, "trial", v)
        page.wait_for_function(
            "window.usarConsole.mission && window.usarConsole.mission.mode === 'semi'"
        )
        _wait(lambda: host.session.mission.now_s > 5.0, "the semi trial to run")
        _end_mission(page)
        # The questionnaire: teleoperation first (the order the modes were used).
        _phase(page, "questionnaire")
        assert "the teleoperation mode" in page.inner_text("#study-box h1")
        assert page.locator("#study tr[data-item]").count() == len(q.items)
        page.click("#study-submit")  # nothing answered: the page says so, nothing is sent
        page.wait_for_selector("#study tr.missing")
        assert "answer every statement" in page.inner_text("#study-error")
        for i, item in enumerate(q.items):
            page.check(f'#study input[name="{item.id}"][value="{1 + i % 5}"]')
        _shot(page, tmp_path, "study-questionnaire.png")
        page.click("#study-submit")
        page.wait_for_function("window.usarStudy.status.questionnaire?.mode === 'semi'")
        for item in q.items:
            page.check(f'#study input[name="{item.id}"][value="4"]')
        page.click("#study-submit")
        _phase(page, "done")
        assert "The study is complete" in page.inner_text("#study-box")
        assert not errors, errors
        page.close()
    log.close()

    con = sqlite3.connect(db)
    trials = con.execute("SELECT condition, ended_by FROM trials ORDER BY id").fetchall()
    commands = [c for (c,) in con.execute("SELECT command FROM events WHERE trial = 2")]
    answers = dict(con.execute("SELECT item, value FROM answers WHERE mode = 'teleop'").fetchall())
    con.close()
    assert [(json.loads(c)["mode"], e) for c, e in trials] == [
        ("semi", "time_limit"),
        ("teleop", "operator"),
        ("semi", "operator"),
    ]
    assert commands[:3] == ["start", "take_control", "drive"] and commands[-1] == "end_mission"
    assert answers == {item.id: 1 + i % 5 for i, item in enumerate(q.items)}
    # The export and the report, as for simulated runs.
    out = tmp_path / "out"
    assert main(["study", "export", "--db", str(db), "--out", str(out)]) == 0
    assert "wrote 2 trials" in capsys.readouterr().out
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "(`study`)" in md and "Table 4" in md

"""End to end: the console in a real headless Chromium (Debian's), driven by Playwright.

A person's session in both modes: load the console, see the team, start, serve a help
request, take a robot over and drive it with the keyboard and with a gamepad (a stubbed
``navigator.getGamepads`` in the standard XBOX mapping), tag a victim, hand back, end the
mission. Each test saves a screenshot (``USARTEAM_UI_SHOTS=DIR`` keeps them there: the ones
in ``docs/`` are made that way).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from helpers_ui import running_server
from usarteam.ui.server import ConsoleHost
from usarteam.ui.session import MissionSpec, load_spec_scene

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

GAMEPAD_STUB = """
window.__pad = {
  id: "Xbox 360 Controller (XInput STANDARD GAMEPAD)", index: 0, connected: true,
  mapping: "standard", timestamp: 0, axes: [0, 0, 0, 0],
  buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })),
};
navigator.getGamepads = () => [window.__pad, null, null, null];
window.__press = (i, down) => {
  window.__pad.buttons[i] = { pressed: down, touched: down, value: down ? 1 : 0 };
};
"""


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        message = f"{CHROMIUM} is missing: `make test` installs Debian's chromium"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


def _wait(pred: Callable[[], object], what: str, timeout_s: float = 60.0) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _events(host: ConsoleHost) -> list[tuple[str, dict]]:
    with host.session.lock:
        return [(name, dict(args)) for _, name, args in host.session.console.log.events]


def _shot(page, tmp_path: Path, name: str) -> Path:
    keep = os.environ.get("USARTEAM_UI_SHOTS")
    out = Path(keep) / name if keep else tmp_path / name
    out.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(out))
    assert out.stat().st_size > 10_000
    return out


def _open(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.add_init_script(GAMEPAD_STUB)
    page.goto(url)
    page.wait_for_function("window.usarConsole && window.usarConsole.state !== null")
    return page, errors


def test_semi_autonomous_session_in_chromium(browser, tmp_path) -> None:
    spec = MissionSpec(scenario="study-5", robots=5, mode="semi", seed=0)
    scene = load_spec_scene(spec)
    host = ConsoleHost(spec, speed=4.0, scene_loader=lambda s: scene)
    with running_server(host) as url:
        page, errors = _open(browser, url)
        # The team: five robots in the team view, all AUTO; the start screen waits.
        assert page.locator("#team tbody tr").count() == 5
        assert page.locator("#team tbody td.mode-AUTO").count() == 5
        assert page.locator("#overlay-box").inner_text().startswith("Mission ready")
        page.keyboard.press("Space")
        _wait(lambda: host.session.started, "the mission to start")
        # A help request: an alert with its reason and age; one click jumps to the robot.
        page.wait_for_selector("#alerts li[data-robot]", timeout=90_000)
        first = page.evaluate("window.usarConsole.state.alerts[0]")
        robot, reason = first["robot"], first["reason"]
        alert = page.locator(f'#alerts li[data-alert="{first["id"]}"]')
        assert "ago" in alert.inner_text()
        alert.locator("button").click()
        assert page.evaluate("window.usarConsole.selected") == robot
        _shot(page, tmp_path, "console-semi-alert.png")
        # Take it over (T): MAN in the team view.
        page.keyboard.press("t")
        _wait(lambda: host.session.console.active_robot == robot, "the takeover")
        page.wait_for_function(
            f"window.usarConsole.state.robots[{robot}].mode === 'MAN'", timeout=10_000
        )
        if reason == "victim_uncertain":
            page.keyboard.press("c")  # confirm: resolve_victim, then a tag at that cell
            _wait(lambda: ("tag", {"robot": robot}) in _tags(host), "the confirm and tag")
            verdicts = [a for n, a in _events(host) if n == "resolve_victim"]
            assert verdicts and verdicts[-1]["is_victim"] is True
        # Drive it with the keyboard: up, left.
        for key, action in (("ArrowUp", "FORWARD"), ("ArrowLeft", "ROTATE_LEFT")):
            n = len(_events(host))
            page.keyboard.press(key)
            _wait(
                lambda a=action, n=n: any(
                    e == ("drive", {"robot": robot, "primitive": a}) for e in _events(host)[n:]
                ),
                f"a {action} drive",
            )
        # ... and with the gamepad: D-pad right, then the left stick forward.
        n = len(_events(host))
        page.evaluate("window.__press(15, true)")
        _wait(
            lambda: ("drive", {"robot": robot, "primitive": "ROTATE_RIGHT"}) in _events(host)[n:],
            "a gamepad rotate",
        )
        page.evaluate("window.__press(15, false)")
        # Tag a victim in front (keyboard G), then gamepad X.
        n = len(_events(host))
        page.keyboard.press("g")
        _wait(lambda: any(e[0] == "tag" for e in _events(host)[n:]), "a keyboard tag")
        n = len(_events(host))
        page.evaluate("window.__press(2, true)")
        _wait(lambda: any(e[0] == "tag" for e in _events(host)[n:]), "a gamepad tag")
        page.evaluate("window.__press(2, false)")
        _shot(page, tmp_path, "console-semi.png")
        # Hand back with one input (gamepad B): AUTO again.
        page.evaluate("window.__press(1, true)")
        _wait(lambda: _events(host)[-1][0] == "hand_back", "the hand-back")
        page.evaluate("window.__press(1, false)")
        page.wait_for_function(
            f"window.usarConsole.state.robots[{robot}].mode === 'AUTO'", timeout=10_000
        )
        assert host.session.console.active_robot is None
        names = [e[0] for e in _events(host)]
        assert names[0] == "take_control" and names[-1] == "hand_back"
        # The controller learned from it: the takeover closed a control interval.
        interval = host.session.console.log.intervals[0]
        assert interval.robot == robot and interval.end_s is not None
        assert errors == []
        page.close()


def _tags(host: ConsoleHost) -> list[tuple[str, dict]]:
    return [(n, {"robot": a["robot"]}) for n, a in _events(host) if n == "tag"]


def test_teleoperation_session_and_a_second_tab(browser, tmp_path) -> None:
    spec = MissionSpec(scenario="study-5", robots=3, mode="teleop", seed=1)
    scene = load_spec_scene(spec)
    host = ConsoleHost(spec, speed=2.0, scene_loader=lambda s: scene)
    with running_server(host) as url:
        page, errors = _open(browser, url)
        assert page.locator("#team tbody tr").count() == 3
        assert page.locator("#team tbody td.mode-MAN").count() == 3
        assert "visited" in page.locator("#legend").inner_text()
        # A second tab observes.
        other, other_errors = _open(browser, url)
        other.wait_for_function("window.usarConsole.role === 'observer'")
        # Start with the gamepad's Start button.
        page.evaluate("window.__press(9, true)")
        _wait(lambda: host.session.started, "the gamepad start")
        page.evaluate("window.__press(9, false)")
        # Next robot (Tab), drive: the console takes it over and drives it.
        page.keyboard.press("Tab")
        assert page.evaluate("window.usarConsole.selected") == 1
        page.keyboard.press("w")
        _wait(
            lambda: ("drive", {"robot": 1, "primitive": "FORWARD"}) in _events(host),
            "the teleop drive",
        )
        assert _events(host)[0] == ("take_control", {"robot": 1})
        # Gamepad: RB selects the next robot; the stick inside the dead zone does nothing,
        # pushed forward it drives.
        page.evaluate("window.__press(5, true)")
        page.wait_for_function("window.usarConsole.selected === 2")
        page.evaluate("window.__press(5, false)")
        n = len(_events(host))
        page.evaluate("window.__pad.axes = [0.1, -0.2, 0, 0]")
        time.sleep(0.5)
        assert not any(e[0] == "drive" for e in _events(host)[n:])
        page.evaluate("window.__pad.axes = [0.05, -0.95, 0, 0]")
        _wait(
            lambda: ("drive", {"robot": 2, "primitive": "FORWARD"}) in _events(host)[n:],
            "the stick drive",
        )
        page.evaluate("window.__pad.axes = [0, 0, 0, 0]")
        # The observer sees the robots move and cannot command.
        other.wait_for_function("window.usarConsole.state.active_robot === 2")
        other.keyboard.press("t")
        other.wait_for_function("window.usarConsole.errors.some(e => e.includes('observes'))")
        _shot(page, tmp_path, "console-teleop.png")
        # End the mission: Shift+E, then Enter.
        page.keyboard.press("Shift+E")
        page.wait_for_selector("#end-yes")
        page.keyboard.press("Enter")
        _wait(lambda: host.session.done, "the end of the mission")
        assert host.session.mission.ended_by == "operator"
        page.wait_for_function("window.usarConsole.state && window.usarConsole.state.done")
        assert "Mission over" in page.locator("#overlay-box").inner_text()
        assert errors == [] and other_errors == []
        other.close()
        page.close()

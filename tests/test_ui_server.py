"""The console server: the websocket protocol, bad messages, roles, reconnects, slow clients,
wall-clock pacing and a sequence of missions."""

from __future__ import annotations

import asyncio
import json
import threading
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from usarteam.cli import main
from usarteam.ui import protocol as proto
from usarteam.ui.server import Client, ConsoleHost, HostConfig, create_app
from usarteam.ui.session import (
    MissionSession,
    MissionSpec,
    SessionError,
    load_spec_scene,
)

TOKEN = "tab-one-0001"


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _recv_until(ws, pred, limit: int = 2000) -> dict:
    for _ in range(limit):
        msg = ws.receive_json()
        if pred(msg):
            return msg
    raise AssertionError("message not received")


def _reply(ws, msg_id: int) -> dict:
    return _recv_until(ws, lambda m: m["type"] in ("ack", "error") and m.get("id") == msg_id)


def _send(ws, msg_id: int, **msg) -> dict:
    ws.send_text(json.dumps({"id": msg_id, **msg}))
    return _reply(ws, msg_id)


@pytest.fixture(scope="module")
def study5():
    return load_spec_scene(MissionSpec(scenario="study-5", robots=5))


def _host(study5, mode="semi", robots=3, speed=8.0, **kw) -> ConsoleHost:
    spec = MissionSpec(scenario="study-5", robots=robots, mode=mode, seed=0)
    return ConsoleHost(spec, speed=speed, scene_loader=lambda s: study5, **kw)


# ---------------------------------------------------------------------------- protocol


def test_hello_then_mission_map_trails_state_and_camera(study5) -> None:
    host = _host(study5)
    with TestClient(create_app(host)) as client, client.websocket_connect("/ws") as ws:
        ack = _send(ws, 1, type="hello", token=TOKEN)
        assert ack == {"type": "ack", "id": 1, "about": "hello", "role": "operator", "protocol": 1}
        mission = _recv_until(ws, lambda m: m["type"] == "mission")
        assert mission["robots"] == 3 and mission["mode"] == "semi"
        assert (mission["rows"], mission["cols"]) == study5.shape
        assert len(mission["subscenes"]) == len(study5.subscenes)
        grid = _recv_until(ws, lambda m: m["type"] == "map")
        cells = np.frombuffer(__import__("base64").b64decode(grid["cells"]), dtype=np.uint8)
        assert cells.size == study5.shape[0] * study5.shape[1]
        state = _recv_until(ws, lambda m: m["type"] == "state")
        assert [r["id"] for r in state["robots"]] == [0, 1, 2]
        assert set(state["robots"][0]) >= {"mode", "subtask", "help", "idle_s", "heading"}
        assert state["clock"]["started"] is False  # waits for the operator
        assert set(state["metrics"]) >= {
            "coverage_pct",
            "victims_tagged",
            "collisions",
            "interaction_effort",
        }
        cam = _recv_until(ws, lambda m: m["type"] == "camera")
        assert cam["robot"] == 0 and (cam["width"], cam["height"]) == (320, 240)
        assert __import__("base64").b64decode(cam["jpeg"])[:2] == b"\xff\xd8"  # a JPEG
        assert _send(ws, 2, type="select", robot=2)["robot"] == 2
        cam = _recv_until(ws, lambda m: m["type"] == "camera" and m["robot"] == 2)
        assert _send(ws, 3, type="resume")["type"] == "ack"
        later = _recv_until(ws, lambda m: m["type"] == "state" and m["clock"]["time_s"] > 5)
        assert later["clock"]["started"] and not later["clock"]["paused"]
        trails = _recv_until(ws, lambda m: m["type"] == "trails")
        assert len(trails["points"]) == 3


def test_static_files_come_from_a_fixed_table(study5) -> None:
    host = _host(study5)
    with TestClient(create_app(host)) as client:
        page = client.get("/")
        assert page.status_code == 200 and "/static/console.js" in page.text
        assert client.get("/static/console.js").status_code == 200
        assert client.get("/static/console.css").headers["content-type"].startswith("text/css")
        for bad in ("index.html", "..%2Fserver.py", "%2e%2e%2f__init__.py", "session.py"):
            assert client.get(f"/static/{bad}").status_code == 404
        assert client.get("/static/../ui/server.py").status_code == 404


def test_bad_messages_get_one_error_line_and_change_nothing(study5) -> None:
    host = _host(study5)
    with TestClient(create_app(host)) as client, client.websocket_connect("/ws") as ws:
        # Out of turn: a command before hello.
        err = _send(ws, 1, type="take_control", robot=0)
        assert err["type"] == "error" and "hello first" in err["message"]
        assert _send(ws, 2, type="hello", token=TOKEN)["role"] == "operator"
        bad = [
            ("{not json", "not JSON"),
            ("[1, 2]", "expected a JSON object"),
            (json.dumps({"id": 3, "type": "fly"}), "unknown message type 'fly'"),
            (json.dumps({"id": 4, "robot": 0}), "unknown message type None"),
            (json.dumps({"id": 5, "type": "drive", "robot": 0}), "'action'"),
            (json.dumps({"id": 6, "type": "drive", "robot": 0, "action": "jump"}), "'action'"),
            (json.dumps({"id": 7, "type": "take_control", "robot": "0"}), "'robot'"),
            (json.dumps({"id": 8, "type": "take_control", "robot": 1.0}), "'robot'"),
            (json.dumps({"id": 9, "type": "take_control", "robot": -1}), "'robot'"),
            (json.dumps({"id": 10, "type": "take_control", "robot": 0, "x": 1}), "'x'"),
            (json.dumps({"id": 11, "type": "set_speed", "speed": 1e9}), "'speed'"),
            (json.dumps({"id": 12, "type": "tag", "robot": 0, "cell": [1]}), "'cell.1'"),
            (json.dumps({"id": 13, "type": "hello", "token": "../../etc"}), "'token'"),
            ("x" * (proto.MAX_MESSAGE_BYTES + 1), "limit"),
            (json.dumps({"type": "ping", "pad": "y" * 5000}), "limit"),
        ]
        for text, expect in bad:
            ws.send_text(text)
            err = _recv_until(ws, lambda m: m["type"] in ("ack", "error"))
            assert err["type"] == "error", text[:40]
            assert expect in err["message"], (expect, err["message"])
            assert "\n" not in err["message"]
        ws.send_bytes(b"\x00\x01")
        err = _recv_until(ws, lambda m: m["type"] in ("ack", "error"))
        assert "binary" in err["message"]
        # Well-formed but out of turn: the console refuses, nothing changes.
        refused = [
            ({"type": "drive", "robot": 0, "action": "forward"}, "AUTO"),
            ({"type": "hand_back", "robot": 1}, "already AUTO"),
            ({"type": "take_control", "robot": 7}, "no robot 7"),
            ({"type": "select", "robot": 7}, "no robot 7"),
            ({"type": "resolve_victim", "robot": 0, "is_victim": True}, "no victim candidate"),
            ({"type": "tag", "robot": 0, "cell": [9999, 0]}, "outside"),
            ({"type": "new_mission"}, "still running"),
            ({"type": "hello", "token": TOKEN, "protocol": 9}, "protocol"),
        ]
        for i, (msg, expect) in enumerate(refused, start=100):
            err = _send(ws, i, **msg)
            assert err["type"] == "error" and expect in err["message"], (msg, err)
            assert err["about"] == msg["type"]
        # take_control then a tag outside the map: refused after the takeover, nothing queued.
        assert _send(ws, 200, type="take_control", robot=0)["type"] == "ack"
        assert _send(ws, 201, type="tag", robot=0, cell=[0, 9999])["type"] == "error"
        session = host.session
        assert [e[1] for e in session.console.log.events] == ["take_control"]
        assert session.console.queued(0) == 0
        assert _send(ws, 202, type="ping")["type"] == "ack"  # the connection is still fine


def test_second_tab_observes_and_cannot_command(study5) -> None:
    host = _host(study5)
    with (
        TestClient(create_app(host)) as client,
        client.websocket_connect("/ws") as op,
        client.websocket_connect("/ws") as obs,
    ):
        assert _send(op, 1, type="hello", token=TOKEN)["role"] == "operator"
        assert _send(obs, 1, type="hello", token="tab-two-0002")["role"] == "observer"
        err = _send(obs, 2, type="resume")
        assert err["type"] == "error" and "observes" in err["message"]
        assert _send(obs, 3, type="claim")["type"] == "error"  # the operator is connected
        assert _send(obs, 4, type="select", robot=1)["type"] == "ack"  # observers may look
        _recv_until(obs, lambda m: m["type"] == "camera" and m["robot"] == 1)
        assert _send(op, 5, type="resume")["type"] == "ack"
        s = _recv_until(obs, lambda m: m["type"] == "state" and m["clock"]["started"])
        assert s["operator_connected"] is True
        assert not host.session.console.log.events


def test_reconnect_picks_up_the_running_mission(study5) -> None:
    host = _host(study5)
    with TestClient(create_app(host)) as client:
        with client.websocket_connect("/ws") as ws:
            _send(ws, 1, type="hello", token=TOKEN)
            _send(ws, 2, type="resume")
            assert _send(ws, 3, type="take_control", robot=1)["type"] == "ack"
            # Wait for the clock to have moved (a loaded machine may take a while to).
            _recv_until(
                ws,
                lambda m: (
                    m["type"] == "state" and m["active_robot"] == 1 and m["clock"]["time_s"] > 0
                ),
                limit=100_000,
            )
        # The tab closed: an observer may claim the seat; the operator's tab is not back.
        with client.websocket_connect("/ws") as other:
            assert _send(other, 1, type="hello", token="tab-two-0002")["role"] == "operator"
        with client.websocket_connect("/ws") as ws:
            assert _send(ws, 1, type="hello", token=TOKEN)["role"] == "operator"
            first: dict[str, dict] = {}
            while len(first) < 4:
                m = ws.receive_json()
                first.setdefault(m["type"], m)
            assert first["mission"]["mission"] == 1  # the same mission, still running
            state = first["state"]
            assert state["active_robot"] == 1 and state["robots"][1]["mode"] == "MAN"
            assert state["clock"]["time_s"] > 0
            # The whole trail so far arrives in the first trails message.
            assert first["trails"]["start"] == [0, 0, 0]
            assert all(len(p) >= 1 for p in first["trails"]["points"])
            assert _send(ws, 2, type="drive", robot=1, action="rotate_left")["type"] == "ack"
            assert _send(ws, 3, type="hand_back", robot=1)["type"] == "ack"
        events = [e[1] for e in host.session.console.log.events]
        assert events == ["take_control", "drive", "hand_back"]


def test_a_stalled_tab_never_holds_up_the_mission_or_other_tabs(study5) -> None:
    """A tab whose socket never drains: its sender waits on one send; the others go on."""
    host = _host(study5, speed=20.0)
    host.session.resume()

    async def scenario() -> tuple[int, int, float, float]:
        host._loop = asyncio.get_running_loop()
        never = asyncio.Event()
        got: list[str] = []

        async def stalled_send(text: str) -> None:
            await never.wait()

        async def good_send(text: str) -> None:
            got.append(text)

        slow, good = Client(host, stalled_send), Client(host, good_send)
        for c in (slow, good):
            c.role = "observer"
            host.connect(c)
        tasks = [asyncio.create_task(c.run_sender()) for c in (slow, good)]
        t0 = host.session.mission.now_s
        stop = threading.Event()

        def sim() -> None:  # the simulation thread, as the server runs it
            while not stop.is_set():
                host.tick(0.02)
                time.sleep(0.005)

        th = threading.Thread(target=sim)
        th.start()
        try:
            while host.session.mission.now_s < t0 + 30 and host.ticks < 5000:
                await asyncio.sleep(0.01)
        finally:
            stop.set()
            th.join()
        await asyncio.sleep(0.05)
        for t in tasks:
            t.cancel()
        states = sum(1 for g in got if json.loads(g)["type"] == "state")
        return slow.sent_states, states, t0, host.session.mission.now_s

    slow_states, good_states, t0, t1 = asyncio.run(scenario())
    assert t1 >= t0 + 30  # the mission went on
    assert slow_states == 0  # stuck in its first send, nothing queued behind it
    assert good_states > 10  # the other tab kept getting states


def test_a_tab_that_reads_nothing_is_not_sent_a_backlog(study5) -> None:
    """Newest state wins: a tab that reads rarely gets the latest state, not every one."""
    host = _host(study5, speed=20.0)
    host.session.resume()
    sent: list[dict] = []

    async def scenario() -> None:
        host._loop = asyncio.get_running_loop()
        gate = asyncio.Event()

        async def slow_send(text: str) -> None:
            await gate.wait()
            gate.clear()
            sent.append(json.loads(text))

        c = Client(host, slow_send)
        c.role = "observer"
        host.connect(c)
        task = asyncio.create_task(c.run_sender())
        for _ in range(20):  # 20 ticks while the tab is busy with one send
            host.tick(0.02)
            await asyncio.sleep(0)
        for _ in range(30):
            gate.set()
            await asyncio.sleep(0.01)
        task.cancel()

    asyncio.run(scenario())
    states = [m for m in sent if m["type"] == "state"]
    assert states and states[-1]["seq"] == host.latest.seq
    assert len(states) <= 3  # not 20


def test_a_real_server_binds_loopback_and_serves_the_page(study5) -> None:
    import urllib.request

    from websockets.sync.client import connect

    from helpers_ui import running_server

    host = _host(study5)
    with running_server(host) as url:
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url + "/") as r:
            assert b"usarteam console" in r.read()
        with connect(url.replace("http", "ws") + "/ws") as ws:
            ws.send(json.dumps({"type": "hello", "token": TOKEN, "id": 1}))
            seen = set()
            while "state" not in seen:
                seen.add(json.loads(ws.recv(timeout=20))["type"])
            assert seen >= {"ack", "mission", "map", "trails", "state"}
            ws.send("z" * 70_000)  # past uvicorn's frame limit: the socket is closed
            with pytest.raises(Exception):  # noqa: B017 - any close error
                for _ in range(1000):
                    ws.recv(timeout=20)
        # ... and the server goes on serving new tabs.
        with connect(url.replace("http", "ws") + "/ws") as ws:
            ws.send(json.dumps({"type": "hello", "token": TOKEN, "id": 1}))
            assert json.loads(ws.recv(timeout=20))["type"] == "ack"


# ---------------------------------------------------------------------------- the session


def test_wall_clock_pacing_pause_resume_and_speed(study5) -> None:
    clock = FakeClock()
    s = MissionSession(MissionSpec(robots=2, mode="teleop"), study5, speed=2.0, clock=clock)
    clock.t += 5
    s.tick()
    assert s.mission.now_s == 0.0  # not started: waits for the operator
    s.resume()
    clock.t += 3
    s.tick()
    assert s.mission.now_s == pytest.approx(6.0)
    s.pause()
    clock.t += 10
    s.tick()
    assert s.mission.now_s == pytest.approx(6.0)
    s.resume()
    s.set_speed(0.5)
    clock.t += 4
    s.tick()
    assert s.mission.now_s == pytest.approx(8.0)
    s.command("take_control", robot=1)
    s.command("drive", robot=1, action="forward")
    assert s.console.log.events[0][0] == pytest.approx(8.0)  # stamped when given
    with pytest.raises(ValueError, match="speed"):
        s.set_speed(0)


def test_serving_a_help_request_in_semi_mode(study5) -> None:
    clock = FakeClock()
    s = MissionSession(MissionSpec(robots=5, seed=0), study5, speed=1.0, clock=clock)
    s.resume()
    for _ in range(600):
        clock.t += 0.5
        s.tick(budget_s=10)
        if s.state()["alerts"]:
            break
    alert = s.state()["alerts"][-1]  # the oldest
    robot = alert["robot"]
    s.command("take_control", robot=robot)
    st = s.state()
    assert st["robots"][robot]["mode"] == "MAN" and st["active_robot"] == robot
    assert [a["id"] for a in st["serving"]] == [alert["id"]]
    assert all(a["id"] != alert["id"] for a in st["alerts"])  # served: no longer an alert
    if alert["reason"] == "victim_uncertain":
        out = s.command("resolve_victim", robot=robot, is_victim=True)
        assert out["cell"] == alert["cell"]
        assert s.state()["serving"] == []  # settled by the verdict
        s.command("tag", robot=robot, cell=out["cell"])
    else:
        s.command("drive", robot=robot, action="forward")
    s.command("hand_back", robot=robot)
    assert s.state()["robots"][robot]["mode"] == "AUTO"
    names = [e[1] for e in s.console.log.events]
    assert names[0] == "take_control" and names[-1] == "hand_back"
    with pytest.raises(SessionError, match="reported no victim candidate"):
        s.command("resolve_victim", robot=robot, is_victim=False)


def test_teleop_every_robot_man_one_at_a_time(study5) -> None:
    s = MissionSession(MissionSpec(robots=3, mode="teleop"), study5, clock=FakeClock())
    st = s.state()
    assert {r["mode"] for r in st["robots"]} == {"MAN"}
    assert st["alerts"] == [] and st["supervised"] is False
    s.command("take_control", robot=0)
    s.command("take_control", robot=2)  # switching: the operator drives one at a time
    assert s.state()["active_robot"] == 2
    s.command("drive", robot=2, action="forward")
    s.command("drive", robot=2, action="rotate_left")
    assert s.console.queued(2) == 2 and s.state()["robots"][2]["queued"] == 2
    s.resume()
    s.tick()  # the first primitive starts: one left in the queue
    assert s.console.queued(2) == 1
    with pytest.raises(ValueError, match="teleoperation"):
        s.command("hand_back", robot=2)
    _, grid = s.map_grid()
    assert set(np.unique(grid).tolist()) <= {0, 1, 4}


def test_a_sequence_of_missions_and_their_outcomes(study5) -> None:
    """What a study runner needs: start a mission, hear of its end, read its outcome."""
    host = _host(study5, mode="teleop", robots=2, config=HostConfig(camera_hz=1))
    ended: list[MissionSession] = []
    host.add_end_listener(ended.append)
    first = host.session
    first.resume()
    first.command("take_control", robot=0)
    first.command("drive", robot=0, action="rotate_left")
    first.command("end_mission")
    host.tick()
    host.tick()
    assert ended == [first]  # once
    outcome, metrics = first.result()
    assert metrics.ended_by == "operator" and metrics.mode == "teleop"
    assert outcome.log.events[0][1] == "take_control"
    second = host.start_mission(MissionSpec(scenario="study-5", robots=3, mode="semi", seed=4))
    assert second.mission_id == 2 and host.session is second
    bundle = host.tick()
    assert json.loads(bundle.mission_json)["robots"] == 3
    with pytest.raises(SessionError, match="ended"):
        first.command("take_control", robot=0)


def test_cli_ui_rejects_bad_flags_with_one_line(capsys, monkeypatch) -> None:
    import usarteam.ui.server

    def no_serving(*args, **kwargs):
        raise AssertionError("a bad flag must stop the command before it serves")

    monkeypatch.setattr(usarteam.ui.server, "serve", no_serving)
    for argv, expect in (
        (["ui", "--scenario", "no-such-scene"], "neither a built-in scene"),
        (["ui", "--scenario", "study-5", "--robots", "500"], "start poses"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("usarteam: error:") and expect in err and "\n" not in err
    for argv in (["ui", "--speed", "0"], ["ui", "--port", "99999"], ["ui", "--mode", "x"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2

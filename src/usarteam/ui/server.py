"""The console's web server: one mission (or a sequence of them), any number of browser tabs.

:class:`ConsoleHost` owns the running :class:`~usarteam.ui.session.MissionSession` and a
simulation thread that paces it by the wall clock, builds the state ``state_hz`` times a
second and renders the selected robots' camera frames ``camera_hz`` times a second. Each
connected tab has a :class:`Client` with one slot per kind of message (state, map, trails,
camera) holding only the newest: its sender task sends what is newer than what that tab has
got, so a slow or stalled tab only skips states and never holds up the mission or the others.

:func:`create_app` wraps a host in a FastAPI app: ``GET /`` (the console), ``GET
/static/{name}`` (its script and style sheet, from a fixed table: nothing a client sends is
used as a file path) and the websocket ``/ws``.

A study runner starts missions one after another with :meth:`ConsoleHost.start_mission` and
hears of each end through :meth:`ConsoleHost.add_end_listener`; it can add message types of
its own with :meth:`ConsoleHost.add_handler`.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, Response

from usarteam.control.console import ConsoleError
from usarteam.ui import protocol as proto
from usarteam.ui.session import (
    MissionSession,
    MissionSpec,
    SessionError,
    load_spec_scene,
    next_spec,
)

STATIC_FILES = {
    "console.js": "text/javascript; charset=utf-8",
    "console.css": "text/css; charset=utf-8",
}
"""The front end's files by name (package data in ``usarteam/ui/static``): a fixed table."""

MAX_REPLIES = 256
"""Replies waiting for a tab that does not read them; past this the tab is disconnected."""


@dataclass(frozen=True)
class HostConfig:
    """Rates of the console server."""

    state_hz: float = 20.0
    """States built and offered to the tabs per second (each tab gets the newest)."""
    camera_hz: float = 10.0
    """Camera frames rendered per second for each robot some tab is looking at."""
    max_cameras: int = 4
    """At most this many different robots' cameras are rendered per tick (many tabs)."""
    jpeg_quality: int = 80
    """JPEG quality of the camera frames (1-95)."""
    sim_budget: float = 0.6
    """Share of each tick the simulation may use; the rest builds and sends states."""


@dataclass
class Bundle:
    """What one tick produced for every tab: encoded once, shared."""

    mission: int
    seq: int
    state_json: str
    mission_json: str
    map_version: int
    map_json: str
    trails: list[list[tuple[int, int]]]
    trail_lengths: list[int]
    cameras: dict[int, tuple[int, str]] = field(default_factory=dict)
    """robot -> (frame number, camera message JSON)."""


class Client:
    """One browser tab: its role, selection, what it has been sent and its reply queue."""

    def __init__(self, host: ConsoleHost, send: Callable[[str], Awaitable[None]]) -> None:
        self.host = host
        self._send = send
        self.token: str | None = None
        self.role = "none"
        """``"none"`` (before hello), ``"operator"`` or ``"observer"``."""
        self.selected = 0
        self.replies: deque[str] = deque()
        self.wake = asyncio.Event()
        self.sent_mission = -1
        self.sent_seq = -1
        self.sent_map = -1
        self.sent_trails: list[int] = []
        self.sent_camera = (-1, -1)
        self.sent_states = 0
        self.overflow = False

    def reply(self, text: str) -> None:
        if len(self.replies) >= MAX_REPLIES:
            self.overflow = True
        else:
            self.replies.append(text)
        self.wake.set()

    async def run_sender(self) -> None:
        """Send, whenever woken, the replies and whatever is newer than what was sent."""
        while True:
            await self.wake.wait()
            self.wake.clear()
            if self.overflow:
                return
            while self.replies:
                await self._send(self.replies.popleft())
            b = self.host.latest
            if b is None or self.role == "none":
                continue
            if b.mission != self.sent_mission:
                await self._send(b.mission_json)
                self.sent_mission = b.mission
                self.sent_map = -1
                self.sent_trails = [0] * len(b.trail_lengths)
                self.sent_camera = (-1, -1)
            if b.map_version != self.sent_map:
                await self._send(b.map_json)
                self.sent_map = b.map_version
            delta = [b.trails[i][self.sent_trails[i] : n] for i, n in enumerate(b.trail_lengths)]
            if any(delta):
                await self._send(
                    json.dumps(
                        {
                            "type": "trails",
                            "mission": b.mission,
                            "start": self.sent_trails,
                            "points": [[list(p) for p in d] for d in delta],
                        }
                    )
                )
                self.sent_trails = list(b.trail_lengths)
            if b.seq != self.sent_seq:
                await self._send(b.state_json)
                self.sent_seq = b.seq
                self.sent_states += 1
            cam = b.cameras.get(self.selected)
            if cam is not None and (self.selected, cam[0]) != self.sent_camera:
                await self._send(cam[1])
                self.sent_camera = (self.selected, cam[0])


Handler = Callable[["Client", proto.ClientMessage], Awaitable[dict[str, Any] | None]]


class ConsoleHost:
    """The running mission and the tabs watching it (see the module docstring).

    Args:
        spec: The first mission (``None``: wait for :meth:`start_mission`).
        speed: Simulated seconds per wall-clock second.
        config: Rates.
        scene_loader: ``spec -> Scene`` (default :func:`load_spec_scene`).
    """

    def __init__(
        self,
        spec: MissionSpec | None,
        *,
        speed: float = 1.0,
        config: HostConfig = HostConfig(),
        scene_loader: Callable[[MissionSpec], Any] = load_spec_scene,
    ) -> None:
        self.config = config
        self.speed = speed
        self._scene_loader = scene_loader
        self.session: MissionSession | None = None
        self.latest: Bundle | None = None
        self.clients: set[Client] = set()
        self.operator: Client | None = None
        self._operator_token: str | None = None
        self._end_listeners: list[Callable[[MissionSession], None]] = []
        self._reported: set[int] = set()
        self._handlers: dict[str, Handler] = {}
        self._registry = dict(proto.MESSAGES)
        self._mission_count = 0
        self._seq = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._kick = threading.Event()
        self._frames: dict[int, tuple[float, int, str]] = {}
        self.ticks = 0
        if spec is not None:
            self.start_mission(spec)

    # ------------------------------------------------------------------ missions

    def start_mission(self, spec: MissionSpec, *, speed: float | None = None) -> MissionSession:
        """End the current mission (if any) and set up ``spec``'s, paused until the operator
        starts it (or :meth:`MissionSession.resume`).

        Raises:
            ScenarioError: The spec's scene cannot be loaded.
        """
        scene = self._scene_loader(spec)
        old = self.session
        if old is not None and not old.done:
            old.end()
        self._mission_count += 1
        session = MissionSession(
            spec,
            scene,
            speed=self.speed if speed is None else speed,
            mission_id=self._mission_count,
        )
        self.session = session
        self._frames = {}
        self._kick.set()
        return session

    def add_end_listener(self, listener: Callable[[MissionSession], None]) -> None:
        """Call ``listener(session)`` once when a mission ends (from the simulation thread;
        :meth:`MissionSession.result` gives its outcome and metrics)."""
        self._end_listeners.append(listener)

    def add_handler(self, model: type[proto.ClientMessage], handler: Handler) -> None:
        """Accept a message type of one's own (a study's participant form, questionnaire)."""
        name = model.model_fields["type"].annotation.__args__[0]  # type: ignore[union-attr]
        self._registry[name] = model
        self._handlers[name] = handler

    # ------------------------------------------------------------------ simulation thread

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Start the simulation thread (the app does on startup)."""
        self._loop = loop
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="usarteam-console-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the simulation thread."""
        self._stop.set()
        self._kick.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def _run(self) -> None:
        period = 1.0 / self.config.state_hz
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                self.tick(budget_s=period * self.config.sim_budget)
            except Exception as exc:  # a bug must not silently freeze the console
                traceback.print_exc(file=sys.stderr)
                self._broadcast_error(f"simulation error: {type(exc).__name__}: {exc}")
                self._stop.wait(1.0)
            left = period - (time.perf_counter() - t0)
            if left > 0:
                self._kick.wait(left)
            self._kick.clear()

    def tick(self, budget_s: float = 0.03) -> Bundle | None:
        """One step of the simulation thread: run the mission, build and offer the state."""
        session = self.session
        if session is None:
            return None
        session.tick(budget_s)
        self.ticks += 1
        bundle = self._build(session)
        self.latest = bundle
        if session.done and session.mission_id not in self._reported:
            self._reported.add(session.mission_id)
            for listener in self._end_listeners:
                listener(session)
        self._wake_all()
        return bundle

    def _build(self, session: MissionSession) -> Bundle:
        self._seq += 1
        with session.lock:
            state = session.state()
            version, grid = session.map_grid()
            trails = session.trails()
            lengths = [len(t) for t in trails]
            info = session.mission_info()
        state["seq"] = self._seq
        state["operator_connected"] = self.operator is not None
        map_json = json.dumps(
            {
                "type": "map",
                "mission": session.mission_id,
                "version": version,
                "rows": int(grid.shape[0]),
                "cols": int(grid.shape[1]),
                "cells": base64.b64encode(grid.tobytes()).decode("ascii"),
            }
        )
        return Bundle(
            mission=session.mission_id,
            seq=self._seq,
            state_json=json.dumps(state),
            mission_json=json.dumps(info),
            map_version=version,
            map_json=map_json,
            trails=trails,
            trail_lengths=lengths,
            cameras=self._cameras(session),
        )

    def _cameras(self, session: MissionSession) -> dict[int, tuple[int, str]]:
        wanted = sorted({c.selected for c in list(self.clients) if c.role != "none"})
        wanted = [r for r in wanted if 0 <= r < session.spec.robots][: self.config.max_cameras]
        now = time.perf_counter()
        out: dict[int, tuple[int, str]] = {}
        for robot in wanted:
            last = self._frames.get(robot)
            if last is None or now - last[0] >= 1.0 / self.config.camera_hz - 1e-3:
                jpeg, t = session.camera_jpeg(robot, self.config.jpeg_quality)
                n = 1 if last is None else last[1] + 1
                msg = json.dumps(
                    {
                        "type": "camera",
                        "mission": session.mission_id,
                        "robot": robot,
                        "frame": n,
                        "time_s": round(t, 2),
                        "width": 320,
                        "height": 240,
                        "jpeg": base64.b64encode(jpeg).decode("ascii"),
                    }
                )
                last = (now, n, msg)
                self._frames[robot] = last
            out[robot] = (last[1], last[2])
        return out

    def _wake_all(self) -> None:
        loop = self._loop
        if loop is None:
            return
        for c in list(self.clients):
            loop.call_soon_threadsafe(c.wake.set)

    def broadcast(self, text: str) -> None:
        """Send a message (JSON text) to every connected tab, from any thread (a study
        runner's screens)."""
        loop = self._loop
        if loop is None:
            return
        for c in list(self.clients):
            loop.call_soon_threadsafe(c.reply, text)

    def _broadcast_error(self, message: str) -> None:
        loop = self._loop
        if loop is None:
            return
        text = proto.reply_error(message)
        for c in list(self.clients):
            loop.call_soon_threadsafe(c.reply, text)

    # ------------------------------------------------------------------ clients

    def connect(self, client: Client) -> None:
        self.clients.add(client)

    def disconnect(self, client: Client) -> None:
        self.clients.discard(client)
        if self.operator is client:
            self.operator = None
            self._kick.set()

    async def handle(self, client: Client, text: str | bytes) -> None:
        """Read one message from ``client`` and reply (``ack`` or ``error``)."""
        try:
            msg = proto.parse_message(text, self._registry)
        except proto.ProtocolError as exc:
            client.reply(proto.reply_error(str(exc), exc.msg_id, exc.kind))
            return
        kind = msg.type  # type: ignore[attr-defined]
        try:
            extra = await self._dispatch(client, msg, kind)
        except (SessionError, ConsoleError, ValueError) as exc:
            client.reply(proto.reply_error(str(exc), msg.id, kind))
            return
        client.reply(proto.reply_ack(msg.id, kind, **(extra or {})))
        self._kick.set()

    async def _dispatch(
        self, client: Client, msg: proto.ClientMessage, kind: str
    ) -> dict[str, Any] | None:
        if kind == "hello":
            return self._hello(client, msg)  # type: ignore[arg-type]
        if client.role == "none":
            raise SessionError(f"{kind} before hello: send hello first")
        if kind == "ping":
            return {}
        if kind == "select":
            client.selected = int(msg.robot)  # type: ignore[attr-defined]
            session = self.session
            if session is not None and client.selected >= session.spec.robots:
                raise SessionError(
                    f"no robot {client.selected}: this team has robots 0..{session.spec.robots - 1}"
                )
            return {"robot": client.selected}
        if kind == "claim":
            if self.operator is not None and self.operator is not client:
                raise SessionError("the operator's tab is connected: this tab can only observe")
            self._seat(client)
            return {"role": "operator"}
        if kind in self._handlers:
            return await self._handlers[kind](client, msg)
        if client.role != "operator":
            raise SessionError(f"{kind}: this tab observes; only the operator's tab sends commands")
        session = self.session
        if session is None:
            raise SessionError(f"{kind}: no mission is running")
        if kind in proto.CONSOLE_COMMANDS:
            args = msg.model_dump(exclude={"type", "id"})
            return await asyncio.to_thread(session.command, kind, **args)
        if kind == "pause":
            await asyncio.to_thread(session.pause)
            return {}
        if kind == "resume":
            await asyncio.to_thread(session.resume)
            return {}
        if kind == "set_speed":
            await asyncio.to_thread(session.set_speed, float(msg.speed))  # type: ignore[attr-defined]
            self.speed = session.pacer.speed
            return {"speed": session.pacer.speed}
        if kind == "new_mission":
            if not session.done:
                raise SessionError("new_mission: the mission is still running; end it first")
            new = await asyncio.to_thread(self.start_mission, next_spec(session.spec))
            return {"mission": new.mission_id}
        raise SessionError(f"{kind}: not handled by this server")

    def _hello(self, client: Client, msg: proto.Hello) -> dict[str, Any]:
        if msg.protocol != proto.PROTOCOL_VERSION:
            raise SessionError(
                f"protocol {msg.protocol}: this server speaks protocol {proto.PROTOCOL_VERSION}"
            )
        client.token = msg.token
        if self.operator is None or msg.token == self._operator_token:
            if self.operator is not None and self.operator is not client:
                self.operator.role = "observer"  # the same tab reconnected: the old socket observes
            self._seat(client)
        else:
            client.role = "observer"
        client.sent_mission = -1
        client.wake.set()
        return {"role": client.role, "protocol": proto.PROTOCOL_VERSION}

    def _seat(self, client: Client) -> None:
        self.operator = client
        self._operator_token = client.token
        client.role = "operator"
        for other in list(self.clients):
            if other is not client and other.role == "operator":
                other.role = "observer"


def _static(name: str) -> str:
    return resources.files("usarteam.ui").joinpath("static", name).read_text(encoding="utf-8")


def create_app(
    host: ConsoleHost, *, extra_files: dict[str, tuple[str, str]] | None = None
) -> FastAPI:
    """The FastAPI app serving ``host``'s console.

    Args:
        host: The console host.
        extra_files: More front-end files, ``name -> (text, media type)`` (a study's page
            script and style sheet): served under ``/static/NAME`` like the console's own, and
            loaded by the console page (``.js`` after the console's script, ``.css`` after its
            style sheet).
    """
    pages = {name: (_static(name), kind) for name, kind in STATIC_FILES.items()}
    index = _static("index.html")
    for name, (text, kind) in (extra_files or {}).items():
        if name in pages or not name.replace(".", "").replace("-", "").isalnum():
            raise ValueError(f"extra front-end file {name!r}: taken, or not a plain file name")
        pages[name] = (text, kind)
        if name.endswith(".js"):
            index = index.replace("</body>", f'<script src="/static/{name}"></script>\n</body>')
        elif name.endswith(".css"):
            tag = f'<link rel="stylesheet" href="/static/{name}">'
            index = index.replace("</head>", f"{tag}\n</head>")

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        host.start(asyncio.get_running_loop())
        try:
            yield
        finally:
            host.stop()

    app = FastAPI(title="usarteam console", lifespan=lifespan, docs_url=None, redoc_url=None)
    app.state.host = host

    @app.get("/", response_class=HTMLResponse)
    async def console_page() -> HTMLResponse:
        return HTMLResponse(index, headers={"Cache-Control": "no-store"})

    @app.get("/static/{name}")
    async def static_file(name: str) -> Response:
        page = pages.get(name)  # a fixed table: the name is a key, never a path
        if page is None:
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(page[0], media_type=page[1], headers={"Cache-Control": "no-store"})

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        await websocket.accept()
        client = Client(host, websocket.send_text)
        host.connect(client)
        sender = asyncio.create_task(client.run_sender())
        try:
            while True:
                message = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                await host.handle(client, text if text is not None else message.get("bytes", b""))
                if client.overflow:
                    break
        except WebSocketDisconnect:
            pass
        finally:
            host.disconnect(client)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            if client.overflow:
                with contextlib.suppress(Exception):
                    await websocket.close(code=1008, reason="too many unread replies")

    return app


def serve(
    host: ConsoleHost,
    *,
    host_addr: str = "127.0.0.1",
    port: int = 8000,
    app: FastAPI | None = None,
) -> None:
    """Serve the console (or ``app``, built on ``host``) with uvicorn until interrupted."""
    import uvicorn

    uvicorn.run(
        create_app(host) if app is None else app,
        host=host_addr,
        port=port,
        log_level="warning",
        ws="websockets-sansio",
        ws_max_size=64 * 1024,
    )

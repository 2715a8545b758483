"""State updates and camera frames per second the operator console delivers to a browser tab.

Starts ``usarteam ui`` in its own process (as a person would) on 127.0.0.1 with a free port,
connects ``--clients`` websocket clients (the first is the operator: it starts the mission and
selects robot 0, so the camera stream is on; the others observe other robots' cameras), and
counts for ``--seconds`` of wall-clock time what each receives: ``state`` messages, ``camera``
frames, bytes, and how far the mission clock moved (the effective speed). ``--stalled`` adds a
tab that connects, selects a camera and never reads a byte: the other tabs' figures show
whether it holds anything up.

    .venv/bin/python benchmarks/console.py [--robots 20] [--mode semi] [--seconds 20]
        [--speed 1] [--clients 1] [--stalled]

Prints one line per client and a summary; the figures in docs/console.md come from it.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from websockets.sync.client import connect


@dataclass
class Counts:
    states: int = 0
    cameras: int = 0
    bytes: int = 0
    first_time_s: float | None = None
    last_time_s: float = 0.0
    errors: list[str] = field(default_factory=list)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _client(url: str, token: str, robot: int, operator: bool, stop: threading.Event, out: Counts):
    with connect(url, max_size=2**24) as ws:
        ws.send(json.dumps({"type": "hello", "token": token, "id": 1}))
        ws.send(json.dumps({"type": "select", "robot": robot, "id": 2}))
        if operator:
            ws.send(json.dumps({"type": "resume", "id": 3}))
        counting = False
        while not stop.is_set() or not counting:
            try:
                text = ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            msg = json.loads(text)
            kind = msg["type"]
            if not counting:
                # Count from the first state of the running mission on.
                if kind == "state" and msg["clock"]["started"]:
                    counting = True
                    out.first_time_s = msg["clock"]["time_s"]
                continue
            out.bytes += len(text)
            if kind == "state":
                out.states += 1
                out.last_time_s = msg["clock"]["time_s"]
            elif kind == "camera":
                out.cameras += 1
            elif kind == "error":
                out.errors.append(msg["message"])


STALLED_TAB = """
import json, sys, time
from websockets.sync.client import connect
with connect(sys.argv[1], max_size=2**24, max_queue=1) as ws:
    ws.send(json.dumps({"type": "hello", "token": "stalled-tab-0", "id": 1}))
    ws.send(json.dumps({"type": "select", "robot": 1, "id": 2}))
    time.sleep(float(sys.argv[2]))
"""
"""A tab that never reads, in a process of its own (as a frozen browser tab would be): the
client library stops reading once its queue of one message is full, so the server's socket
buffer fills and its sends to this tab block."""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--mode", choices=("semi", "teleop"), default="semi")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--clients", type=int, default=1)
    ap.add_argument("--stalled", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    port = _free_port()
    cmd = [
        sys.executable,
        "-m",
        "usarteam.cli",
        "ui",
        "--robots",
        str(args.robots),
        "--mode",
        args.mode,
        "--speed",
        str(args.speed),
        "--seed",
        str(args.seed),
        "--port",
        str(port),
    ]
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = server.stdout.readline()  # the scene line, printed once the mission is set up
        server.stdout.readline()  # the URL line
        url = f"ws://127.0.0.1:{port}/ws"
        for _ in range(200):  # until uvicorn listens
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    break
            except OSError:
                time.sleep(0.05)
        print(first.strip())
        stop = threading.Event()
        counts = [Counts() for _ in range(args.clients)]
        threads = [
            threading.Thread(
                target=_client,
                args=(url, f"bench-tab-{i:04d}", i % args.robots, i == 0, stop, counts[i]),
            )
            for i in range(args.clients)
        ]
        # The operator's tab first (the first hello gets the operator's seat); once it counts,
        # the observers; then measure for --seconds.
        t0 = time.monotonic()
        threads[0].start()
        while counts[0].first_time_s is None and time.monotonic() - t0 < 120:
            if not threads[0].is_alive():
                raise SystemExit("the operator's client failed (see above)")
            time.sleep(0.05)
        if counts[0].first_time_s is None:
            raise SystemExit(f"no running mission after 120 s: {counts[0].errors}")
        for t in threads[1:]:
            t.start()
        time.sleep(1.0 if len(threads) > 1 else 0.0)
        stalled = None
        if args.stalled:  # after the operator took its seat: the stalled tab observes
            stalled = subprocess.Popen(
                [sys.executable, "-c", STALLED_TAB, url, str(args.seconds + 130)],
                stderr=subprocess.DEVNULL,  # its library's keepalive complaints
            )
            time.sleep(2.0)
        start = time.monotonic()
        snap = [(c.states, c.cameras, c.bytes, c.last_time_s or c.first_time_s) for c in counts]
        time.sleep(args.seconds)
        end = time.monotonic()
        done = [(c.states, c.cameras, c.bytes, c.last_time_s) for c in counts]
        stop.set()
        for t in threads:
            t.join(timeout=10)
        if stalled is not None:
            stalled.kill()
        wall = end - start
        print(
            f"{args.robots} robots, {args.mode}, speed {args.speed:g}, "
            f"{args.clients} client(s){' + 1 stalled' if args.stalled else ''}, {wall:.1f} s"
        )
        for i, (a, b) in enumerate(zip(snap, done, strict=True)):
            states = (b[0] - a[0]) / wall
            frames = (b[1] - a[1]) / wall
            kib = (b[2] - a[2]) / wall / 1024
            sim = (b[3] - (a[3] or 0.0)) / wall
            role = "operator" if i == 0 else "observer"
            print(
                f"  client {i} ({role}): {states:5.1f} states/s  {frames:5.1f} camera frames/s  "
                f"{kib:7.1f} KiB/s  mission clock {sim:4.2f} s/s"
            )
            for e in counts[i].errors[:3]:
                print(f"    error: {e}")
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())

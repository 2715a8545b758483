"""A real console server on 127.0.0.1 (uvicorn in a thread, a free port) for the UI tests."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

from usarteam.ui.server import ConsoleHost, create_app


@contextlib.contextmanager
def running_server(host: ConsoleHost, *, app: object = None) -> Iterator[str]:
    """Serve ``host`` (or ``app`` built on it) with uvicorn on 127.0.0.1 and a free port;
    yield the base URL."""
    import uvicorn

    config = uvicorn.Config(
        create_app(host) if app is None else app,
        host="127.0.0.1",
        port=0,
        log_level="warning",
        ws="websockets-sansio",
        ws_max_size=64 * 1024,
        lifespan="on",
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the console server did not start")
        time.sleep(0.02)
    port = server.servers[0].sockets[0].getsockname()[1]
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)

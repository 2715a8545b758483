"""The operator console: a web server (FastAPI, one websocket) and a static front end.

:mod:`usarteam.ui.session` runs one mission for a person (wall-clock pacing, commands, the
state the views show); :mod:`usarteam.ui.protocol` validates the browser's messages;
:mod:`usarteam.ui.server` serves the console to any number of tabs. ``usarteam ui`` starts it;
``docs/console.md`` describes the views, the controls and the protocol.
"""

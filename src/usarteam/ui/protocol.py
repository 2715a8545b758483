"""The console's websocket protocol: the messages a browser may send, validated.

Every client message is one JSON object with a ``type`` and, optionally, an ``id`` (a number
the reply carries back). Each type is a pydantic model with ``extra="forbid"`` and strict
types: a message that is not JSON, too large, of an unknown type or with a missing, extra or
ill-typed field is refused with one line naming what is wrong, and changes nothing.

The command messages are the :class:`~usarteam.control.console.Console`'s commands with the
same names and arguments as the simulated operators use. ``docs/console.md`` lists them all,
with the server's messages.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 4096
"""Largest client message accepted (the biggest real one is well under 200 bytes)."""

RobotId = Annotated[int, Field(ge=0, le=100_000)]
Cell = tuple[Annotated[int, Field(ge=0, le=100_000)], Annotated[int, Field(ge=0, le=100_000)]]


class ProtocolError(ValueError):
    """A client message that cannot be read (the message says why).

    Attributes:
        msg_id: The message's ``id`` when it could be read (echoed in the error reply).
        kind: The message's ``type`` when it could be read.
    """

    def __init__(self, message: str, msg_id: int | None = None, kind: str | None = None):
        super().__init__(message)
        self.msg_id = msg_id
        self.kind = kind


class ClientMessage(BaseModel):
    """Fields every client message may carry."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    id: Annotated[int, Field(ge=0, le=2**53)] | None = None
    """Echoed in the reply (``ack`` or ``error``), to match replies to requests."""


class Hello(ClientMessage):
    """First message of a connection: who is there."""

    type: Literal["hello"]
    token: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{8,64}$")]
    """A random id the tab keeps across reloads (sessionStorage): a tab that reconnects with
    the operator's token gets the operator's seat back."""
    protocol: int = PROTOCOL_VERSION


class Claim(ClientMessage):
    """Take the operator's seat when nobody holds it (an observing tab)."""

    type: Literal["claim"]


class Select(ClientMessage):
    """Show this robot's camera (per tab; observers too)."""

    type: Literal["select"]
    robot: RobotId


class TakeControl(ClientMessage):
    type: Literal["take_control"]
    robot: RobotId


class Drive(ClientMessage):
    type: Literal["drive"]
    robot: RobotId
    action: Literal["forward", "backward", "rotate_left", "rotate_right"]


class Tag(ClientMessage):
    type: Literal["tag"]
    robot: RobotId
    cell: Cell | None = None
    """Default: the cell in front of the robot."""


class ResolveVictim(ClientMessage):
    type: Literal["resolve_victim"]
    robot: RobotId
    is_victim: bool
    cell: Cell | None = None
    """Default: the candidate of the request being served."""


class HandBack(ClientMessage):
    type: Literal["hand_back"]
    robot: RobotId


class EndMission(ClientMessage):
    type: Literal["end_mission"]


class Pause(ClientMessage):
    type: Literal["pause"]


class Resume(ClientMessage):
    """Start (the first time) or resume the mission."""

    type: Literal["resume"]


class SetSpeed(ClientMessage):
    type: Literal["set_speed"]
    speed: Annotated[float, Field(ge=0.1, le=50.0)]


class NewMission(ClientMessage):
    """After the end: run the same settings again with the next seed."""

    type: Literal["new_mission"]


class Ping(ClientMessage):
    type: Literal["ping"]


MESSAGES: dict[str, type[ClientMessage]] = {
    m.model_fields["type"].annotation.__args__[0]: m  # type: ignore[union-attr]
    for m in (
        Hello,
        Claim,
        Select,
        TakeControl,
        Drive,
        Tag,
        ResolveVictim,
        HandBack,
        EndMission,
        Pause,
        Resume,
        SetSpeed,
        NewMission,
        Ping,
    )
}
"""Every client message type by name. A server may add its own (a study's questionnaire)."""

CONSOLE_COMMANDS = ("take_control", "drive", "tag", "resolve_victim", "hand_back", "end_mission")
"""The messages that are :class:`~usarteam.control.console.Console` commands."""


def parse_message(
    text: str | bytes, registry: dict[str, type[ClientMessage]] = MESSAGES
) -> ClientMessage:
    """Read one client message.

    Raises:
        ProtocolError: Too large, not a JSON object, unknown ``type`` or invalid fields (one
            line naming what is wrong).
    """
    if isinstance(text, bytes):
        raise ProtocolError("binary messages are not part of the protocol: send JSON text")
    if len(text.encode("utf-8", errors="replace")) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message of {len(text)} characters: the limit is {MAX_MESSAGE_BYTES}")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ProtocolError(f"not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ProtocolError(f"expected a JSON object, got {type(data).__name__}")
    kind = data.get("type")
    raw_id = data.get("id")
    msg_id = raw_id if isinstance(raw_id, int) and not isinstance(raw_id, bool) else None
    if not isinstance(kind, str) or kind not in registry:
        raise ProtocolError(
            f"unknown message type {kind!r}; expected one of {', '.join(sorted(registry))}",
            msg_id,
        )
    try:
        return registry[kind].model_validate_json(text)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "message"
        value = err.get("input")
        shown = "" if isinstance(value, dict) else f" (got {json.dumps(value)[:60]})"
        raise ProtocolError(f"{kind}: field {where!r}: {err['msg']}{shown}", msg_id, kind) from None


def reply_error(message: str, msg_id: int | None = None, about: str | None = None) -> str:
    """An ``error`` reply as JSON text."""
    return json.dumps({"type": "error", "id": msg_id, "about": about, "message": message})


def reply_ack(msg_id: int | None, about: str, **extra: Any) -> str:
    """An ``ack`` reply as JSON text."""
    return json.dumps({"type": "ack", "id": msg_id, "about": about, **extra})

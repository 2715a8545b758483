"""One finished trial as a record: what the results store keeps and ``usarteam report`` reads.

Simulated sweeps (``usarteam experiment``) and human studies (``usarteam study`` export) write
the same records, so both give the same tables and figures.
"""

from __future__ import annotations

import json
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError


class RecordError(ValueError):
    """A results line that is not a valid :class:`TrialRecord` (the message says where)."""


class TrialRecord(BaseModel):
    """One trial of an experiment, with its metrics (``MissionMetrics.to_dict()``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    experiment: str = Field(min_length=1, max_length=64)
    """``"ratio"``, ``"baseline"``, ``"scale"``, ``"study"``, ..."""
    key: str = Field(min_length=1, max_length=200)
    """Unique within the experiment (for example ``"P07/semi/10"``): a rerun skips it."""
    fingerprint: str = Field(min_length=1, max_length=128)
    """Digest of the experiment's configuration: records of another configuration are never
    mixed in."""
    source: Literal["simulated", "human"] = "simulated"
    participant: str | None = None
    """Participant id (simulated or human); ``None`` for modes with nobody at the console."""
    mode: str
    robots: int = Field(ge=1)
    scene: str
    scene_seed: int | None = None
    seed: int = Field(ge=0)
    order: int = -1
    """Position of the trial in the participant's sequence (0-based); -1 when not applicable."""
    metrics: dict[str, Any]
    """``MissionMetrics.to_dict()`` of the trial."""
    operator: dict[str, Any] = Field(default_factory=dict)
    """The simulated participant's drawn parameters (empty for people and for no operator)."""

    def to_json_line(self) -> str:
        """The record as one JSON line (no newline inside)."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, allow_nan=False)

    @classmethod
    def from_json_line(cls, line: str, *, where: str = "") -> TrialRecord:
        """Parse one JSON line.

        Raises:
            RecordError: Not JSON, or not a valid record (one line naming the field).
        """
        prefix = f"{where}: " if where else ""
        try:
            data = json.loads(line)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise RecordError(f"{prefix}not a JSON line ({type(exc).__name__})") from None
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or "record"
            raise RecordError(f"{prefix}field {loc!r}: {err['msg']}") from None

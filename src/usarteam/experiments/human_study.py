"""Human studies: the plan of a participant's trials, the crash-safe log, the questionnaire.

``usarteam study`` runs people through the operator console. This module holds everything of
it that is not the browser: the participant's condition order (paper section 5.1), the SQLite
log every command and state summary goes to as it happens, the post-experiment Likert
questionnaire (statements in an editable YAML file), and the export to the
:class:`~usarteam.experiments.records.TrialRecord` lines that ``usarteam report`` reads, so
that human trials give the same tables and figures as simulated ones.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import sqlite3
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from usarteam.experiments.records import TrialRecord

STUDY_SCENES = {5: "study-5", 10: "study-10", 15: "study-15", 20: "study-20"}
"""The paper's study scene for each team size (288 / 544 / 944 / 1184 m2)."""
MODES = ("teleop", "semi")
MODE_NAMES = {"teleop": "teleoperation", "semi": "semi-autonomous"}


class StudyError(ValueError):
    """A bad study input (questionnaire file, participant id, answer): one line, says where."""


# ---------------------------------------------------------------------------- participants

PARTICIPANT_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")
"""A participant ID: 1-32 letters, digits, ``_ . -`` (starting with a letter or digit). It is
only ever stored in the study database and its exports, never used as a file name."""


def check_participant_id(value: object) -> str:
    """The participant ID, checked.

    Raises:
        StudyError: Not a string, empty, too long, or with characters outside ``A-Za-z0-9_.-``.
    """
    if not isinstance(value, str):
        raise StudyError(f"participant ID must be text, got {type(value).__name__}")
    if not PARTICIPANT_ID_RE.fullmatch(value):
        shown = value[:40].encode("unicode_escape").decode("ascii")
        raise StudyError(
            f"participant ID {shown!r}: use 1-32 letters, digits, '_', '.' or '-' "
            "(starting with a letter or digit)"
        )
    return value


# ---------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Condition:
    """One trial of a participant's session."""

    order: int
    """Position in the session (0 = the training run)."""
    mode: str
    """``"semi"`` or ``"teleop"``."""
    robots: int
    scene: str
    """Built-in scene name."""
    scene_seed: int | None
    """Layout seed of the scene (``None``: the built-in's default layout)."""
    seed: int
    """The mission's seed."""
    training: bool = False
    """The training run (not analysed)."""

    def to_dict(self) -> dict:
        return asdict(self)


def study_plan(
    participant_index: int,
    *,
    sizes: Sequence[int] = (5, 10, 15, 20),
    seed: int = 0,
    training_robots: int = 3,
    training_scene: str = "default",
) -> list[Condition]:
    """A participant's trials: a training run, then one block per mode (paper section 5.1).

    The mode order is counterbalanced across participants (even indices start in
    teleoperation, odd ones in semi-autonomous mode); within each block the team sizes come
    in an order drawn for this participant. Every participant sees the study scenes' default
    layouts, as in the paper, where all participants explored the same scenes.

    Args:
        participant_index: 0-based index of the participant in the study.
        sizes: Team sizes (each needs a study scene: 5, 10, 15 or 20).
        seed: The study's seed; with the index it fixes the orders and the mission seeds.
        training_robots: Team size of the training run.
        training_scene: Scene of the training run.

    Raises:
        StudyError: A negative index or seed, or a size without a study scene.
    """
    if isinstance(participant_index, bool) or participant_index < 0:
        raise StudyError(f"participant index must be >= 0, actual value: {participant_index!r}")
    if seed < 0:
        raise StudyError(f"study seed must be >= 0, actual value: {seed!r}")
    bad = [n for n in sizes if n not in STUDY_SCENES]
    if bad or not sizes:
        raise StudyError(
            f"team sizes must be among {sorted(STUDY_SCENES)}, actual value: {list(sizes)}"
        )
    rng = np.random.default_rng(np.random.SeedSequence([seed, participant_index]))
    modes = MODES if participant_index % 2 == 0 else MODES[::-1]
    seeds = rng.integers(0, 2**31 - 1, size=1 + len(modes) * len(sizes))
    plan = [Condition(0, "semi", training_robots, training_scene, None, int(seeds[0]), True)]
    for mode in modes:
        for n in rng.permutation(np.asarray(sizes)):
            k = len(plan)
            plan.append(Condition(k, mode, int(n), STUDY_SCENES[int(n)], None, int(seeds[k])))
    return plan


# ---------------------------------------------------------------------------- questionnaire


class LikertScale(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    min: int = 1
    max: int = 5
    labels: list[str] = Field(default_factory=list, max_length=11)


class QuestionnaireItem(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    id: str = Field(pattern=r"^[a-z][a-z0-9_]{0,63}$")
    text: str = Field(min_length=1, max_length=500)

    @field_validator("text")
    @classmethod
    def _printable(cls, v: str) -> str:
        if not v.isprintable():
            raise ValueError("statement has control characters")
        return v

    def statement(self, mode: str) -> str:
        """The statement for one control mode."""
        return self.text.replace("{mode}", MODE_NAMES.get(mode, mode))


class Questionnaire(BaseModel):
    """The post-experiment Likert questionnaire (paper section 5.4)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    scale: LikertScale = LikertScale()
    items: list[QuestionnaireItem] = Field(min_length=1, max_length=100)

    @field_validator("items")
    @classmethod
    def _unique(cls, v: list[QuestionnaireItem]) -> list[QuestionnaireItem]:
        seen: set[str] = set()
        for item in v:
            if item.id in seen:
                raise ValueError(f"duplicate item id {item.id!r}")
            seen.add(item.id)
        return v

    def check_answer(self, item_id: str, value: object) -> int:
        """The answer as an int on the scale.

        Raises:
            StudyError: Unknown item, or a value off the scale.
        """
        if item_id not in {i.id for i in self.items}:
            raise StudyError(f"unknown questionnaire item {item_id[:64]!r}")
        if isinstance(value, bool) or not isinstance(value, int):
            raise StudyError(
                f"answer to {item_id!r} must be an integer, got {type(value).__name__}"
            )
        if not self.scale.min <= value <= self.scale.max:
            raise StudyError(
                f"answer to {item_id!r} must be {self.scale.min}-{self.scale.max}, got {value}"
            )
        return value


MAX_QUESTIONNAIRE_BYTES = 64 * 1024


def load_questionnaire(path: str | Path | None = None) -> Questionnaire:
    """The questionnaire from a YAML file (default: the one shipped with the package).

    Raises:
        StudyError: Unreadable, too large, not YAML, or not a valid questionnaire.
    """
    if path is None:
        text = (
            resources.files("usarteam")
            .joinpath("data/study/questionnaire.yaml")
            .read_text(encoding="utf-8")
        )
        where = "the default questionnaire"
    else:
        p = Path(path)
        where = str(p)
        try:
            if not p.is_file():
                raise StudyError(f"{where}: no such questionnaire file")
            if p.stat().st_size > MAX_QUESTIONNAIRE_BYTES:
                raise StudyError(f"{where}: larger than {MAX_QUESTIONNAIRE_BYTES} bytes")
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise StudyError(f"{where}: cannot read ({type(exc).__name__})") from None
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise StudyError(f"{where}: not valid YAML{at}") from None
    try:
        return Questionnaire.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err["loc"]) or "file"
        raise StudyError(f"{where}: {loc}: {err['msg']}") from None


# ---------------------------------------------------------------------------- the log


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY, participant TEXT NOT NULL, condition TEXT NOT NULL,
    started_wall REAL NOT NULL, ended_wall REAL, ended_by TEXT, metrics TEXT
);
CREATE TABLE IF NOT EXISTS events (
    trial INTEGER NOT NULL, wall REAL NOT NULL, sim_s REAL NOT NULL,
    command TEXT NOT NULL, args TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS states (
    trial INTEGER NOT NULL, wall REAL NOT NULL, sim_s REAL NOT NULL, summary TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS participants (
    participant TEXT PRIMARY KEY, idx INTEGER NOT NULL UNIQUE, started_wall REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS answers (
    participant TEXT NOT NULL, mode TEXT NOT NULL, item TEXT NOT NULL, value INTEGER NOT NULL,
    wall REAL NOT NULL, PRIMARY KEY (participant, mode, item)
);
"""


class StudyLog:
    """The study's SQLite log: every command and a state summary, as they happen.

    Writes go into one transaction that a background thread commits every
    ``flush_interval_s`` (and :meth:`end_trial` and :meth:`close` commit at once), with the
    database in WAL mode: a crash of the server loses at most the last interval.

    Args:
        path: The SQLite file (created if missing; an existing study is continued).
        flush_interval_s: Longest time a write stays uncommitted.
    """

    def __init__(self, path: str | Path, *, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise StudyError(f"{self.path}: not a usable study database ({exc})") from None
        self._dirty = False
        self._closed = False
        self._interval = float(flush_interval_s)
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="study-log", daemon=True)
        self._flusher.start()

    # ------------------------------------------------------------------ writing

    def _write(self, sql: str, params: tuple) -> int:
        with self._lock:
            if self._closed:
                raise StudyError(f"{self.path}: the study log is closed")
            try:
                if not self._dirty:
                    self._db.execute("BEGIN")
                    self._dirty = True
                cur = self._db.execute(sql, params)
            except sqlite3.Error as exc:
                raise StudyError(f"{self.path}: cannot write the study log ({exc})") from None
            return int(cur.lastrowid or 0)

    def set_meta(self, key: str, value: object) -> None:
        """Store a study setting (plan seed, sizes, questionnaire...)."""
        self._write(
            "INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value, sort_keys=True))
        )

    def start_trial(self, participant: str, condition: Condition) -> int:
        """Record that a trial starts; returns its id."""
        return self._write(
            "INSERT INTO trials (participant, condition, started_wall) VALUES (?, ?, ?)",
            (participant, json.dumps(condition.to_dict(), sort_keys=True), time.time()),
        )

    def log_command(self, trial: int, sim_s: float, command: str, args: dict) -> None:
        """One operator command (as sent by the browser), with wall and simulated time."""
        self._write(
            "INSERT INTO events VALUES (?, ?, ?, ?, ?)",
            (trial, time.time(), float(sim_s), command, json.dumps(args, sort_keys=True)),
        )

    def log_state(self, trial: int, sim_s: float, summary: dict) -> None:
        """A state summary (coverage, victims, collisions, modes, requests...)."""
        self._write(
            "INSERT INTO states VALUES (?, ?, ?, ?)",
            (trial, time.time(), float(sim_s), json.dumps(summary, sort_keys=True)),
        )

    def end_trial(self, trial: int, metrics: dict, ended_by: str) -> None:
        """Record the trial's metrics (``MissionMetrics.to_dict()``) and commit."""
        self._write(
            "UPDATE trials SET ended_wall = ?, ended_by = ?, metrics = ? WHERE id = ?",
            (time.time(), ended_by, json.dumps(metrics, sort_keys=True), trial),
        )
        self.flush()

    def answer(self, participant: str, mode: str, item: str, value: int) -> None:
        """One questionnaire answer (a later answer to the same item replaces it)."""
        self._write(
            "INSERT OR REPLACE INTO answers VALUES (?, ?, ?, ?, ?)",
            (participant, mode, item, int(value), time.time()),
        )

    def flush(self) -> None:
        """Commit what is pending."""
        with self._lock:
            if self._dirty and not self._closed:
                self._db.execute("COMMIT")
                self._dirty = False

    def close(self) -> None:
        """Commit and close (idempotent)."""
        self._stop.set()
        self.flush()
        with self._lock:
            if not self._closed:
                self._closed = True
                self._db.close()

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._interval):
            try:
                self.flush()
            except sqlite3.Error:  # pragma: no cover - the disk went away; close() reports it
                return

    def participant_index(self, participant: str, requested: int | None = None) -> int:
        """The participant's index in the study (it fixes the condition order).

        A returning participant keeps the index stored at their first session; a new one gets
        ``requested`` or, without it, the smallest index no participant has yet. Committed at
        once.

        Raises:
            StudyError: ``requested`` differs from the returning participant's index, or another
                participant already has it.
        """
        with self._lock:
            row = self._db.execute(
                "SELECT idx FROM participants WHERE participant = ?", (participant,)
            ).fetchone()
            taken = {int(i) for (i,) in self._db.execute("SELECT idx FROM participants")}
        if row is not None:
            if requested is not None and requested != int(row[0]):
                raise StudyError(
                    f"participant {participant!r} has index {row[0]} in {self.path}, "
                    f"not {requested}: leave out --index to resume them"
                )
            return int(row[0])
        if requested is None:
            requested = next(i for i in range(len(taken) + 1) if i not in taken)
        elif requested in taken:
            raise StudyError(
                f"index {requested} already belongs to another participant in {self.path}"
            )
        self._write(
            "INSERT INTO participants VALUES (?, ?, ?)", (participant, requested, time.time())
        )
        self.flush()
        return requested

    # ------------------------------------------------------------------ reading

    def get_meta(self, key: str) -> object | None:
        """A stored study setting (``None`` when not set)."""
        with self._lock:
            row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def answered_modes(self, participant: str) -> set[str]:
        """Modes the participant has answered the questionnaire for."""
        with self._lock:
            rows = self._db.execute(
                "SELECT DISTINCT mode FROM answers WHERE participant = ?", (participant,)
            ).fetchall()
        return {str(m) for (m,) in rows}

    def completed_orders(self, participant: str) -> set[int]:
        """Orders of the participant's trials that ended (a resumed session skips them)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT condition FROM trials WHERE participant = ? AND metrics IS NOT NULL",
                (participant,),
            ).fetchall()
        return {int(json.loads(c)["order"]) for (c,) in rows}

    def __enter__(self) -> StudyLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------- export


def export_study(db_path: str | Path, out_dir: str | Path) -> tuple[Path, Path, int]:
    """Export a study database for ``usarteam report``.

    Writes ``OUT/results/study.jsonl`` (one :class:`TrialRecord` per finished, non-training
    trial, ``experiment="study"``, ``source="human"``) and ``OUT/questionnaire.csv``
    (participant, mode, item, value).

    Returns:
        The two paths and the number of trials exported.

    Raises:
        StudyError: Not a study database.
    """
    from usarteam.experiments.report import write_text_atomic

    db_path = Path(db_path)
    if not db_path.is_file():
        raise StudyError(f"{db_path}: no such study database")
    try:
        db = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
        try:
            meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
            trials = db.execute(
                "SELECT participant, condition, metrics FROM trials WHERE metrics IS NOT NULL "
                "ORDER BY id"
            ).fetchall()
            answers = db.execute(
                "SELECT participant, mode, item, value FROM answers "
                "ORDER BY participant, mode, item"
            ).fetchall()
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        raise StudyError(f"{db_path}: not a study database ({exc})") from None
    fingerprint = hashlib.sha256(json.dumps(meta, sort_keys=True).encode("utf-8")).hexdigest()[:16]
    lines = []
    latest: dict[str, str] = {}
    for participant, cond_json, metrics_json in trials:
        cond = json.loads(cond_json)
        if cond.get("training"):
            continue
        rec = TrialRecord(
            experiment="study",
            key=f"{participant}/{cond['mode']}/{cond['robots']}",
            fingerprint=fingerprint,
            source="human",
            participant=str(participant),
            mode=str(cond["mode"]),
            robots=int(cond["robots"]),
            scene=str(cond["scene"]),
            scene_seed=cond.get("scene_seed"),
            seed=int(cond["seed"]),
            order=int(cond["order"]),
            metrics=json.loads(metrics_json),
        )
        latest[rec.key] = rec.to_json_line()  # a redone trial replaces the earlier one
    lines = list(latest.values())
    out = Path(out_dir)
    rec_path = write_text_atomic(out / "results" / "study.jsonl", "".join(f"{x}\n" for x in lines))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["participant", "mode", "item", "value"])
    w.writerows(answers)
    q_path = write_text_atomic(out / "questionnaire.csv", buf.getvalue())
    return rec_path, q_path, len(lines)

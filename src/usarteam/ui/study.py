"""Study mode: the operator console running a human participant through a study.

:class:`StudyRunner` sits on a :class:`~usarteam.ui.server.ConsoleHost` and takes a participant
from a start page (their ID), through the training run and each condition of their plan
(:func:`~usarteam.experiments.human_study.study_plan`: counterbalanced mode blocks, randomised
team-size orders, paper section 5.1) with a between-trials screen announcing mode and team
size, to the post-experiment Likert questionnaire for each mode they used (section 5.4).

Everything goes to the :class:`~usarteam.experiments.human_study.StudyLog` (SQLite) as it
happens: each command the participant gives (the Console's listener, plus start, pause and
resume), a state summary about once a second (coverage, victims tagged, collisions, the robots'
modes, open help requests, the selected robot), each trial's metrics at its end
(:func:`~usarteam.experiments.trial.compute_metrics` of the mission outcome) and the answers
(checked against the questionnaire on the server). A participant who comes back with the same
ID continues at the first condition they have not finished; a trial that was cut off (the
server stopped) is run again from its start.

The browser side is ``static/study.js`` and ``study.css``, loaded by the console page; the
messages it sends are ``study_status``, ``study_begin``, ``study_next`` and ``study_answers``
(docs/console.md, "Study mode").
"""

from __future__ import annotations

import asyncio
import json
import threading
from dataclasses import dataclass
from importlib import resources
from typing import Annotated, Any, Literal

from fastapi import FastAPI
from pydantic import Field

from usarteam.experiments.human_study import (
    MODE_NAMES,
    Condition,
    Questionnaire,
    StudyError,
    StudyLog,
    check_participant_id,
    study_plan,
)
from usarteam.ui import protocol as proto
from usarteam.ui.server import Client, ConsoleHost, create_app
from usarteam.ui.session import MissionSession, MissionSpec, SessionError

PHASES = ("welcome", "between", "trial", "questionnaire", "done")
"""The study's screens in order (``between`` and ``trial`` repeat for every condition)."""


@dataclass(frozen=True)
class StudyConfig:
    """How the study runs (``usarteam study``'s options)."""

    sizes: tuple[int, ...] = (5, 10, 15, 20)
    """Team sizes of each mode block (each has a study scene)."""
    seed: int = 0
    """The study's seed: with the participant's index it fixes their orders and mission seeds."""
    max_time_s: float = 7200.0
    """Simulated-time limit of a trial (the paper sets none: the participant ends the mission
    when they judge the scene explored; this is only a safety net)."""
    training_time_s: float = 300.0
    """Simulated-time limit of the training run (short: the screen says so)."""
    training_robots: int = 3
    """Team size of the training run (semi-autonomous, the ``default`` scene)."""
    participant: str | None = None
    """The participant's ID given on the command line (the start page then only confirms it)."""
    index: int | None = None
    """The participant's index (mode order: even starts in teleoperation); ``None``: the next
    free index of the database (a returning participant keeps theirs)."""
    state_interval_s: float = 1.0
    """Seconds between two logged state summaries."""


# ---------------------------------------------------------------------------- messages


class StudyStatus(proto.ClientMessage):
    """Ask for the study's screen (a tab that (re)connects)."""

    type: Literal["study_status"]


class StudyBegin(proto.ClientMessage):
    """The start page: the participant's ID."""

    type: Literal["study_begin"]
    participant: Annotated[str, Field(max_length=64)]


class StudyNext(proto.ClientMessage):
    """The between-trials screen's *Begin*: start the next condition."""

    type: Literal["study_next"]


class StudyAnswers(proto.ClientMessage):
    """The questionnaire for one mode: every item's answer."""

    type: Literal["study_answers"]
    mode: Literal["semi", "teleop"]
    answers: Annotated[dict[Annotated[str, Field(max_length=64)], int], Field(max_length=100)]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | str | None):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    return str(value)


def state_summary(state: dict[str, Any], selected: int | None) -> dict[str, Any]:
    """The logged summary of one console state (``MissionSession.state()``)."""
    m = state["metrics"]
    return {
        "time_s": state["clock"]["time_s"],
        "paused": state["clock"]["paused"],
        "coverage_pct": m["coverage_pct"],
        "victims_tagged": m["victims_tagged"],
        "collisions": m["collisions"],
        "interaction_effort": m["interaction_effort"],
        "modes": "".join("M" if r["mode"] == "MAN" else "A" for r in state["robots"]),
        "active_robot": state["active_robot"],
        "selected_robot": selected,
        "open_requests": [
            {"id": a["id"], "robot": a["robot"], "reason": a["reason"]} for a in state["alerts"]
        ],
    }


# ---------------------------------------------------------------------------- the runner


class StudyRunner:
    """Runs the study's screens and missions on ``host`` and logs them (module docstring).

    Args:
        host: A console host with no mission yet (the runner starts them).
        log: The study database.
        questionnaire: The post-experiment questionnaire.
        config: Plan and timing settings.

    Raises:
        StudyError: The database holds a study with other plan settings, or a bad participant.
    """

    def __init__(
        self,
        host: ConsoleHost,
        log: StudyLog,
        questionnaire: Questionnaire,
        config: StudyConfig = StudyConfig(),
    ) -> None:
        self.host = host
        self.log = log
        self.questionnaire = questionnaire
        self.config = config
        if config.participant is not None:
            check_participant_id(config.participant)
        study_plan(0, sizes=config.sizes, seed=config.seed)  # checks sizes and seed
        settings = {
            "sizes": list(config.sizes),
            "seed": config.seed,
            "training_robots": config.training_robots,
        }
        old = log.get_meta("plan")
        if old is not None and old != settings:
            raise StudyError(
                f"{log.path} holds a study with plan settings {old}, not {settings}: "
                "pass the same --sizes and --seed, or use another --db"
            )
        log.set_meta("plan", settings)
        log.set_meta("questionnaire", questionnaire.model_dump(mode="json"))
        log.flush()
        self._lock = threading.RLock()
        self.phase = "welcome"
        self.version = 0
        """Counts the screen changes (a tab ignores a status older than the one it shows)."""
        self.participant: str | None = None
        self.index: int | None = None
        self.plan: list[Condition] = []
        self.completed: set[int] = set()
        self.current: Condition | None = None
        self.trial_id: int | None = None
        self.mission_id: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        host.add_end_listener(self._on_end)
        host.add_handler(StudyStatus, self._h_status)
        host.add_handler(StudyBegin, self._h_begin)
        host.add_handler(StudyNext, self._h_next)
        host.add_handler(StudyAnswers, self._h_answers)
        for model in (proto.Pause, proto.Resume, proto.SetSpeed, proto.NewMission):
            host.add_handler(model, self._h_clock)

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Start logging state summaries (a background thread)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(
                target=self._state_loop, name="study-state", daemon=True
            )
            self._thread.start()

    def close(self) -> None:
        """Stop the state logger and commit the log (an unfinished trial is redone later)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        self.log.flush()

    def __enter__(self) -> StudyRunner:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the flow

    def begin(self, participant: str) -> dict[str, Any]:
        """The start page's answer: set up (or resume) the participant's plan."""
        pid = check_participant_id(participant)
        with self._lock:
            if self.phase != "welcome":
                raise StudyError(f"the study has begun for participant {self.participant!r}")
            if self.config.participant is not None and pid != self.config.participant:
                raise StudyError(
                    f"participant ID {pid!r}: this server admits only participant "
                    f"{self.config.participant!r} (usarteam study --participant)"
                )
            index = self.log.participant_index(pid, self.config.index)
            self.plan = study_plan(
                index,
                sizes=self.config.sizes,
                seed=self.config.seed,
                training_robots=self.config.training_robots,
            )
            self.participant, self.index = pid, index
            self.completed = self.log.completed_orders(pid)
            self.log.set_meta(f"plan/{pid}", [c.to_dict() for c in self.plan])
            self.log.flush()
            self._advance()
            return self.status()

    def _advance(self) -> None:
        self.version += 1
        left = [c for c in self.plan if c.order not in self.completed]
        self.current = left[0] if left else None
        if self.current is not None:
            self.phase = "between"
        elif self.modes_left():
            self.phase = "questionnaire"
        else:
            self.phase = "done"

    def modes_left(self) -> list[str]:
        """Modes still to answer the questionnaire for, in the order the participant used them."""
        if self.participant is None:
            return []
        used = list(dict.fromkeys(c.mode for c in self.plan if not c.training))
        done = self.log.answered_modes(self.participant)
        return [m for m in used if m not in done]

    def _spec(self, cond: Condition) -> MissionSpec:
        trials = [c for c in self.plan if not c.training]
        if cond.training:
            label = "Training run"
        else:
            label = f"Trial {trials.index(cond) + 1} of {len(trials)}"
        return MissionSpec(
            scenario=cond.scene,
            robots=cond.robots,
            mode=cond.mode,  # type: ignore[arg-type]
            seed=cond.seed,
            scene_seed=cond.scene_seed,
            max_time_s=self.config.training_time_s if cond.training else self.config.max_time_s,
            label=label,
        )

    def next_trial(self) -> MissionSession:
        """Start the announced condition's mission (it runs at once)."""
        with self._lock:
            if self.phase != "between" or self.current is None:
                raise StudyError(f"no trial to start now (the study is at {self.phase!r})")
            cond = self.current
            session = self.host.start_mission(self._spec(cond))
            trial = self.log.start_trial(self.participant or "", cond)
            self.trial_id, self.mission_id = trial, session.mission_id
            session.console.add_listener(
                lambda t, cmd, args: self._log_command(trial, t, cmd, args)
            )
            self.phase = "trial"
            self.version += 1
            self.log.log_command(trial, 0.0, "start", {})
            session.resume()
        self._broadcast()
        return session

    def _log_command(self, trial: int, time_s: float, command: str, args: dict) -> None:
        # The command has been carried out: a failing log must not undo or hide it, but the
        # experimenter must see that the log failed.
        try:
            self.log.log_command(trial, time_s, command, _jsonable(args))
        except StudyError as exc:
            self.host.broadcast(proto.reply_error(str(exc), None, "study_log"))

    def _on_end(self, session: MissionSession) -> None:
        with self._lock:
            if session.mission_id != self.mission_id or self.trial_id is None:
                return
            _, metrics = session.result()
            with session.lock:
                state = session.state()
            self.log.log_state(self.trial_id, state["clock"]["time_s"], self._summary(state))
            self.log.end_trial(self.trial_id, metrics.to_dict(), metrics.ended_by)
            assert self.current is not None
            self.completed.add(self.current.order)
            self.trial_id = None
            self._advance()
        self._broadcast()

    def answer(self, mode: str, answers: dict[str, int]) -> dict[str, Any]:
        """The questionnaire for one mode (every item answered, on the scale)."""
        with self._lock:
            if self.phase != "questionnaire" or self.participant is None:
                raise StudyError(f"no questionnaire to answer now (the study is at {self.phase!r})")
            left = self.modes_left()
            if not left or mode != left[0]:
                raise StudyError(
                    f"mode {mode!r}: the questionnaire now asks about {left[0]!r}"
                    if left
                    else f"mode {mode!r}: already answered"
                )
            checked = {k: self.questionnaire.check_answer(k, v) for k, v in answers.items()}
            missing = [i.id for i in self.questionnaire.items if i.id not in checked]
            if missing:
                raise StudyError(f"answer every statement: {', '.join(missing)} not answered")
            for item in self.questionnaire.items:
                self.log.answer(self.participant, mode, item.id, checked[item.id])
            self.log.flush()
            self._advance()
            return self.status()

    # ------------------------------------------------------------------ what the page shows

    def status(self) -> dict[str, Any]:
        """The study's screen as a ``study`` message."""
        with self._lock:
            trials = [c for c in self.plan if not c.training]
            out: dict[str, Any] = {
                "type": "study",
                "phase": self.phase,
                "version": self.version,
                "participant": self.participant,
                "fixed_participant": self.config.participant,
                "completed": len([c for c in trials if c.order in self.completed]),
                "total": len(trials),
                "condition": None,
                "questionnaire": None,
                "mission": self.mission_id,
            }
            cond = self.current
            if cond is not None:
                limit = self.config.training_time_s if cond.training else self.config.max_time_s
                out["condition"] = {
                    "order": cond.order,
                    "number": 0 if cond.training else trials.index(cond) + 1,
                    "training": cond.training,
                    "mode": cond.mode,
                    "mode_name": MODE_NAMES[cond.mode],
                    "robots": cond.robots,
                    "scene": cond.scene,
                    "time_limit_s": limit,
                    "new_block": (
                        not cond.training
                        and trials.index(cond) > 0
                        and trials[trials.index(cond) - 1].mode != cond.mode
                    ),
                }
            if self.phase == "questionnaire":
                mode = self.modes_left()[0]
                q = self.questionnaire
                out["questionnaire"] = {
                    "mode": mode,
                    "mode_name": MODE_NAMES[mode],
                    "modes_left": self.modes_left(),
                    "modes_left_names": [MODE_NAMES[m] for m in self.modes_left()],
                    "scale": {
                        "min": q.scale.min,
                        "max": q.scale.max,
                        "labels": list(q.scale.labels),
                    },
                    "items": [{"id": i.id, "text": i.statement(mode)} for i in q.items],
                }
            return out

    def _broadcast(self) -> None:
        self.host.broadcast(json.dumps(self.status()))

    def _summary(self, state: dict[str, Any]) -> dict[str, Any]:
        op = self.host.operator
        return state_summary(state, None if op is None else op.selected)

    def _state_loop(self) -> None:
        while not self._stop.wait(self.config.state_interval_s):
            with self._lock:
                trial, mission = self.trial_id, self.mission_id
                bundle = self.host.latest
                if trial is None or bundle is None or bundle.mission != mission:
                    continue
                state = json.loads(bundle.state_json)
                if state.get("done"):
                    continue  # the end listener logs the last state
                try:
                    self.log.log_state(trial, state["clock"]["time_s"], self._summary(state))
                except StudyError as exc:
                    self.host.broadcast(proto.reply_error(str(exc), None, "study_log"))

    # ------------------------------------------------------------------ websocket handlers

    def _operator(self, client: Client, kind: str) -> None:
        if client.role != "operator":
            raise SessionError(f"{kind}: this tab observes; only the participant's tab can")

    async def _h_status(self, client: Client, msg: proto.ClientMessage) -> dict[str, Any]:
        return {"study": self.status()}

    async def _h_begin(self, client: Client, msg: proto.ClientMessage) -> dict[str, Any]:
        self._operator(client, "study_begin")
        status = await asyncio.to_thread(self.begin, msg.participant)  # type: ignore[attr-defined]
        self._broadcast()
        return {"study": status}

    async def _h_next(self, client: Client, msg: proto.ClientMessage) -> dict[str, Any]:
        self._operator(client, "study_next")
        await asyncio.to_thread(self.next_trial)
        return {"study": self.status()}

    async def _h_answers(self, client: Client, msg: proto.ClientMessage) -> dict[str, Any]:
        self._operator(client, "study_answers")
        status = await asyncio.to_thread(
            self.answer,
            msg.mode,  # type: ignore[attr-defined]
            dict(msg.answers),  # type: ignore[attr-defined]
        )
        self._broadcast()
        return {"study": status}

    async def _h_clock(self, client: Client, msg: proto.ClientMessage) -> dict[str, Any]:
        kind = msg.type  # type: ignore[attr-defined]
        self._operator(client, kind)
        if kind in ("set_speed", "new_mission"):
            raise SessionError(f"{kind}: in a study the missions and their speed are fixed")
        with self._lock:
            session, trial = self.host.session, self.trial_id
            if self.phase != "trial" or session is None or trial is None:
                raise SessionError(f"{kind}: no trial is running")
        await asyncio.to_thread(session.pause if kind == "pause" else session.resume)
        self.log.log_command(trial, session.mission.now_s, kind, {})
        return {}


STUDY_FILES = {
    "study.js": "text/javascript; charset=utf-8",
    "study.css": "text/css; charset=utf-8",
}


def create_study_app(runner: StudyRunner) -> FastAPI:
    """The console app with the study's screens (``static/study.js`` and ``study.css``)."""
    files = {
        name: (resources.files("usarteam.ui").joinpath("static", name).read_text("utf-8"), kind)
        for name, kind in STUDY_FILES.items()
    }
    return create_app(runner.host, extra_files=files)


__all__ = [
    "PHASES",
    "StudyConfig",
    "StudyRunner",
    "create_study_app",
    "state_summary",
]

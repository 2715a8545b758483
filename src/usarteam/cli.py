"""The ``usarteam`` command.

Every error a user can cause (an unknown scene, a bad scenario file, a bad flag value, an
output path that cannot be written, a bad model file) ends the command with one line on
stderr and exit status 2, never a traceback. Output paths are checked before any mission or
training starts (:func:`usarteam.files.check_output_path`) and every output is written
atomically (:mod:`usarteam.files`); Ctrl-C (exit 130) and SIGTERM (exit 143) print one line
and leave each output file either as it was or whole.

New subcommands follow the same pattern: parse flags with the checked types below
(:func:`positive_int`, :func:`seed_int`), check every output path first
(:func:`check_output`), raise :class:`UserError` for anything else the user got wrong, write
through :mod:`usarteam.files`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from usarteam import __version__
from usarteam.files import (
    JSON,
    PNG,
    OutputPathError,
    Terminated,
    check_output_dir,
    check_output_path,
    terminate_as_exception,
    write_json,
)

MAX_SEED = 2**63 - 1
"""Largest seed the command accepts (seeds are non-negative)."""
MAX_ROBOTS = 100
"""Largest team the command accepts (a scene must also have that many start poses)."""


class UserError(Exception):
    """A problem in what the user asked for; printed as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``usarteam run: error: argument --robots: ...``)."""

    def error(self, message: str) -> NoReturn:
        text = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def _int_text(text: str, what: str) -> int:
    try:
        return int(text.strip(), 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def positive_int(text: str) -> int:
    """argparse type: an integer in ``1..MAX_ROBOTS`` (team sizes and counts)."""
    value = _int_text(text, "a positive integer")
    if not 1 <= value <= MAX_ROBOTS:
        raise argparse.ArgumentTypeError(f"expected an integer in 1..{MAX_ROBOTS}, got {value}")
    return value


def seed_int(text: str) -> int:
    """argparse type: a seed in ``0..MAX_SEED``."""
    value = _int_text(text, "a non-negative integer seed")
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a seed in 0..2**63-1, got {value}")
    return value


def _positive_int(text: str) -> int:
    """argparse type: a positive integer (the scene then bounds team sizes)."""
    value = _int_text(text, "a positive integer")
    if not 1 <= value <= 10**6:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


_seed = seed_int  # the name the other subcommands use


def check_output(
    path: str | os.PathLike[str] | None, suffixes: Sequence[str] | None, flag: str
) -> Path | None:
    """``None`` for an option not given, else the checked path (see
    :func:`usarteam.files.check_output_path`); call it before the work starts.

    Raises:
        UserError: The path cannot be written or has an unsupported suffix.
    """
    if path is None:
        return None
    try:
        return check_output_path(path, suffixes=suffixes, flag=flag)
    except OutputPathError as exc:
        raise UserError(str(exc)) from None


def write_json_atomic(path: Path, data: dict) -> Path:
    """Write JSON atomically (:func:`usarteam.files.write_json`)."""
    return write_json(path, data)


def _load_scene(name_or_path: str, seed: int | None):
    from usarteam.scene import ScenarioError, resolve_scene

    try:
        return resolve_scene(name_or_path, seed=seed)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None


# ---------------------------------------------------------------------------- scene show


def _pose_facing_victim(scene) -> tuple[int, int, int]:
    """An accessible cell 2-3 cells from the first victim, facing it (a robot's view of a
    victim); the first start pose when the scene has no victim or no such cell."""
    import numpy as np

    from usarteam.scene.cells import HEADING_ANGLES_RAD

    start = scene.starts[0]
    if not scene.victims:
        return start.row, start.col, start.heading
    v = scene.victims[0]
    rr, cc = np.nonzero(scene.accessible)
    d = np.maximum(np.abs(rr - v.row), np.abs(cc - v.col))
    ok = np.flatnonzero((d >= 2) & (d <= 3))
    if ok.size == 0:
        return start.row, start.col, start.heading
    i = int(ok[0])
    angle = np.arctan2(-(v.row - rr[i]), v.col - cc[i])  # map frame: north (-row) is up
    diff = np.angle(np.exp(1j * (HEADING_ANGLES_RAD - angle)))
    return int(rr[i]), int(cc[i]), int(np.argmin(np.abs(diff)))


def cmd_scene_show(args: argparse.Namespace) -> int:
    from usarteam.experiments.plots import save_rgb_png
    from usarteam.scene import scene_preview_rgb
    from usarteam.world import World

    out = Path(args.out if args.out is not None else f"{Path(args.scene).stem}.png")
    check_output(args.out if args.out is not None else out, PNG, "--out")
    cam = out.with_name(out.stem + "-camera.png")
    check_output(cam, PNG, "--out (camera image)")
    scene = _load_scene(args.scene, args.seed)
    save_rgb_png(out, scene_preview_rgb(scene), title=f"{scene.name} (seed {scene.seed})")
    world = World(scene, 1, seed=0)
    row, col, heading = _pose_facing_victim(scene)
    frame = world.render_view(row, col, heading)
    save_rgb_png(cam, frame.rgb, title=f"camera at cell ({row}, {col}), heading {heading}")
    acc = int(scene.accessible.sum())
    print(
        f"{_printable(scene.name)}: {scene.shape[0]}x{scene.shape[1]} cells, "
        f"{scene.area_m2:.0f} m2, "
        f"{len(scene.subscenes)} sub-scenes, {len(scene.victims)} victims, "
        f"{len(scene.distractors)} distractors, {acc} accessible cells"
    )
    print(f"wrote {out} and {cam}")
    return 0


# ---------------------------------------------------------------------------- run / demo


def _write_mission_files(
    trial, out_json: Path | None, map_png: Path | None, timeline_png: Path | None
) -> list[Path]:
    import numpy as np

    from usarteam.experiments.plots import save_map_png, save_timeline_png

    written: list[Path] = []
    outcome, metrics = trial.outcome, trial.metrics
    if out_json is not None:
        written.append(write_json_atomic(out_json, metrics.to_dict()))
    if map_png is not None:
        world = outcome.world
        written.append(
            save_map_png(
                map_png,
                outcome.scene,
                outcome.team_map.merged,
                trails=[np.asarray(t) for t in outcome.trails],
                tags=[(t.row, t.col) for t in world.tags],
                robots=list(zip(world.rows.tolist(), world.cols.tolist(), strict=True)),
                title=metrics.summary(),
            )
        )
    if timeline_png is not None:
        written.append(
            save_timeline_png(
                timeline_png,
                outcome.world.n_robots,
                outcome.world.time_s,
                [(t, r, int(m)) for t, r, m in outcome.mode_changes],
                [(q.time_s, q.robot, q.reason.name.lower()) for q in outcome.log.requests],
                title=f"{metrics.scene}: {metrics.robots} robots, {metrics.mode}",
            )
        )
    return written


def _run(
    scenario: str,
    robots: int,
    mode: str,
    seed: int,
    scene_seed: int | None,
    model: str | None = None,
    hierarchy: str | None = None,
):
    from usarteam.experiments.trial import run_trial

    controller = operator = None
    if (model is not None or hierarchy is not None) and mode != "semi":
        flag = "--model" if model is not None else "--hierarchy"
        raise UserError(f"{flag}: only --mode semi uses a MAXQ model (got --mode {mode})")
    if model is not None or hierarchy is not None:
        from usarteam.control.hierarchy import CONFIGS
        from usarteam.control.model import model_config
        from usarteam.control.semi import SemiAutonomousController, SemiConfig
        from usarteam.operators.scripted import ScriptedOperator

        if model is not None:
            path = Path(model)
            if not path.is_file():
                raise UserError(f"--model {_printable(model)}: no such model file")
            # The configuration the file was trained with, then its tables (validated
            # before the scene and the mission).
            hconfig = model_config(path)
            if hierarchy is not None and hconfig.name != hierarchy:
                raise UserError(
                    f"--hierarchy {hierarchy}: {_printable(model)} was trained with the "
                    f"{hconfig.name!r} configuration"
                )
            tables: Path | str = path
        else:
            hconfig, tables = CONFIGS[str(hierarchy)], "shipped"
        controller = SemiAutonomousController(SemiConfig(hierarchy=hconfig), tables=tables)
        operator = ScriptedOperator()
    scene = _load_scene(scenario, scene_seed)
    if robots > len(scene.starts):
        raise UserError(
            f"--robots {robots}: scene {_printable(scene.name)!r} has only "
            f"{len(scene.starts)} start poses"
        )
    return run_trial(scene, robots, mode, seed, controller=controller, operator=operator)


def _printable(text: str) -> str:
    return text if text.isprintable() else repr(text)[1:-1]


def cmd_run(args: argparse.Namespace) -> int:
    out_json = check_output(args.json, JSON, "--json")
    map_png = check_output(args.map, PNG, "--map")
    timeline_png = check_output(args.timeline, PNG, "--timeline")
    trial = _run(
        args.scenario,
        args.robots,
        args.mode,
        args.seed,
        args.scene_seed,
        args.model,
        args.hierarchy,
    )
    print(trial.metrics.summary())
    for p in _write_mission_files(trial, out_json, map_png, timeline_png):
        print(f"wrote {p}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    try:
        out = check_output_dir(args.out, flag="--out")
    except OutputPathError as exc:
        raise UserError(str(exc)) from None
    names = ["metrics.json", "map.png"] + (["timeline.png"] if args.mode == "semi" else [])
    for name in names:
        check_output(out / name, None, "--out")
    trial = _run(args.scenario, args.robots, args.mode, args.seed, None)
    print(trial.metrics.summary())
    timeline = out / "timeline.png" if args.mode == "semi" else None
    for p in _write_mission_files(trial, out / "metrics.json", out / "map.png", timeline):
        print(f"wrote {p}")
    return 0


# ---------------------------------------------------------------------------- train


def _train(args: argparse.Namespace) -> int:
    from usarteam.control.training import TrainConfigError, train_main

    try:
        return train_main(args)  # flags were checked by their argparse types
    except (TrainConfigError, OutputPathError) as exc:
        raise UserError(str(exc)) from None


# ---------------------------------------------------------------------------- ui


def _speed(text: str) -> float:
    from usarteam.ui.session import check_speed

    try:
        return check_speed(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 < value < 65536:
        raise argparse.ArgumentTypeError(f"expected a port number 1-65535, got {value}")
    return value


def cmd_ui(args: argparse.Namespace) -> int:
    try:
        import fastapi  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"the console needs the ui extra ({exc.name} is missing): pip install 'usarteam[ui]'"
        ) from None
    from usarteam.scene import ScenarioError
    from usarteam.ui.server import ConsoleHost, serve
    from usarteam.ui.session import MissionSpec

    spec = MissionSpec(
        scenario=args.scenario,
        robots=args.robots,
        mode=args.mode,
        seed=args.seed,
        scene_seed=args.scene_seed,
    )
    try:
        host = ConsoleHost(spec, speed=args.speed)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    session = host.session
    shown = "localhost" if args.host in ("127.0.0.1", "::1") else args.host
    print(
        f"usarteam console: {session.scene.name}, {spec.robots} robots, {spec.mode}, "
        f"speed {args.speed:g}x"
    )
    print(f"open http://{shown}:{args.port}/ in Chromium (Ctrl+C stops the server)", flush=True)
    if args.host not in ("127.0.0.1", "::1", "localhost"):
        print(f"warning: listening on {args.host}: anyone who can reach it can drive the robots")
    try:
        serve(host, host_addr=args.host, port=args.port)
    except OSError as exc:
        raise UserError(f"cannot listen on {args.host}:{args.port}: {exc.strerror}") from None


# ---------------------------------------------------------------------------- study


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated team sizes (5,10,15,20), got {text!r}"
        ) from None
    if len(set(sizes)) != len(sizes):
        raise argparse.ArgumentTypeError(f"team sizes repeat: {text!r}")
    return sizes


def _time_s(text: str) -> float:
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def cmd_study(args: argparse.Namespace) -> int:
    from usarteam.experiments.human_study import StudyError, StudyLog, export_study

    if args.study_command == "export":
        try:
            rec, q, n = export_study(args.export_db, args.export_out)
        except StudyError as exc:
            raise UserError(str(exc)) from None
        print(f"wrote {n} trials to {rec} and the answers to {q}")
        print(f"next: usarteam report {args.export_out}")
        return 0
    try:
        import fastapi  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"the study needs the ui extra ({exc.name} is missing): pip install 'usarteam[ui]'"
        ) from None
    from usarteam.experiments.human_study import check_participant_id, load_questionnaire
    from usarteam.ui.server import ConsoleHost, serve
    from usarteam.ui.study import StudyConfig, StudyRunner, create_study_app

    try:
        if args.participant is not None:
            check_participant_id(args.participant)
        questionnaire = load_questionnaire(args.questionnaire)
        config = StudyConfig(
            sizes=args.sizes,
            seed=args.seed,
            max_time_s=args.max_time_s,
            training_time_s=args.training_time_s,
            participant=args.participant,
            index=args.index,
        )
        log = StudyLog(args.db)
    except StudyError as exc:
        raise UserError(str(exc)) from None
    try:
        host = ConsoleHost(None, speed=args.speed)
        try:
            runner = StudyRunner(host, log, questionnaire, config)
        except StudyError as exc:
            raise UserError(str(exc)) from None
        shown = "localhost" if args.host in ("127.0.0.1", "::1") else args.host
        who = args.participant or "asked on the start page"
        print(
            f"usarteam study: participant {who}, "
            f"sizes {','.join(map(str, args.sizes))}, log {args.db}"
        )
        print(f"open http://{shown}:{args.port}/ in Chromium (Ctrl+C stops the server)", flush=True)
        with runner:
            serve(host, host_addr=args.host, port=args.port, app=create_study_app(runner))
    except OSError as exc:
        raise UserError(f"cannot listen on {args.host}:{args.port}: {exc.strerror}") from None
    finally:
        log.close()
    return 0


# ---------------------------------------------------------------------------- experiment


def cmd_experiment(args: argparse.Namespace) -> int:
    from usarteam.experiments.command import ExperimentError, experiment_main

    try:
        return experiment_main(args)
    except ExperimentError as exc:
        raise UserError(str(exc)) from None


# ---------------------------------------------------------------------------- report


def _weights(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three comma-separated numbers (w1,w2,w3), got {text!r}"
        ) from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three weights (w1,w2,w3), got {len(parts)}")
    return parts  # type: ignore[return-value]


def cmd_report(args: argparse.Namespace) -> int:
    try:
        import pingouin  # noqa: F401
        import statsmodels  # noqa: F401
    except ImportError:
        raise UserError(
            "the report needs the statistics packages: pip install 'usarteam[stats]'"
        ) from None
    from usarteam.experiments.report import write_report
    from usarteam.experiments.stats import AnalysisError, TPConfig

    try:
        check_output_dir(args.out if args.out is not None else args.dir, flag="--out")
    except OutputPathError as exc:
        raise UserError(str(exc)) from None

    try:
        tp = TPConfig(weights=args.weights) if args.weights else TPConfig()
    except ValueError as exc:
        raise UserError(f"--weights: {exc}") from None
    try:
        files = write_report(args.dir, args.out, tp)
    except AnalysisError as exc:
        raise UserError(str(exc)) from None
    for f in files.findings:
        print(f"- {f.replace('**', '')}")
    print(f"wrote {files.markdown} and {files.html} ({len(files.figures)} figures)")
    return 0


# ---------------------------------------------------------------------------- compile


def cmd_compile(args: argparse.Namespace) -> int:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    from usarteam import jit
    from usarteam.precompile import JOBS, JobResult, precompile

    if not jit.enabled():
        print("numba is off (not installed, or USARTEAM_NUMBA=0): nothing to compile")
        return 0
    start = time.perf_counter()
    failed: list[JobResult] = []
    columns = (SpinnerColumn(), TextColumn("[bold]compiling"), BarColumn(), MofNCompleteColumn())
    live = sys.stdout.isatty()  # (a log gets the job lines alone)
    with Progress(
        *columns, TextColumn("jobs"), TimeElapsedColumn(), transient=True, disable=not live
    ) as bar:
        task = bar.add_task("compile", total=len(set(args.job or JOBS)))

        def done(result: JobResult) -> None:
            bar.advance(task)
            if result.error is None:
                bar.console.print(f"{result.name}: {result.cpu_s:.1f} s CPU", highlight=False)
            else:
                failed.append(result)
                print(f"{result.name}: failed: {_printable(result.error)}", file=sys.stderr)

        precompile(args.job, workers=args.workers, on_done=done)
    if failed:
        return 1
    print(f"kernels compiled and cached in {time.perf_counter() - start:.1f} s")
    return 0


# ---------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    from usarteam.experiments.trial import MODES

    parser = _Parser(
        prog="usarteam",
        description="Semi-autonomous USAR robot teams: scenes, missions, training, experiments.",
    )
    parser.add_argument("--version", action="version", version=f"usarteam {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    scene = sub.add_parser("scene", help="inspect scenes")
    scene_sub = scene.add_subparsers(dest="scene_command", required=True, metavar="ACTION")
    show = scene_sub.add_parser("show", help="write a PNG of a scene and of a robot's camera")
    show.add_argument("scene", help="built-in scene name or scenario YAML file")
    show.add_argument("--seed", type=seed_int, default=None, help="layout seed (built-ins)")
    show.add_argument("--out", default=None, help="PNG to write (default: NAME.png)")
    show.set_defaults(func=cmd_scene_show)

    run = sub.add_parser("run", help="run one mission and write its metrics")
    run.add_argument("--scenario", default="default", help="built-in name or YAML file")
    run.add_argument("--robots", type=positive_int, default=5, help="team size")
    run.add_argument("--mode", choices=MODES, default="semi", help="controller")
    run.add_argument("--seed", type=seed_int, default=0, help="mission seed")
    run.add_argument("--scene-seed", type=seed_int, default=None, help="layout seed (built-ins)")
    run.add_argument("--json", default=None, help="metrics JSON to write")
    run.add_argument("--map", default=None, help="map PNG to write")
    run.add_argument("--timeline", default=None, help="timeline PNG to write")
    run.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="MAXQ model file for --mode semi (default: the shipped model; see usarteam train); "
        "the controller takes the hierarchy configuration the file was trained with",
    )
    run.add_argument(
        "--hierarchy",
        choices=("shielded", "paper"),
        default=None,
        help="hierarchy configuration of --mode semi (default shielded; docs/control.md): "
        "with its shipped model, or checked against --model's",
    )
    run.set_defaults(func=cmd_run)

    from usarteam.control.training import add_train_arguments

    train = sub.add_parser("train", help="train the MAXQ team controller on generated scenes")
    add_train_arguments(train)
    train.set_defaults(func=_train)

    demo = sub.add_parser(
        "demo",
        help="the demo mission (10 robots, MAXQ semi-autonomous, scripted operator): map PNG, "
        "timeline PNG, metrics JSON",
    )
    demo.add_argument("--out", default="out/demo", help="output folder")
    demo.add_argument("--scenario", default="default", help="built-in name or YAML file")
    demo.add_argument("--robots", type=positive_int, default=10, help="team size")
    demo.add_argument(
        "--mode", choices=MODES, default="semi", help="controller (default: MAXQ, shipped model)"
    )
    demo.add_argument("--seed", type=seed_int, default=0, help="mission seed")
    demo.set_defaults(func=cmd_demo)

    from usarteam.precompile import JOBS

    compile_ = sub.add_parser(
        "compile",
        help="compile the numba kernels ahead of first use (jobs side by side; later runs "
        "load them from the cache)",
    )
    compile_.add_argument(
        "--workers",
        type=positive_int,
        default=max(1, min(len(JOBS), os.cpu_count() or 1)),
        help="processes at once (default: one per job, at most one per CPU)",
    )
    compile_.add_argument(
        "--job", action="append", choices=list(JOBS), help="run only this job (repeatable)"
    )
    compile_.set_defaults(func=cmd_compile)

    ui = sub.add_parser("ui", help="serve the operator console (browser) for one mission")
    ui.add_argument(
        "--scenario",
        default="auto",
        help="built-in name or YAML file (default: the study scene for the team size)",
    )
    ui.add_argument("--robots", type=_positive_int, default=5, help="team size")
    ui.add_argument(
        "--mode", choices=("semi", "teleop"), default="semi", help="semi-autonomous or teleop"
    )
    ui.add_argument("--speed", type=_speed, default=1.0, help="simulated seconds per second")
    ui.add_argument("--seed", type=_seed, default=0, help="mission seed")
    ui.add_argument("--scene-seed", type=_seed, default=None, help="layout seed (built-ins)")
    ui.add_argument("--host", default="127.0.0.1", help="address to listen on (default: local)")
    ui.add_argument("--port", type=_port, default=8000, help="port to listen on")
    ui.set_defaults(func=cmd_ui)

    from usarteam.experiments.command import add_experiment_arguments

    experiment = sub.add_parser(
        "experiment", help="run the paper's experiments with simulated operators (resumable)"
    )
    add_experiment_arguments(experiment)
    experiment.set_defaults(func=cmd_experiment)

    study = sub.add_parser(
        "study",
        help="run a human participant through the study in the console (section 5.1); "
        "`study export` writes what `usarteam report` reads",
    )
    study.add_argument("--participant", default=None, help="participant ID (default: asked)")
    study.add_argument(
        "--index",
        type=_seed,
        default=None,
        help="participant index (even: teleop first; default: next free one in --db)",
    )
    study.add_argument("--db", default="study.sqlite", help="the study's SQLite log")
    study.add_argument(
        "--sizes", type=_sizes, default=(5, 10, 15, 20), help="team sizes per mode block"
    )
    study.add_argument("--seed", type=_seed, default=0, help="the study's seed (plans, missions)")
    study.add_argument("--speed", type=_speed, default=1.0, help="simulated seconds per second")
    study.add_argument(
        "--questionnaire", default=None, help="questionnaire YAML (default: the shipped one)"
    )
    study.add_argument(
        "--max-time-s",
        type=_time_s,
        default=7200.0,
        help="simulated-time limit of a trial (the paper has none; a safety net)",
    )
    study.add_argument(
        "--training-time-s",
        type=_time_s,
        default=300.0,
        help="simulated-time limit of the training run",
    )
    study.add_argument("--host", default="127.0.0.1", help="address to listen on (default: local)")
    study.add_argument("--port", type=_port, default=8000, help="port to listen on")
    study.set_defaults(func=cmd_study, study_command=None)
    study_sub = study.add_subparsers(dest="study_command", metavar="ACTION")
    export = study_sub.add_parser("export", help="write OUT/results/study.jsonl, questionnaire.csv")
    export.add_argument("--db", dest="export_db", required=True, help="the study's SQLite log")
    export.add_argument("--out", dest="export_out", required=True, help="output folder")

    report = sub.add_parser(
        "report",
        help="tables, figures, ANOVAs and power analysis of a results folder, beside the paper",
    )
    report.add_argument("dir", help="results folder (*.jsonl trial records, or results/*.jsonl)")
    report.add_argument("--out", default=None, help="where report.md/.html go (default: DIR)")
    report.add_argument(
        "--weights",
        type=_weights,
        default=None,
        help="TP weights w1,w2,w3 for scene explored, collisions, victims (sum 1; default equal)",
    )
    report.set_defaults(func=cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit status (argparse exits 2 on a bad flag)."""
    from usarteam.envs.state_io import StateFileError
    from usarteam.maxq.errors import CheckpointError
    from usarteam.scene import ScenarioError

    try:
        with terminate_as_exception():
            parser = build_parser()
            args = parser.parse_args(argv)
            return int(args.func(args) or 0)
    except (UserError, CheckpointError, ScenarioError, StateFileError, OutputPathError) as exc:
        print(f"usarteam: error: {_printable(' '.join(str(exc).split()))}", file=sys.stderr)
        return 2
    except Terminated:
        print("usarteam: terminated (SIGTERM); no output was left half-written", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("usarteam: interrupted; no output was left half-written", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `usarteam run ... | head -1`: the reader left, not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the flush at exit
        return 0


if __name__ == "__main__":
    sys.exit(main())

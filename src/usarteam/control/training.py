"""Training the team controller (paper section 3, Fig. 2): trials on generated scenes.

A *trial* is one mission of the team on a freshly generated scene (a new layout per trial,
drawn from the seed); an *episode* is one primitive action of one robot, as in the paper.
During training the robots explore (epsilon-greedy, decaying over the trials), learn online
with MAXQ-Q into shared tables, and a victim candidate's verdict comes from the scene's ground
truth after a short delay (the trainer plays the operator's role).

Outputs: a model file (:mod:`usarteam.control.model`), a CSV of the reward per trial and per
window of primitives, a PNG like the paper's Fig. 2 (cumulative reward over the episodes of
each trial, and the windowed mean reward with the detected convergence point), and the number
of primitive actions to converge (printed).

Convergence: the stream of per-primitive rewards of all trials is cut into windows of
``window_primitives``; the windowed mean, smoothed over ``smoothing`` windows, has
*converged* at the first window after which it never leaves the band
``plateau +- tolerance x (max - min)``, where the plateau is the mean of the last quarter of
the windows.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.control.hierarchy import CONFIGS, HierarchyConfig, build_hierarchy
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.model import save_model
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.files import CSV, JSON, PNG, atomic_write, check_output_path, save_figure
from usarteam.maxq import MaxQTables
from usarteam.scene import generate_scene
from usarteam.scene.truth import TAG_RADIUS_CELLS, coverage_pct
from usarteam.scene.types import Scene

__all__ = [
    "TrainConfig",
    "TrainConfigError",
    "TrainResult",
    "TrialRecord",
    "add_train_arguments",
    "detect_convergence",
    "train",
    "train_main",
]


_NOT_IN_METADATA = frozenset({"hierarchy", "out", "csv_path", "png_path"})
"""TrainConfig fields the model file does not record (the hierarchy configuration is recorded
on its own, by ``save_model``; the output paths do not change the tables)."""


@dataclass(frozen=True)
class TrainConfig:
    """What to train on and how."""

    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    """Hierarchy shape and shields to train (``--config shielded`` or ``paper``)."""
    robots: int = 10
    """Team size (and the size ``area_m2`` and ``subscenes`` are for)."""
    team_sizes: tuple[int, ...] = ()
    """Train on several team sizes: trial ``k`` runs ``team_sizes[k % len]`` robots on a scene
    scaled to them (``area_m2`` and ``subscenes`` times ``n / robots``). Empty: ``robots``."""
    trials: int = 20
    """Missions, each on a new generated scene."""
    seed: int = 0
    """Seed of everything (scene layouts, sensor noise, exploration)."""
    area_m2: float = 544.0
    """Scene area (the paper's 10-robot scene: 544 m2)."""
    subscenes: int = 10
    """Sub-scenes per scene."""
    epsilon_start: float = 0.2
    """Exploration probability in the first trial."""
    epsilon_end: float = 0.02
    """Exploration probability from trial ``epsilon_trials`` on (linear before)."""
    epsilon_trials: int | None = None
    """Trials over which the exploration probability falls; ``None``: half the trials."""
    learning_rate: float = 0.2
    """alpha of MAXQ-Q."""
    shared_tables: bool = True
    """One table set for the team (else each robot learns its own copy; the saved model is
    then robot 0's tables)."""
    help_timeout_s: float = 3.0
    """Delay after which an unserved request times out (the trainer's verdict then)."""
    look_sides: bool = False
    """The camera's ``look_sides`` rule during training (``SemiConfig.look_sides``, on in
    missions). Off by default: the shipped models were trained with per-frame camera coverage,
    and ``make model`` reproduces them only so. The rule decides when the camera renders, not a
    learned choice."""
    max_time_s: float = 1500.0
    """Simulated time limit per trial."""
    window_primitives: int = 2000
    """Primitives per window of the reward curve."""
    tolerance: float = 0.15
    """Convergence band, as a fraction of the windowed curve's range."""
    smoothing: int = 5
    """Windows averaged before the convergence test."""
    out: Path = Path("maxq_team.maxq.json")
    """Model file to write."""
    csv_path: Path | None = None
    """Reward CSV (default: next to ``out`` with ``.csv``)."""
    png_path: Path | None = None
    """Fig. 2-like plot (default: next to ``out`` with ``.png``)."""


@dataclass(frozen=True)
class TrialRecord:
    """One training trial."""

    trial: int
    scene_seed: int
    primitives: int
    reward: float
    coverage_pct: float
    time_s: float
    epsilon: float
    help_requests: int
    robots: int


@dataclass
class TrainResult:
    """What :func:`train` produced."""

    config: TrainConfig
    trials: list[TrialRecord]
    window_rewards: list[float]
    """Mean reward per primitive in each window."""
    converged_primitives: int | None
    """Primitive actions (episodes) to converge; ``None`` if the curve never settled."""
    total_primitives: int
    wall_s: float
    model_path: Path
    csv_path: Path
    png_path: Path
    table_entries: int
    rewards: list[np.ndarray] = field(default_factory=list)
    """Per trial, the reward of every primitive in order."""


def _oracle(scene: Scene) -> Any:
    """``cell -> victim within the tag radius`` from the scene's ground truth."""
    victims = np.array([(v.row, v.col) for v in scene.victims], dtype=np.int64).reshape(-1, 2)

    def is_victim(cell: tuple[int, int]) -> bool:
        if victims.size == 0:
            return False
        d = np.max(np.abs(victims - np.asarray(cell, dtype=np.int64)), axis=1)
        return bool((d <= TAG_RADIUS_CELLS).any())

    return is_victim


def detect_convergence(
    window_means: list[float] | np.ndarray,
    window_primitives: int,
    tolerance: float = 0.15,
    smoothing: int = 5,
) -> int | None:
    """Primitives until the windowed reward curve settles (see the module docstring).

    Returns:
        Primitives up to the end of the first settled window, or ``None`` with fewer than 4
        windows or if the curve never settles.
    """
    m = np.asarray(window_means, dtype=np.float64)
    k = max(1, int(smoothing))
    if m.size < k + 3:
        return None
    smooth = np.convolve(m, np.ones(k) / k, mode="valid")
    tail = smooth[-max(1, smooth.size // 4) :]
    plateau = float(tail.mean())
    band = tolerance * float(smooth.max() - smooth.min())
    outside = np.abs(smooth - plateau) > band
    if outside[-1]:
        return None
    last_out = int(np.flatnonzero(outside)[-1]) if outside.any() else -1
    first_settled = last_out + 1
    # smooth[j] averages windows j..j+k-1: settled from the end of window j + k - 1.
    return int((first_settled + k) * window_primitives)


def _plot(result: TrainResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axes[0]
    for k, r in enumerate(result.rewards):
        ax.plot(np.arange(1, r.size + 1), np.cumsum(r), lw=0.8, label=f"trial {k + 1}")
    ax.set_xlabel("episode (one primitive action of one robot)")
    ax.set_ylabel("cumulative reward")
    sizes = result.config.team_sizes or (result.config.robots,)
    team = "/".join(str(n) for n in sizes)
    ax.set_title(f"Cumulative reward per episode, {team} robots")
    if len(result.rewards) <= 10:
        ax.legend(fontsize=7)
    ax = axes[1]
    w = result.config.window_primitives
    x = (np.arange(len(result.window_rewards)) + 1) * w
    ax.plot(x, result.window_rewards, marker=".", lw=1)
    if result.converged_primitives is not None:
        ax.axvline(result.converged_primitives, color="r", ls="--", lw=1)
        ax.text(
            result.converged_primitives,
            ax.get_ylim()[0],
            f" converged: {result.converged_primitives:,}",
            color="r",
            va="bottom",
            fontsize=8,
        )
    ax.set_xlabel("primitive actions (all trials)")
    ax.set_ylabel(f"mean reward per primitive ({w} per window)")
    ax.set_title("Learning curve")
    fig.tight_layout()
    try:
        save_figure(fig, result.png_path, dpi=110)
    finally:
        plt.close(fig)


def _write_csv(result: TrainResult) -> None:
    with atomic_write(result.csv_path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(
            [
                "kind",
                "index",
                "first_primitive",
                "last_primitive",
                "reward_sum",
                "reward_per_primitive",
                "coverage_pct",
                "time_s",
                "epsilon",
                "help_requests",
                "robots",
            ]
        )
        first = 0
        for t in result.trials:
            last = first + t.primitives
            wr.writerow(
                [
                    "trial",
                    t.trial,
                    first,
                    last,
                    f"{t.reward:.3f}",
                    f"{t.reward / max(1, t.primitives):.4f}",
                    f"{t.coverage_pct:.2f}",
                    f"{t.time_s:.2f}",
                    f"{t.epsilon:.4f}",
                    t.help_requests,
                    t.robots,
                ]
            )
            first = last
        w = result.config.window_primitives
        for k, m in enumerate(result.window_rewards):
            wr.writerow(
                ["window", k, k * w, (k + 1) * w, f"{m * w:.3f}", f"{m:.4f}", "", "", "", "", ""]
            )


def train(config: TrainConfig, *, progress: bool = True) -> TrainResult:
    """Train the team controller (see the module docstring).

    Args:
        config: What to train on and how.
        progress: Show a rich progress bar and print the convergence line.

    Returns:
        The :class:`TrainResult`; the model, CSV and PNG are written.
    """
    if any(n < 1 for n in config.team_sizes):
        raise ValueError(f"team sizes must be >= 1, got {config.team_sizes}")
    if config.trials < 1 or config.robots < 1:
        raise ValueError(
            f"trials and robots must be >= 1, got trials={config.trials} robots={config.robots}"
        )
    sizes = config.team_sizes or (config.robots,)
    t0 = time.perf_counter()
    hierarchy = build_hierarchy(config.hierarchy)
    tables = MaxQTables(hierarchy)
    root = np.random.default_rng(config.seed)
    records: list[TrialRecord] = []
    rewards: list[np.ndarray] = []
    bar: Any = None
    task = None
    if progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        bar = Progress(
            TextColumn("[bold]train[/] {task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} trials"),
            TimeElapsedColumn(),
        )
        bar.start()
        task = bar.add_task("", total=config.trials)
    try:
        for k in range(config.trials):
            scene_seed = int(root.integers(2**31 - 1))
            mission_seed = int(root.integers(2**31 - 1))
            n_eps = (
                config.epsilon_trials if config.epsilon_trials is not None else config.trials // 2
            )
            frac = min(1.0, k / max(1, n_eps))
            eps = config.epsilon_start + (config.epsilon_end - config.epsilon_start) * frac
            n_robots = sizes[k % len(sizes)]
            scale = n_robots / config.robots
            scene = generate_scene(
                config.area_m2 * scale,
                max(1, round(config.subscenes * scale)),
                seed=scene_seed,
                name=f"train-{k}",
            )
            ctrl = SemiAutonomousController(
                SemiConfig(
                    hierarchy=config.hierarchy,
                    epsilon=eps,
                    learning_rate=config.learning_rate,
                    sample_average=False,
                    learn_online=True,
                    shared_tables=config.shared_tables,
                    help_timeout_s=config.help_timeout_s,
                    look_sides=config.look_sides,
                ),
                tables=tables,
                oracle=_oracle(scene),
                hierarchy=hierarchy,
            )
            out = run_mission(
                scene,
                n_robots,
                ctrl,
                seed=mission_seed,
                config=MissionConfig(max_time_s=config.max_time_s, record_trails=False),
            )
            if not config.shared_tables:
                tables = ctrl.agents[0].tables
            r = np.array([x for _, x in ctrl.reward_log], dtype=np.float64)
            rewards.append(r)
            records.append(
                TrialRecord(
                    trial=k,
                    scene_seed=scene_seed,
                    primitives=int(r.size),
                    reward=float(r.sum()),
                    coverage_pct=coverage_pct(scene, out.team_map.merged),
                    time_s=float(out.time_s),
                    epsilon=float(eps),
                    help_requests=int(sum(ctrl.help_counts.values())),
                    robots=n_robots,
                )
            )
            if bar is not None:
                rec = records[-1]
                bar.update(
                    task,
                    advance=1,
                    description=(
                        f"trial {k + 1}: {rec.primitives} primitives, reward/prim "
                        f"{rec.reward / max(1, rec.primitives):.2f}, coverage "
                        f"{rec.coverage_pct:.1f}%"
                    ),
                )
    finally:
        if bar is not None:
            bar.stop()
    stream = np.concatenate(rewards) if rewards else np.zeros(0)
    w = config.window_primitives
    n_win = stream.size // w
    window_means = [float(stream[i * w : (i + 1) * w].mean()) for i in range(n_win)]
    converged = detect_convergence(window_means, w, config.tolerance, config.smoothing)
    out_path = Path(config.out)
    csv_path = (
        Path(config.csv_path) if config.csv_path else out_path.with_suffix("").with_suffix(".csv")
    )
    png_path = (
        Path(config.png_path) if config.png_path else out_path.with_suffix("").with_suffix(".png")
    )
    wall = time.perf_counter() - t0
    # Only what determines the tables: no wall time and no output paths, so that the same
    # command writes the same bytes wherever it writes them (`make model` is checked by cmp).
    metadata = {
        "trained_by": "usarteam train",
        "config": {k: v for k, v in asdict(config).items() if k not in _NOT_IN_METADATA},
        "total_primitives": int(stream.size),
        "converged_primitives": converged,
        "trials": [asdict(t) for t in records],
    }
    save_model(out_path, tables, config.hierarchy, metadata)
    result = TrainResult(
        config=config,
        trials=records,
        window_rewards=window_means,
        converged_primitives=converged,
        total_primitives=int(stream.size),
        wall_s=wall,
        model_path=out_path,
        csv_path=csv_path,
        png_path=png_path,
        table_entries=tables.size(),
        rewards=rewards,
    )
    _write_csv(result)
    _plot(result)
    if progress:
        conv = f"{converged:,}" if converged is not None else "not reached"
        print(
            f"trained {config.trials} trials x {'/'.join(str(n) for n in sizes)} robots: "
            f"{stream.size:,} primitive "
            f"actions in {wall:.1f} s; converged after {conv} primitive actions "
            f"(paper: ~407,697); {result.table_entries} table entries, configuration "
            f"{config.hierarchy.name!r} -> {out_path}"
        )
    return result


MAX_ROBOTS = 100
"""Largest team ``usarteam train`` accepts (``--robots``, ``--team-sizes``)."""
MAX_TRIALS = 100_000
"""Most trials ``usarteam train`` accepts."""
MAX_AREA_M2 = 20_000.0
"""Largest scene area ``usarteam train`` accepts (as scenario files' generator)."""
MAX_SUBSCENES = 200
"""Most sub-scenes per scene ``usarteam train`` accepts."""
MAX_SEED = 2**63 - 1
"""Largest seed (seeds are non-negative)."""


class TrainConfigError(ValueError):
    """``usarteam train`` options that cannot work (one line naming the option and value)."""


def _int_in(lo: int, hi: int, what: str) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text.strip(), 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected {what} ({lo}..{hi}), got {value}")
        return value

    return parse


def _area(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an area in m2, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= MAX_AREA_M2):
        raise argparse.ArgumentTypeError(
            f"expected a finite area in m2 in (0, {MAX_AREA_M2:g}], got {text!r}"
        )
    return value


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``usarteam train`` options (each value checked as it is parsed)."""
    d = TrainConfig()
    parser.add_argument(
        "--config",
        choices=sorted(CONFIGS),
        default=d.hierarchy.name,
        help="hierarchy configuration: shielded (every shield on) or paper (no shield)",
    )
    robots = _int_in(1, MAX_ROBOTS, "a team size")
    parser.add_argument("--robots", type=robots, default=d.robots, help="team size")
    parser.add_argument(
        "--team-sizes",
        type=robots,
        nargs="+",
        default=[],
        metavar="N",
        help="train on these team sizes in turn (scenes scaled from --area/--subscenes)",
    )
    parser.add_argument(
        "--trials",
        type=_int_in(1, MAX_TRIALS, "a number of trials"),
        default=d.trials,
        help="missions (new scene each)",
    )
    parser.add_argument(
        "--seed",
        type=_int_in(0, MAX_SEED, "a non-negative seed"),
        default=d.seed,
        help="seed of everything",
    )
    parser.add_argument("--out", type=Path, default=d.out, help="model file to write (*.json)")
    parser.add_argument("--area", type=_area, default=d.area_m2, help="scene area in m2")
    parser.add_argument(
        "--subscenes",
        type=_int_in(1, MAX_SUBSCENES, "a number of sub-scenes"),
        default=d.subscenes,
        help="sub-scenes per scene",
    )
    parser.add_argument("--csv", type=Path, default=None, help="reward CSV (default: OUT.csv)")
    parser.add_argument("--png", type=Path, default=None, help="Fig. 2 plot (default: OUT.png)")
    parser.add_argument(
        "--per-robot-tables", action="store_true", help="each robot learns its own tables"
    )
    parser.add_argument(
        "--look-sides",
        action="store_true",
        help="train with the camera's look_sides rule (missions use it; the shipped models "
        "were trained without it)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def check_train_config(config: TrainConfig) -> None:
    """Everything about ``config`` that can be checked before the first trial.

    Output paths (model ``*.json``, CSV, PNG) must be writable, and a scene of every team
    size's scaled area and sub-scene count must be laid out with a start pose per robot
    (one scene is generated per team size, from ``config.seed``).

    Raises:
        TrainConfigError: One line naming the option and the value.
        usarteam.files.OutputPathError: An output path that cannot be written.
    """
    out = check_output_path(config.out, suffixes=JSON, flag="--out")
    check_output_path(config.csv_path or _default_path(out, ".csv"), suffixes=CSV, flag="--csv")
    check_output_path(config.png_path or _default_path(out, ".png"), suffixes=PNG, flag="--png")
    for n in config.team_sizes or (config.robots,):
        scale = n / config.robots
        area, subs = config.area_m2 * scale, max(1, round(config.subscenes * scale))
        what = f"--area {config.area_m2:g} --subscenes {config.subscenes}"
        if config.team_sizes:
            what += f" scaled to {n} robots ({area:g} m2, {subs} sub-scenes)"
        try:
            scene = generate_scene(area, subs, seed=config.seed, name="check")
        except (ValueError, MemoryError) as exc:
            raise TrainConfigError(f"{what}: no scene can be generated: {exc}") from None
        if len(scene.starts) < n:
            raise TrainConfigError(
                f"--robots {n}: a scene of {what} has only {len(scene.starts)} start poses; "
                "use a larger --area or fewer robots"
            )


def _default_path(out: Path, suffix: str) -> Path:
    return out.with_suffix("").with_suffix(suffix)


def train_main(args: argparse.Namespace) -> int:
    """Run ``usarteam train`` from parsed arguments; returns the exit code.

    The options and output paths are checked (:func:`check_train_config`) before the first
    trial, so a bad path never costs a finished training.

    Raises:
        TrainConfigError: Options that cannot work.
        usarteam.files.OutputPathError: An output path that cannot be written.
    """
    cfg = TrainConfig(
        hierarchy=CONFIGS[args.config],
        robots=args.robots,
        team_sizes=tuple(args.team_sizes),
        trials=args.trials,
        seed=args.seed,
        area_m2=args.area,
        subscenes=args.subscenes,
        shared_tables=not args.per_robot_tables,
        look_sides=args.look_sides,
        out=args.out,
        csv_path=args.csv,
        png_path=args.png,
    )
    check_train_config(cfg)
    train(cfg, progress=not args.quiet)
    return 0


def main() -> int:
    """``python -m usarteam.control.training`` (the same options as ``usarteam train``)."""
    parser = argparse.ArgumentParser(prog="usarteam train", description=__doc__.splitlines()[0])
    add_train_arguments(parser)
    from usarteam.files import OutputPathError, Terminated, terminate_as_exception

    try:
        with terminate_as_exception():
            return train_main(parser.parse_args())
    except (TrainConfigError, OutputPathError) as exc:
        print(f"usarteam train: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("usarteam train: terminated; files keep their old contents", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("usarteam train: interrupted; files keep their old contents", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

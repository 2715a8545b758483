"""``usarteam experiment ratio|baseline|scale|all``: build a design, sweep it, summarise.

``cli.py`` adds the parser (:func:`add_experiment_arguments`) and calls
:func:`experiment_main`; every error a user can cause is raised as :class:`ExperimentError`
(one line).
"""

from __future__ import annotations

import argparse
import os
from collections import defaultdict
from pathlib import Path

from usarteam.experiments.design import (
    BaselineConfig,
    Design,
    RatioConfig,
    ScaleConfig,
    baseline_design,
    ratio_design,
    scale_design,
)
from usarteam.experiments.sweep import BACKENDS, StoreError, SweepError, SweepResult, run_sweep

__all__ = ["ExperimentError", "add_experiment_arguments", "experiment_main", "parse_sizes"]

CHOICES = ("ratio", "baseline", "scale", "all")


class ExperimentError(ValueError):
    """A bad option value or an unusable results store (one line)."""


def parse_sizes(text: str) -> tuple[int, ...]:
    """``"5,10,15,20"`` -> ``(5, 10, 15, 20)``.

    Raises:
        argparse.ArgumentTypeError: Not a comma-separated list of distinct positive integers.
    """
    parts = [p.strip() for p in text.split(",")]
    sizes: list[int] = []
    for p in parts:
        try:
            n = int(p)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated team sizes like 5,10,15,20, got {text!r}"
            ) from None
        if n < 1:
            raise argparse.ArgumentTypeError(f"team sizes must be positive, got {n} in {text!r}")
        if n in sizes:
            raise argparse.ArgumentTypeError(f"team size {n} is given twice in {text!r}")
        sizes.append(n)
    return tuple(sizes)


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {n}")
    return n


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {n}")
    return n


def add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``usarteam experiment``."""
    parser.add_argument(
        "experiment",
        choices=CHOICES,
        help="ratio (paper 5.1, Table 2), baseline (Table 3), scale (5-100 robots), "
        "all (ratio + baseline + report)",
    )
    parser.add_argument(
        "--participants",
        type=_positive,
        default=None,
        help="simulated participants (default: ratio 21, baseline 13, scale 1; with all: the "
        "ratio study's, the baseline keeps 13)",
    )
    parser.add_argument(
        "--sizes",
        type=parse_sizes,
        default=None,
        help="team sizes, e.g. 5,10,15,20 (default: ratio 5,10,15,20, baseline 1,4, scale "
        "5,10,20,50,100; with all: the ratio study's)",
    )
    parser.add_argument("--seed", type=_seed, default=0, help="root seed of the experiment")
    parser.add_argument(
        "--workers",
        type=_positive,
        default=None,
        help="parallel trials (default: the CPU count)",
    )
    parser.add_argument("--backend", choices=BACKENDS, default="local", help="where trials run")
    parser.add_argument(
        "--address", default=None, help="Ray cluster address (with --backend ray), e.g. auto"
    )
    parser.add_argument(
        "--layouts",
        choices=("shared", "per-participant"),
        default="shared",
        help="ratio: one layout per team size for everybody (as in the paper), or fresh "
        "layouts per participant",
    )
    parser.add_argument(
        "--scene-seeds",
        type=_positive,
        default=5,
        help="baseline: layouts of the cluttered scene",
    )
    parser.add_argument("--out", default="out/study", help="output folder (results/ inside)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _designs(args: argparse.Namespace) -> list[Design]:
    exp = args.experiment
    designs = []
    if exp in ("ratio", "all"):
        kw = {"seed": args.seed, "layouts": args.layouts}
        if args.participants is not None:
            kw["participants"] = args.participants
        if args.sizes is not None:
            kw["sizes"] = args.sizes
        designs.append(ratio_design(RatioConfig(**kw)))
    if exp in ("baseline", "all"):
        kw = {"seed": args.seed, "scene_seeds": args.scene_seeds}
        if exp == "baseline" and args.participants is not None:
            kw["participants"] = args.participants
        if exp == "baseline" and args.sizes is not None:
            kw["sizes"] = args.sizes
        designs.append(baseline_design(BaselineConfig(**kw)))
    if exp == "scale":
        kw = {"seed": args.seed}
        if args.participants is not None:
            kw["participants"] = args.participants
        if args.sizes is not None:
            kw["sizes"] = args.sizes
        designs.append(scale_design(ScaleConfig(**kw)))
    return designs


def _summary(result: SweepResult) -> list[str]:
    cells: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for rec in result.records:
        cells[(rec.mode, rec.robots)].append(rec.metrics)
    lines = []
    for (mode, robots), ms in sorted(cells.items()):
        n = len(ms)

        def mean(key: str, ms: list[dict] = ms, n: int = n) -> float:
            return sum(float(m[key]) for m in ms) / n

        lines.append(
            f"  {mode:>11} {robots:>4} robots  n={n:<3} coverage {mean('coverage_pct'):5.1f}%"
            f"  victims {mean('victims_found_pct'):5.1f}%  time {mean('exploration_time_s'):7.1f} s"
            f"  collisions {mean('collisions'):5.1f}  IE {mean('interaction_effort'):.3f}"
        )
    return lines


def experiment_main(args: argparse.Namespace) -> int:
    """Run the experiment(s) of ``args`` (see :func:`add_experiment_arguments`).

    Raises:
        ExperimentError: Bad option values, a store of another configuration, failed trials.
    """
    if args.address is not None and args.backend != "ray":
        raise ExperimentError(f"--address {args.address!r} needs --backend ray")
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    try:
        designs = _designs(args)
    except ValueError as exc:
        raise ExperimentError(str(exc)) from None
    out = Path(args.out)
    for design in designs:
        try:
            result = run_sweep(
                design,
                out,
                workers=workers,
                backend=args.backend,
                address=args.address,
                progress=not args.no_progress,
            )
        except (StoreError, SweepError) as exc:
            raise ExperimentError(str(exc)) from None
        rate = result.ran / result.wall_s if result.wall_s > 0 else 0.0
        print(
            f"{design.experiment}: {result.total} trials ({result.skipped} already stored, "
            f"{result.ran} run) in {result.wall_s:.1f} s ({rate:.2f} trials/s) -> {result.path}"
        )
        if result.dropped_partial:
            print(f"  (dropped a cut-short last line of {result.path} and ran its trial again)")
        for line in _summary(result):
            print(line)
    if args.experiment == "all":
        _report(out)
    return 0


def _report(out: Path) -> None:
    """``usarteam report OUT`` after ``all``: the tables and figures of what was run."""
    try:
        import pingouin  # noqa: F401
        import statsmodels  # noqa: F401
    except ImportError:
        raise ExperimentError(
            f"the results are in {out / 'results'}; the report needs the statistics packages: "
            f"pip install 'usarteam[stats]', then usarteam report {out}"
        ) from None
    from usarteam.experiments.report import write_report
    from usarteam.experiments.stats import AnalysisError

    try:
        files = write_report(out)
    except AnalysisError as exc:
        raise ExperimentError(str(exc)) from None
    for finding in files.findings:
        print(f"- {finding.replace('**', '')}")
    print(f"wrote {files.markdown} and {files.html} ({len(files.figures)} figures)")

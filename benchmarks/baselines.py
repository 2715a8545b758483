"""Table 3's scene, measured: coverage, victims and time of every autonomous explorer.

On the highly cluttered built-in ``cluttered-96`` (its default layout and fresh ``--seeds``
layouts of the same kind), each mode runs one mission per layout with 1 and with 4 robots:

* ``frontier``: nearest-frontier (Yamauchi 1997), shortest known paths;
* ``coordinated``: utility-based frontier assignment (Burgard et al. 2005);
* ``direction``: the direction-based reactive explorer (the paper's non-learning [26]-style
  baseline; no path planning);
* ``semi``: the MAXQ controller (shipped model) with the scripted operator serving its help
  requests (``make_controller("semi")``).

Each layout is first checked to be solvable (every traversable cell of the ground truth is
reachable from the starts). Printed per (mode, robots): mean [min-max] over the layouts of
coverage (% of accessible cells observed), victims found (%), exploration time (s), plus the
direction explorer's trap events and the semi controller's help requests. ``--out DIR``
writes the per-mission rows (JSON) and a bar chart of coverage (PNG).

``--direction-max-deviation-deg`` / ``--direction-trap-patience`` run the direction explorer
with other settings (how much its figures depend on them). ``--furnishing study`` runs the
same layouts furnished as the study scenes are (what ``cluttered-96`` was before it was made
highly cluttered), for comparison.

Run: ``.venv/bin/python benchmarks/baselines.py`` (default: the built-in layout and seeds
2000-2007), or ``--seeds 3000 3001 --modes frontier direction --robots 1 4``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from rich.progress import Progress

from usarteam.control.direction import DirectionConfig, DirectionExplorer
from usarteam.experiments.trial import run_trial
from usarteam.scene import builtin_scene, generate_scene
from usarteam.scene.builtins import BUILTIN_SPECS
from usarteam.scene.generator import DEFAULT_LAYOUT
from usarteam.scene.traversability import traversable

MODES = ("frontier", "coordinated", "direction", "semi")
PAPER = {("semi", 1): 100, ("semi", 4): 100, ("direction", 1): 24, ("direction", 4): 61}
"""The paper's Table 3 coverage (%): MAXQ and the non-learning direction-based technique."""


def solvable(scene) -> bool:
    """Every traversable cell of the sub-scenes and the hall is reachable from the starts."""
    trav = traversable(scene.terrain) & (scene.region >= 0)
    return bool((trav == scene.accessible).all())


def make_scene(seed: int | None, furnishing: str):
    """The built-in ``cluttered-96``, or (``furnishing="study"``) the same area, sub-scenes,
    clutter range and seeds furnished as the study scenes are (the built-in before it was made
    highly cluttered)."""
    if furnishing == "highly-cluttered":
        return builtin_scene("cluttered-96", seed)
    spec = BUILTIN_SPECS["cluttered-96"]
    s = spec.default_seed if seed is None else seed
    return generate_scene(
        spec.area_m2,
        spec.n_subscenes,
        spec.clutter,
        spec.victims_per_subscene,
        s,
        name="cluttered-96-study-furnishing",
        layout=DEFAULT_LAYOUT,
    )


def run(
    seeds: list[int | None],
    modes: list[str],
    robots: list[int],
    furnishing: str,
    direction: DirectionConfig | None = None,
) -> list[dict]:
    rows: list[dict] = []
    total = len(seeds) * len(modes) * len(robots)
    with Progress() as progress:
        task = progress.add_task("missions", total=total)
        for seed in seeds:
            scene = make_scene(seed, furnishing)
            if not solvable(scene):
                raise RuntimeError(f"{scene.name} seed {seed}: not solvable")
            for mode in modes:
                for n in robots:
                    t0 = time.perf_counter()
                    ctrl = (
                        DirectionExplorer(direction)
                        if mode == "direction" and direction is not None
                        else None
                    )
                    trial = run_trial(scene, n, mode, int(scene.seed or 0), controller=ctrl)
                    m = trial.metrics
                    ctrl = trial.outcome.controller
                    rows.append(
                        {
                            "layout_seed": scene.seed,
                            "mode": mode,
                            "robots": n,
                            "coverage_pct": m.coverage_pct,
                            "victims_found_pct": m.victims_found_pct,
                            "victims_total": m.victims_total,
                            "false_tags": m.false_tags,
                            "exploration_time_s": m.exploration_time_s,
                            "collisions": m.collisions,
                            "ended_by": m.ended_by,
                            "trap_events": int(getattr(ctrl, "trap_events", 0)),
                            "help_requests": int(sum(m.help_requests.values())),
                            "operator_control_time_s": m.operator_control_time_s,
                            "wall_s": round(time.perf_counter() - t0, 2),
                        }
                    )
                    progress.advance(task)
    return rows


def _fmt(values: list[float], digits: int = 0) -> str:
    a = np.asarray(values, dtype=float)
    return f"{a.mean():.{digits}f} [{a.min():.{digits}f}-{a.max():.{digits}f}]"


def summarise(rows: list[dict]) -> str:
    groups: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["mode"], r["robots"])].append(r)
    lines = [
        "| mode | robots | layouts | coverage % | victims % | time s | trapped | help req. "
        "| paper coverage % |",
        "| --- | ---: | ---: | --- | --- | --- | --- | --- | ---: |",
    ]
    for (mode, n), g in groups.items():
        full = sum(r["coverage_pct"] >= 99.9 for r in g)
        lines.append(
            f"| {mode} | {n} | {len(g)} | {_fmt([r['coverage_pct'] for r in g], 1)} "
            f"({full}/{len(g)} at 100) | {_fmt([r['victims_found_pct'] for r in g])} "
            f"| {_fmt([r['exploration_time_s'] for r in g])} "
            f"| {_fmt([r['trap_events'] for r in g], 1)} "
            f"| {_fmt([r['help_requests'] for r in g], 1)} | {PAPER.get((mode, n), '-')} |"
        )
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, int], list[float]] = defaultdict(list)
    for r in rows:
        groups[(r["mode"], r["robots"])].append(r["coverage_pct"])
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    sizes = sorted({r["robots"] for r in rows})
    fig, ax = plt.subplots(figsize=(7, 3.5))
    width = 0.8 / len(sizes)
    for k, n in enumerate(sizes):
        means = [np.mean(groups[(m, n)]) for m in modes]
        lo = [means[i] - min(groups[(m, n)]) for i, m in enumerate(modes)]
        hi = [max(groups[(m, n)]) - means[i] for i, m in enumerate(modes)]
        x = np.arange(len(modes)) + (k - (len(sizes) - 1) / 2) * width
        ax.bar(x, means, width, yerr=[lo, hi], capsize=3, label=f"{n} robot(s)")
    ax.set_xticks(np.arange(len(modes)), modes)
    ax.set_ylabel("coverage % (mean, min-max)")
    ax.set_ylim(0, 105)
    ax.set_title("cluttered-96: coverage by explorer")
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=list(range(2000, 2008)))
    parser.add_argument(
        "--no-default-layout", action="store_true", help="skip the built-in's own layout"
    )
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 4])
    parser.add_argument(
        "--furnishing",
        choices=("highly-cluttered", "study"),
        default="highly-cluttered",
        help="the built-in (default) or the same layouts furnished as the study scenes",
    )
    parser.add_argument(
        "--direction-max-deviation-deg",
        type=float,
        default=None,
        help="the direction explorer's widest step angle (45, 90 or 135; default 90)",
    )
    parser.add_argument(
        "--direction-trap-patience",
        type=int,
        default=None,
        help="the direction explorer's decisions without progress before trapped (default 40)",
    )
    parser.add_argument("--out", type=Path, default=None, help="write rows (JSON) and a plot")
    args = parser.parse_args()
    seeds: list[int | None] = ([] if args.no_default_layout else [None]) + list(args.seeds)
    t0 = time.perf_counter()
    direction = None
    if args.direction_max_deviation_deg is not None or args.direction_trap_patience is not None:
        base = DirectionConfig()
        try:
            direction = DirectionConfig(
                max_deviation_deg=args.direction_max_deviation_deg or base.max_deviation_deg,
                trap_patience=args.direction_trap_patience or base.trap_patience,
            )
        except ValueError as exc:
            parser.error(str(exc))
        print(f"direction explorer: {direction}")
    rows = run(seeds, args.modes, args.robots, args.furnishing, direction)
    print(
        f"cluttered-96 ({args.furnishing} furnishing), layouts "
        f"{['default' if s is None else s for s in seeds]}"
    )
    print(summarise(rows))
    print(f"{len(rows)} missions in {time.perf_counter() - t0:.0f} s wall")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "baselines.json").write_text(json.dumps(rows, indent=1))
        plot(rows, args.out / "baselines_coverage.png")
        print(f"wrote {args.out / 'baselines.json'} and {args.out / 'baselines_coverage.png'}")


if __name__ == "__main__":
    main()

"""Online learning and adaptation: successive missions on a scene family the model never
trained on, tables that keep learning against frozen tables.

For each seed, ``--missions`` successive missions run on fresh layouts of the highly cluttered
family (``cluttered-96``: 70-75 % rubble, against the 60-75 % of the 544 m2 training scenes),
each with ``--robots`` robots and the scripted operator:

- ``learning``: one table set, loaded from the shipped model once and carried from mission to
  mission, updated online (MAXQ-Q, sample-average steps: ``SemiConfig.sample_average``) from
  the robots' own primitives and from the operator's while it drives a robot
  (``MaxQAgent.observe_external``);
- ``frozen``: the shipped model, no update;
- ``constant`` (with ``--modes``): as ``learning`` but with a constant step
  ``--constant-alpha`` instead of sample averages (``SemiConfig.sample_average=False``).

Both see the same layouts in the same order (layout ``k`` of seed ``s`` is
``cluttered-96`` with seed ``first_seed + 100 * s + k``). Printed per mission index: the mean
over seeds of exploration time, help requests and collisions, and the table updates and entries
of the learning tables; then the first-half and second-half means and the difference learning
minus frozen, with a paired sign count. A plot (``--png``) shows the three curves.

Run: ``.venv/bin/python benchmarks/adaptation.py`` (``--seeds 3 --missions 20`` by default;
``--config paper`` for the paper configuration's model).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.control.hierarchy import CONFIGS, build_hierarchy
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.model import load_model, shipped_model_path
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.metrics import coverage_pct, match_tags, victims_found_pct
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene

MODES = ("learning", "frozen", "constant")


def run_sequence(
    job: tuple[str, str, int, int, int, int, str, float, float],
) -> list[dict[str, Any]]:
    """One seed's successive missions in one mode."""
    mode, config_name, seed, first_seed, missions, robots, scene_name, max_time_s, alpha = job
    hconfig = CONFIGS[config_name]
    hierarchy = build_hierarchy(hconfig)
    tables = load_model(shipped_model_path(config_name), hierarchy, hconfig).tables
    rows = []
    for k in range(missions):
        layout = first_seed + 100 * seed + k
        scene = builtin_scene(scene_name, seed=layout)
        ctrl = SemiAutonomousController(
            SemiConfig(
                hierarchy=hconfig,
                learn_online=mode != "frozen",
                sample_average=mode != "constant",
                learning_rate=alpha if mode == "constant" else SemiConfig.learning_rate,
            ),
            tables=tables,
            hierarchy=hierarchy,
        )
        out = run_mission(
            scene,
            robots,
            ctrl,
            seed=layout,
            operator=ScriptedOperator(),
            config=MissionConfig(max_time_s=max_time_s, record_trails=False),
        )
        found, _ = match_tags(scene, out.world.tags)
        rows.append(
            {
                "time_s": float(out.time_s),
                "help": int(sum(ctrl.help_counts.values())),
                "collisions": int(out.world.collisions.sum()),
                "coverage": coverage_pct(scene, out.team_map.merged),
                "victims": victims_found_pct(scene, found),
                "updates": int(sum(a.updates for a in ctrl.agents)),
                "entries": int(tables.size()),
                "finished": out.ended_by == "controller",
            }
        )
    return rows


def diagnose(
    config_name: str, missions: int, robots: int, scene_name: str, first_seed: int
) -> None:
    """Print where the online updates of ``missions`` learning missions go: how many updates
    hit entries by their update count before, how far those entries moved, new entries."""
    hconfig = CONFIGS[config_name]
    hierarchy = build_hierarchy(hconfig)
    tables = load_model(shipped_model_path(config_name), hierarchy, hconfig).tables
    before = tables.copy()
    for k in range(missions):
        scene = builtin_scene(scene_name, seed=first_seed + k)
        ctrl = SemiAutonomousController(
            SemiConfig(hierarchy=hconfig), tables=tables, hierarchy=hierarchy
        )
        run_mission(
            scene,
            robots,
            ctrl,
            seed=first_seed + k,
            operator=ScriptedOperator(),
            config=MissionConfig(record_trails=False),
        )
    seen: set[int] = set()
    upd = []  # (updates before, updates in these missions, |value change|)
    for i in range(len(tables.V)):
        groups = []
        if tables.V[i] is not None:
            groups.append((tables.V[i], tables.NV[i], before.V[i], before.NV[i]))
        if tables.C[i] is not None:
            groups += list(zip(tables.C[i], tables.NC[i], before.C[i], before.NC[i], strict=True))
        for v, n, bv, bn in groups:
            if id(v) in seen:
                continue
            seen.add(id(v))
            for key, cnt in n.items():
                d = cnt - bn.get(key, 0)
                if d > 0:
                    upd.append((bn.get(key, 0), d, abs(v.get(key, 0.0) - bv.get(key, 0.0))))
    a = np.array(upd, dtype=float).reshape(-1, 3)
    total = max(1.0, a[:, 1].sum())
    print(
        f"{missions} learning missions ({scene_name}, {robots} robots, '{config_name}'): "
        f"{int(a[:, 1].sum())} updates on {len(a)} entries, {int((a[:, 0] == 0).sum())} new "
        f"(table entries {before.size()} -> {tables.size()})"
    )
    print(
        f"{'updates before':>16} {'entries':>8} {'updates':>8} {'share':>7} {'mean |change|':>14}"
    )
    for lo, hi in ((0, 1), (1, 10), (10, 100), (100, 1000), (1000, None)):
        m = (a[:, 0] >= lo) & (a[:, 0] < (np.inf if hi is None else hi))
        label = f"{lo}-{hi - 1}" if hi is not None else f">= {lo}"
        mean = float(a[m, 2].mean()) if m.any() else 0.0
        print(
            f"{label:>16} {int(m.sum()):>8} {int(a[m, 1].sum()):>8} "
            f"{100 * a[m, 1].sum() / total:>6.1f}% {mean:>14.3f}"
        )


def _plot(curves: dict[str, np.ndarray], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    modes = sorted({k.split(":")[0] for k in curves}, key=MODES.index)
    for ax, (key, label) in zip(
        axes,
        [("time_s", "exploration time s"), ("help", "help requests"), ("collisions", "collisions")],
        strict=True,
    ):
        for mode in modes:
            data = curves[f"{mode}:{key}"]  # [seed, mission]
            x = np.arange(1, data.shape[1] + 1)
            mean = data.mean(axis=0)
            ax.plot(x, mean, marker=".", label=mode)
            if data.shape[0] > 1:
                sd = data.std(axis=0, ddof=1) / np.sqrt(data.shape[0])
                ax.fill_between(x, mean - sd, mean + sd, alpha=0.2)
        ax.set_xlabel("mission")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", choices=sorted(CONFIGS), default="shielded")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--missions", type=int, default=20)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--scene", default="cluttered-96")
    ap.add_argument("--first-seed", type=int, default=13000)
    ap.add_argument("--max-time", type=float, default=1200.0, help="simulated s per mission")
    ap.add_argument(
        "--workers", type=int, default=1, help="processes (results do not depend on it)"
    )
    ap.add_argument("--png", type=Path, default=Path("out/bench/adaptation.png"))
    ap.add_argument("--modes", nargs="+", choices=MODES, default=["learning", "frozen"])
    ap.add_argument("--constant-alpha", type=float, default=0.05, help="step of 'constant'")
    ap.add_argument("--jsonl", type=Path, default=None, help="append each sequence to this file")
    ap.add_argument(
        "--from-jsonl", type=Path, nargs="+", default=None, help="report these sequences only"
    )
    ap.add_argument(
        "--diagnose",
        type=int,
        default=0,
        metavar="N",
        help="only print where the updates of N learning missions go",
    )
    args = ap.parse_args(argv)
    if args.diagnose > 0:
        diagnose(args.config, args.diagnose, args.robots, args.scene, args.first_seed)
        return 0
    if "learning" not in args.modes or "frozen" not in args.modes:
        print("adaptation.py: --modes must include learning and frozen (they are compared)")
        return 2
    jobs = [
        (
            mode,
            args.config,
            s,
            args.first_seed,
            args.missions,
            args.robots,
            args.scene,
            args.max_time,
            args.constant_alpha,
        )
        for s in range(args.seeds)
        for mode in args.modes
    ]
    from rich.progress import Progress

    by: dict[tuple[str, int], list[dict[str, Any]]] = {}
    if args.from_jsonl:
        for path in args.from_jsonl:
            for line in path.read_text().splitlines():
                d = json.loads(line)
                by[(d["mode"], d["seed"])] = d["rows"]
        args.modes = [m for m in MODES if any(k[0] == m for k in by)]
        seeds = sorted({k[1] for k in by if all((m, k[1]) in by for m in args.modes)})
        by = {(m, i): by[(m, s)] for i, s in enumerate(seeds) for m in args.modes}
        args.seeds, args.missions = len(seeds), min(len(r) for r in by.values())
        jobs = []
    sink = args.jsonl.open("a") if args.jsonl is not None else None
    with Progress(transient=True) as bar:
        task = bar.add_task("sequences", total=len(jobs))
        results: list[list[dict[str, Any]]] = []
        if args.workers > 1:
            with ProcessPoolExecutor(args.workers) as pool:
                for job, r in zip(jobs, pool.map(run_sequence, jobs), strict=True):
                    results.append(r)
                    by[(job[0], job[2])] = r
                    if sink is not None:
                        sink.write(json.dumps({"mode": job[0], "seed": job[2], "rows": r}) + "\n")
                        sink.flush()
                    bar.advance(task)
        else:
            for job in jobs:
                r = run_sequence(job)
                results.append(r)
                by[(job[0], job[2])] = r
                if sink is not None:
                    sink.write(json.dumps({"mode": job[0], "seed": job[2], "rows": r}) + "\n")
                    sink.flush()
                bar.advance(task)
    results = list(by.values())
    curves: dict[str, np.ndarray] = {}
    for mode in args.modes:
        for key in ("time_s", "help", "collisions", "updates", "entries", "victims", "coverage"):
            curves[f"{mode}:{key}"] = np.array(
                [[row[key] for row in by[(mode, s)][: args.missions]] for s in range(args.seeds)],
                dtype=float,
            )
    unfinished = sum(not row["finished"] for rows in results for row in rows)
    print(
        f"{args.scene}, {args.robots} robots, configuration {args.config!r}: {args.seeds} seeds x "
        f"{args.missions} successive missions (means over seeds; {unfinished} missions hit the "
        "time limit)"
    )
    head = (
        f"{'mission':>7} {'time learn':>10} {'time frozen':>11} {'help l':>6} {'help f':>6} "
        f"{'coll l':>6} {'coll f':>6} {'updates':>8} {'entries':>8}"
    )
    print(head)
    print("-" * len(head))
    for k in range(args.missions):
        c = {name: v[:, k].mean() for name, v in curves.items()}
        print(
            f"{k + 1:>7} {c['learning:time_s']:>10.1f} {c['frozen:time_s']:>11.1f} "
            f"{c['learning:help']:>6.1f} {c['frozen:help']:>6.1f} "
            f"{c['learning:collisions']:>6.1f} {c['frozen:collisions']:>6.1f} "
            f"{c['learning:updates']:>8.0f} {c['learning:entries']:>8.0f}"
        )
    half = args.missions // 2
    print()
    for key in ("time_s", "help", "collisions", "victims", "coverage"):
        lrn, frz = curves[f"learning:{key}"], curves[f"frozen:{key}"]
        # The paired counts are over the same missions as the difference: the second half.
        d = (lrn - frz)[:, half:]
        print(
            f"{key:<10} learning first/second half {lrn[:, :half].mean():8.1f} / "
            f"{lrn[:, half:].mean():8.1f}   frozen {frz[:, :half].mean():8.1f} / "
            f"{frz[:, half:].mean():8.1f}   learning - frozen, 2nd half {d.mean():+7.1f} "
            f"(lower in {int((d < 0).sum())}, equal in {int((d == 0).sum())}, higher in "
            f"{int((d > 0).sum())} of {d.size} missions)"
        )
        if "constant" in args.modes:
            con = curves[f"constant:{key}"]
            dc = (con - frz)[:, half:]
            print(
                f"{'':<10} constant first/second half {con[:, :half].mean():8.1f} / "
                f"{con[:, half:].mean():8.1f}   constant - frozen, 2nd half "
                f"{dc.mean():+7.1f} (lower in {int((dc < 0).sum())}, higher in "
                f"{int((dc > 0).sum())} of {dc.size} missions)"
            )
    _plot(
        curves,
        args.png,
        f"{args.scene}, {args.robots} robots, '{args.config}' model: online learning vs frozen "
        f"({args.seeds} seeds, mean +- s.e.)",
    )
    print(f"\nplot: {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

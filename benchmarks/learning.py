"""What the MAXQ controller learns: the paper configuration against the shielded one, zero
tables and nearest-frontier, on layouts never used for training or tuning.

Controllers (all MAXQ ones with the same scripted operator, ``usarteam.operators.scripted``):

- ``paper``: the ``paper`` hierarchy configuration (no shield) with its shipped model
  (``usarteam/data/maxq_team_paper.maxq.json``), learning online as in missions;
- ``shielded``: the ``shielded`` configuration (every shield on) with its shipped model;
- ``zero-shielded`` / ``zero-paper``: the same hierarchies with zero tables and no learning
  (every tie goes to the first available child: the ablation);
- ``frontier``: nearest-frontier exploration (Yamauchi 1997), high-confidence tags only.

Scenes: ``study-N`` for N robots (5, 10, 15, 20) and the paper's highly cluttered
``cluttered-96`` with 1 and 4 robots, layouts ``--first-seed`` on (12000 by default: neither
training, which draws its layouts from the training seed, nor any earlier tuning used them).

Per (scene, robots, controller), means over the layouts: exploration time, coverage, victims
found, collisions, help requests, and the **learned-choice share** of the MAXQ controllers
(:mod:`usarteam.control.choices`): of the choices at hierarchy nodes with more than one
available child, the share where the chosen child is not the first available one (what zero
tables choose), overall and per node. A bar plot of time per setting is written to ``--png``.

``--paired A B`` adds A - B mission by mission (same scene, robots, layout) with a paired
t-test and a Wilcoxon signed-rank test.

``--model NAME=FILE`` runs controller ``NAME`` (``paper`` or ``shielded``) with the model file
``FILE`` instead of its shipped one; the file must record that controller's hierarchy
configuration. Each mission's JSON line names the file and its SHA-256 (``"model"``).

Run: ``.venv/bin/python benchmarks/learning.py`` (``--layouts 2`` for a shorter run,
``--workers 2`` to use both cores).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.control.choices import ChoiceCounter
from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.hierarchy import PAPER_CONFIG, SHIELDED_CONFIG
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.model import model_config
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.metrics import coverage_pct, match_tags, victims_found_pct
from usarteam.maxq.checkpoint import CheckpointError
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene

CONTROLLERS = ("paper", "shielded", "zero-shielded", "zero-paper", "frontier")
NODES = ("Root", "SSS", "NUR", "VI", "NG")


MODEL_CONTROLLERS = {"paper": PAPER_CONFIG, "shielded": SHIELDED_CONFIG}
"""The controllers that run a trained model, and the hierarchy configuration each needs."""


def make_controller(name: str, model: str | None = None) -> tuple[Any, bool]:
    """``(controller, with the scripted operator)`` for a controller name; ``model``: a model
    file in place of the shipped one (``paper`` and ``shielded`` only)."""
    if name == "frontier":
        return NearestFrontierExplorer(), False
    cfg = MODEL_CONTROLLERS[name.removeprefix("zero-")]
    if name.startswith("zero-"):
        return SemiAutonomousController(
            SemiConfig(hierarchy=cfg, learn_online=False), tables=None
        ), True
    tables = "shipped" if model is None else Path(model)
    return SemiAutonomousController(SemiConfig(hierarchy=cfg), tables=tables), True


def parse_models(specs: list[str]) -> dict[str, str]:
    """``NAME=FILE`` specs to ``{controller: file}``, each file checked against the
    controller's hierarchy configuration.

    Raises:
        ValueError: On a malformed spec, a controller without a model, a missing or unreadable
            file, or a file trained with another configuration (one line, naming the file).
    """
    models: dict[str, str] = {}
    for spec in specs:
        name, sep, file = spec.partition("=")
        if not sep or not file:
            raise ValueError(f"--model {spec}: expected NAME=FILE")
        if name not in MODEL_CONTROLLERS:
            raise ValueError(
                f"--model {spec}: only {sorted(MODEL_CONTROLLERS)} run a model, not {name!r}"
            )
        if name in models:
            raise ValueError(f"--model {spec}: a second model for {name!r}")
        path = Path(file)
        if not path.is_file():
            raise ValueError(f"--model {spec}: no such model file")
        try:
            recorded = model_config(path)
        except CheckpointError as exc:
            raise ValueError(f"--model {spec}: {exc}") from None
        want = MODEL_CONTROLLERS[name]
        if recorded.identity() != want.identity():
            raise ValueError(
                f"--model {spec}: the file was trained with the {recorded.name!r} configuration"
                f" ({recorded.identity()}), not {name!r}'s"
            )
        models[name] = str(path)
    return models


def model_record(path: str) -> dict[str, str]:
    """What a mission's JSON line records of a model file: its path and SHA-256."""
    return {"path": path, "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}


def mixed_models(rows: list[dict[str, Any]]) -> str | None:
    """A one-line complaint if the missions of one controller ran with different models (the
    shipped one and files, or two files), else ``None``: their means would mix two models."""
    for name in dict.fromkeys(r["job"][0] for r in rows):
        used = {
            (r.get("model") or {}).get("sha256", "shipped") for r in rows if r["job"][0] == name
        }
        if len(used) > 1:
            return (
                f"{name}'s missions ran with {len(used)} different models "
                f"({', '.join(sorted(u[:12] for u in used))}): give them in separate runs"
            )
    return None


def run_one(
    job: tuple[str, str, int, int, float], models: dict[str, str] | None = None
) -> dict[str, Any]:
    """One mission: ``(controller, scene name, robots, layout seed, max time)``; ``models``:
    model files in place of the shipped ones, by controller name."""
    name, scene_name, n, seed, max_time_s = job
    scene = builtin_scene(scene_name, seed=seed)
    model = (models or {}).get(name)
    ctrl, with_operator = make_controller(name, model)
    out = run_mission(
        scene,
        n,
        ctrl,
        seed=seed,
        operator=ScriptedOperator() if with_operator else None,
        config=MissionConfig(max_time_s=max_time_s, record_trails=False),
    )
    found, _ = match_tags(scene, out.world.tags)
    row: dict[str, Any] = {
        "job": job,
        "time_s": float(out.time_s),
        "coverage": coverage_pct(scene, out.team_map.merged),
        "victims": victims_found_pct(scene, found),
        "collisions": int(out.world.collisions.sum()),
        "help": int(sum(getattr(ctrl, "help_counts", {}).values())),
        "ended_by": out.ended_by,
    }
    if model is not None:
        row["model"] = model_record(model)
    counter: ChoiceCounter | None = getattr(ctrl, "choices", None)
    if counter is not None:
        t = counter.total()
        row["choices"] = (t.total, t.multi, t.differs)
        per = counter.per_node()
        row["per_node"] = {
            k: (per[k].multi, per[k].differs) for k in NODES if k in per and per[k].multi
        }
    return row


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    s: dict[str, Any] = {
        k: float(np.mean([r[k] for r in rows]))
        for k in ("time_s", "coverage", "victims", "collisions", "help")
    }
    s["min_victims"] = float(np.min([r["victims"] for r in rows]))
    s["n"] = len(rows)
    s["unfinished"] = sum(1 for r in rows if r["ended_by"] != "controller")
    if "choices" in rows[0]:
        tot = np.sum([r["choices"] for r in rows], axis=0)
        s["choices"] = tuple(int(v) for v in tot)
        s["share"] = float(tot[2] / tot[1]) if tot[1] else 0.0
        per: dict[str, list[int]] = {}
        for r in rows:
            for k, (m, d) in r["per_node"].items():
                acc = per.setdefault(k, [0, 0])
                acc[0] += m
                acc[1] += d
        s["per_node"] = per
    return s


def _plot(
    results: dict[tuple[str, int, str], dict[str, Any]], controllers: list[str], path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    settings = list(dict.fromkeys((sc, n) for sc, n, _ in results))
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(settings)), 4))
    width = 0.8 / max(1, len(controllers))
    for k, name in enumerate(controllers):
        xs, ys = [], []
        for j, (sc, n) in enumerate(settings):
            r = results.get((sc, n, name))
            if r is not None:
                xs.append(j + k * width)
                ys.append(r["time_s"])
        ax.bar(xs, ys, width, label=name)
    ax.set_xticks([j + 0.4 - width / 2 for j in range(len(settings))])
    ax.set_xticklabels([f"{sc}\n{n} robots" for sc, n in settings], fontsize=8)
    ax.set_ylabel("exploration time s (mean over layouts)")
    ax.set_title("MAXQ configurations vs nearest-frontier, unseen layouts")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[5, 10, 15, 20])
    ap.add_argument(
        "--cluttered", type=int, nargs="*", default=[1, 4], help="robots on cluttered-96"
    )
    ap.add_argument("--layouts", type=int, default=3, help="layouts per setting")
    ap.add_argument("--first-seed", type=int, default=12000)
    ap.add_argument(
        "--controllers", nargs="+", default=["paper", "shielded", "zero-shielded", "frontier"]
    )
    ap.add_argument("--max-time", type=float, default=1500.0, help="simulated s per mission")
    ap.add_argument(
        "--workers", type=int, default=1, help="processes (results do not depend on it)"
    )
    ap.add_argument("--png", type=Path, default=Path("out/bench/learning.png"))
    ap.add_argument(
        "--jsonl", type=Path, default=None, help="append one line per mission to this file"
    )
    ap.add_argument(
        "--from-jsonl",
        type=Path,
        nargs="+",
        default=None,
        help="print the tables of the missions in these files (no new missions)",
    )
    ap.add_argument(
        "--paired",
        nargs=2,
        metavar=("A", "B"),
        default=None,
        help="also compare controllers A and B mission by mission (same scene, robots, layout)",
    )
    ap.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="run controller NAME (paper or shielded) with this model file (repeatable)",
    )
    args = ap.parse_args(argv)
    bad = [c for c in args.controllers if c not in CONTROLLERS]
    if bad:
        print(f"learning.py: unknown controller(s) {bad}; valid: {list(CONTROLLERS)}")
        return 2
    try:
        models = parse_models(args.model)
    except ValueError as exc:
        print(f"learning.py: {exc}")
        return 2
    for name, path in models.items():
        print(f"{name}: model {path}")
    settings = [("study", n) for n in args.sizes] + [("cluttered-96", n) for n in args.cluttered]
    jobs = [
        (name, f"study-{n}" if sc == "study" else sc, n, args.first_seed + k, args.max_time)
        for sc, n in settings
        for name in args.controllers
        for k in range(args.layouts)
    ]
    from rich.progress import Progress

    rows: list[dict[str, Any]] = []
    if args.from_jsonl:
        for path in args.from_jsonl:
            for line in path.read_text().splitlines():
                r = json.loads(line)
                r["job"] = tuple(r["job"])
                rows.append(r)
        settings = list(
            dict.fromkeys(
                ("study" if r["job"][1].startswith("study-") else r["job"][1], r["job"][2])
                for r in rows
            )
        )
        args.controllers = list(dict.fromkeys(r["job"][0] for r in rows))
        mixed = mixed_models(rows)
        if mixed:
            print(f"learning.py: {mixed}")
            return 2
        seeds = sorted({r["job"][3] for r in rows})
        args.first_seed, args.layouts = seeds[0], len(seeds)
        jobs = []
    sink = args.jsonl.open("a") if args.jsonl is not None else None

    def keep(r: dict[str, Any]) -> None:
        rows.append(r)
        if sink is not None:
            sink.write(json.dumps(r) + "\n")
            sink.flush()

    with Progress(transient=True) as bar:
        task = bar.add_task("missions", total=len(jobs))
        if args.workers > 1:
            with ProcessPoolExecutor(args.workers) as pool:
                for r in pool.map(partial(run_one, models=models), jobs):
                    keep(r)
                    bar.advance(task)
        else:
            for job in jobs:
                keep(run_one(job, models))
                bar.advance(task)
    results: dict[tuple[str, int, str], dict[str, Any]] = {}
    for sc, n in settings:
        for name in args.controllers:
            mine = [
                r
                for r in rows
                if r["job"][0] == name
                and r["job"][2] == n
                and (r["job"][1] == f"study-{n}") == (sc == "study")
            ]
            if mine:
                results[(sc, n, name)] = _summary(mine)
    seeds = sorted({r["job"][3] for r in rows})
    print(
        f"layouts {seeds[0]}-{seeds[-1]} (at most {len(seeds)} per setting, 'n' column); means "
        "(min victims in brackets)"
    )
    head = (
        f"{'scene':<13} {'robots':>6} {'controller':<14} {'n':>2} {'time_s':>7} {'cover%':>7} "
        f"{'victims%':>13} {'coll':>6} {'help':>6} {'choices':>8} {'multi':>7} {'learned%':>9}"
    )
    print(head)
    print("-" * len(head))
    for (sc, n, name), s in results.items():
        ch = s.get("choices")
        extra = (
            f"{ch[0]:>8} {ch[1]:>7} {100 * s['share']:>9.1f}"
            if ch is not None
            else f"{'':>8} {'':>7} {'':>9}"
        )
        unf = f"  ({s['unfinished']} unfinished)" if s["unfinished"] else ""
        print(
            f"{sc:<13} {n:>6} {name:<14} {s['n']:>2} {s['time_s']:>7.1f} {s['coverage']:>7.1f} "
            f"{s['victims']:>6.1f} ({s['min_victims']:>4.0f}) {s['collisions']:>6.1f} "
            f"{s['help']:>6.1f} {extra}{unf}"
        )
    print("\nlearned-choice share per node (choices with >1 option: learned % of them)")
    for (sc, n, name), s in results.items():
        if "per_node" in s:
            parts = [
                f"{k} {m}: {100 * d / m:.1f}%" for k, (m, d) in sorted(s["per_node"].items()) if m
            ]
            print(f"{sc:<13} {n:>6} {name:<14} " + ", ".join(parts))
    if args.paired:
        _print_paired(rows, *args.paired)
    _plot(results, args.controllers, args.png)
    print(f"\nplot: {args.png}")
    return 0


def _print_paired(rows: list[dict[str, Any]], a: str, b: str) -> None:
    """A - B per mission on the same (scene, robots, layout): mean, sd, how many lower / equal
    / higher, and two-sided p-values of the paired t-test and the Wilcoxon signed-rank test."""
    from scipy import stats

    by = {(r["job"][0], *r["job"][1:4]): r for r in rows}
    common = sorted(k[1:] for k in by if k[0] == a and (b, *k[1:]) in by)
    print(f"\npaired {a} - {b} over {len(common)} missions (same scene, robots, layout)")
    if len(common) < 2:
        print("  fewer than two common missions: nothing to compare")
        return
    for metric in ("time_s", "victims", "collisions", "help"):
        d = np.array([by[(a, *k)][metric] - by[(b, *k)][metric] for k in common], dtype=float)
        t_p = stats.ttest_1samp(d, 0.0).pvalue if d.std() > 0 else float("nan")
        w_p = stats.wilcoxon(d).pvalue if np.any(d != 0) else float("nan")
        print(
            f"  {metric:<10} mean {d.mean():>+8.2f}  sd {d.std(ddof=1):>7.2f}  "
            f"{a} lower / equal / higher {(d < 0).sum()} / {(d == 0).sum()} / {(d > 0).sum()}  "
            f"paired t p {t_p:.3f}  Wilcoxon p {w_p:.3f}"
        )


if __name__ == "__main__":
    sys.exit(main())

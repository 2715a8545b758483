"""Simulated teleoperation on the study scenes: what comes out, and what a trial costs.

For each team size N (scene ``study-N``), ``--participants`` simulated participants drawn by
``sample_participants`` each teleoperate the team once; their trial order is a random
permutation of the sizes per participant (as in the paper's randomised orders), so the
power law of practice applies. Printed per size: mean and range over the participants of
coverage, victims found, false tags, collisions, exploration time and the operator's own
counters, beside the paper's Table 2 teleoperation row; and the CPU and wall seconds one
trial took (the study's time budget: 168 trials in under 5 minutes on 2 cores).

No parameter here or in the population was tuned to the paper's numbers.

Run: ``.venv/bin/python benchmarks/teleop.py --sizes 5,10,15,20 --participants 4 --seed 0``.
Sensitivity to a modelling choice: ``--population patience_median_s=180`` (a
``PopulationConfig`` field) or ``--teleop switch_margin_cells=0`` (a ``TeleopConfig`` field),
each repeatable.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from rich.progress import Progress

from usarteam.experiments.trial import run_trial
from usarteam.operators import PopulationConfig, sample_participants
from usarteam.operators.teleop import TeleopConfig, Teleoperator
from usarteam.scene import builtin_scene

# Paper, Table 2, teleoperation: mean (range) per team size.
PAPER = {
    5: {"coverage": (93, 81, 100), "victims": (98, 83, 100), "collisions": (10.8, 0, 48),
        "time": (319, 168, 811)},
    10: {"coverage": (88, 76, 100), "victims": (98, 90, 100), "collisions": (17.8, 0, 57),
         "time": (516, 277, 1082)},
    15: {"coverage": (89, 77, 100), "victims": (98, 93, 100), "collisions": (28.4, 4, 77),
         "time": (916, 552, 1688)},
    20: {"coverage": (88, 81, 97), "victims": (97, 92, 100), "collisions": (55.1, 16, 174),
         "time": (1405, 737, 3386)},
}  # fmt: skip


def _cell(values: list[float], digits: int = 1) -> str:
    a = np.asarray(values, dtype=float)
    return f"{a.mean():.{digits}f} ({a.min():.{digits}f}-{a.max():.{digits}f})"


def _paper(size: int, key: str) -> str:
    if size not in PAPER or key not in PAPER[size]:
        return "-"
    m, lo, hi = PAPER[size][key]
    return f"{m:g} ({lo:g}-{hi:g})"


def _override(config, pairs: list[str], ap: argparse.ArgumentParser):
    names = {f.name: f for f in dataclasses.fields(config)}
    changes = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or name not in names:
            ap.error(f"{pair!r}: expected FIELD=VALUE with FIELD one of {sorted(names)}")
        current = getattr(config, name)
        try:
            changes[name] = (
                (value.lower() in ("1", "true", "yes"))
                if isinstance(current, bool)
                else type(current)(value)
            )
        except ValueError:
            ap.error(f"{pair!r}: {value!r} is not a {type(current).__name__}")
    try:
        return dataclasses.replace(config, **changes)
    except ValueError as exc:
        ap.error(str(exc))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="5,10,15,20", help="team sizes (study-N scenes)")
    ap.add_argument("--participants", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0, help="population and mission seed")
    ap.add_argument("--scene-seed", type=int, default=None, help="layout seed (default: built-in)")
    ap.add_argument(
        "--scene",
        default=None,
        help="one built-in scene for every size (default: study-N for N robots)",
    )
    ap.add_argument(
        "--population",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a PopulationConfig field",
    )
    ap.add_argument(
        "--teleop",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a TeleopConfig field",
    )
    args = ap.parse_args()
    population = _override(PopulationConfig(), args.population, ap)
    teleop = _override(TeleopConfig(), args.teleop, ap)
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    rng = np.random.default_rng(args.seed)
    people = sample_participants(args.participants, rng, population)
    orders = [rng.permutation(len(sizes)) for _ in people]
    rows: dict[int, dict[str, list[float]]] = {n: {} for n in sizes}
    scenes = {n: builtin_scene(args.scene or f"study-{n}", args.scene_seed) for n in sizes}
    with Progress() as bar:
        task = bar.add_task("teleop trials", total=len(sizes) * len(people))
        for i, person in enumerate(people):
            for j, n in enumerate(sizes):
                profile = person.at_trial(int(orders[i][j]))
                op = Teleoperator(profile, teleop)
                seed = int(args.seed * 1000 + i * 10 + j)
                w0, c0 = time.perf_counter(), time.process_time()
                m = run_trial(scenes[n], n, "teleop", seed, operator=op).metrics
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                rec = rows[n]
                for key, value in (
                    ("coverage", m.coverage_pct),
                    ("victims", m.victims_found_pct),
                    ("false_tags", m.false_tags),
                    ("collisions", m.collisions),
                    ("time", m.exploration_time_s),
                    ("ie", m.interaction_effort),
                    ("primitives", m.primitives),
                    ("looks", op.looks),
                    ("switches", op.switches),
                    ("slips", op.slips),
                    ("patience_end", float(op.ended_because == "patience")),
                    ("cpu", cpu),
                    ("wall", wall),
                ):
                    rec.setdefault(key, []).append(float(value))
                bar.advance(task)
    print(
        f"teleop, {args.participants} simulated participants, seed {args.seed}, "
        f"scene seed {args.scene_seed if args.scene_seed is not None else 'built-in'}; "
        f"overrides: {args.population + args.teleop or 'none'}"
    )
    print("metric per size: ours mean (range) | paper Table 2 mean (range)")
    for n in sizes:
        r = rows[n]
        print(f"\n{scenes[n].name} ({n} robots)")
        print(f"  coverage %        {_cell(r['coverage'])} | {_paper(n, 'coverage')}")
        print(f"  victims found %   {_cell(r['victims'])} | {_paper(n, 'victims')}")
        print(f"  collisions        {_cell(r['collisions'])} | {_paper(n, 'collisions')}")
        print(f"  exploration s     {_cell(r['time'], 0)} | {_paper(n, 'time')}")
        print(f"  false tags        {_cell(r['false_tags'])}")
        print(f"  IE                {_cell(r['ie'], 3)}")
        print(f"  primitives        {_cell(r['primitives'], 0)}")
        print(f"  frames read       {_cell(r['looks'], 0)}   switches {_cell(r['switches'], 0)}")
        print(f"  slips             {_cell(r['slips'], 0)}   ended by patience "
              f"{100 * np.mean(r['patience_end']):.0f} %")  # fmt: skip
        print(f"  CPU s per trial   {_cell(r['cpu'], 2)}   wall s {_cell(r['wall'], 2)}")
    cpu = sum(sum(r["cpu"]) / len(r["cpu"]) for r in rows.values())
    print(
        f"\nCPU s for one participant's teleop trials (one per size): {cpu:.2f}; "
        f"x {21} participants = {21 * cpu:.0f} CPU s ({21 * cpu / 2:.0f} s on 2 cores)"
    )


if __name__ == "__main__":
    main()

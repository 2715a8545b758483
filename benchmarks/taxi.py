"""MAXQ-Q vs flat Q-learning on Gymnasium's rainy Taxi, judged exactly on the model.

For each seed both learners train in the same run on ``Taxi-v4`` with ``is_rainy=True``
(dynamics sampled from ``env.unwrapped.P``). Every ``--eval-every`` primitive steps the greedy
policy is evaluated exactly: its expected undiscounted return over the env's 200-step limit
from every initial state, averaged over the initial distribution, against the same mean of
the optimum (finite-horizon value iteration on the same model). A run succeeds at the first
evaluation within ``--tolerance`` (0.5) of the optimum. Evaluation time is excluded from the
training seconds and from updates/s (which include the simulator's own step).

MAXQ's greedy policy is evaluated as the agent executes it, with its stack, from a fresh
stack in each initial state (``stack``); a second MAXQ row evaluates the hierarchically greedy
*polling* policy (a fresh greedy descent from the root at every state) on the same seeds.

Hyperparameters: ``MAXQ_TAXI_CONFIG`` and ``FLAT_TAXI_CONFIG`` of
``usarteam.maxq.examples.taxi``, each the best median of the same tuning grid on seeds 0-2
(docs/maxq.md); the benchmark's seeds start at 100.

Usage::

    .venv/bin/python benchmarks/taxi.py            # 5 seeds
    .venv/bin/python benchmarks/taxi.py --seeds 2 --max-steps 150000
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

import numpy as np

from usarteam.maxq.examples.taxi import (
    FLAT_TAXI_CONFIG,
    MAXQ_TAXI_CONFIG,
    RunResult,
    TabularSimulator,
    TaxiRun,
    mean_initial_return,
    optimal_values,
    taxi_model,
    train_flat,
    train_maxq,
)


@dataclass
class Row:
    name: str
    results: list[RunResult]

    def steps(self) -> list[int]:
        return [r.steps_to_success for r in self.results if r.steps_to_success is not None]

    def median_steps(self) -> float | None:
        """Median over seeds, a run that missed the budget counting as infinitely many."""
        inf = float("inf")
        s = [inf if r.steps_to_success is None else r.steps_to_success for r in self.results]
        m = float(statistics.median(s))
        return None if m == inf else m

    def median_seconds(self) -> float | None:
        inf = float("inf")
        s = [inf if r.seconds_to_success is None else r.seconds_to_success for r in self.results]
        m = float(statistics.median(s))
        return None if m == inf else m

    def updates_per_s(self) -> float:
        return sum(r.steps for r in self.results) / sum(r.train_seconds for r in self.results)

    def updates_per_cpu_s(self) -> float:
        cpu = sum(r.train_cpu_seconds for r in self.results)
        return sum(r.steps for r in self.results) / cpu


def simulator_steps_per_s(model, n: int = 200_000) -> float:
    """Steps/s of the model sampler alone with random actions (the environment's share)."""
    sim = TabularSimulator(model, np.random.default_rng(0))
    actions = np.random.default_rng(1).integers(0, 6, size=n).tolist()
    sim.reset()
    t0 = time.perf_counter()
    for a in actions:
        _, _, done = sim.step(a)
        if done:
            sim.reset()
    return n / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds")
    parser.add_argument(
        "--first-seed",
        type=int,
        default=100,
        help="first seed (default 100: held out from the tuning seeds 0-2)",
    )
    parser.add_argument("--max-steps", type=int, default=300_000, help="step budget per run")
    parser.add_argument("--eval-every", type=int, default=2_000, help="steps between evaluations")
    parser.add_argument("--tolerance", type=float, default=0.5, help="distance to the optimum")
    parser.add_argument("--no-polling", action="store_true", help="skip the polling MAXQ row")
    parser.add_argument(
        "--throughput-steps",
        type=int,
        default=400_000,
        help="length of the MAXQ-Q throughput run (one evaluation at the end; 0 skips it)",
    )
    args = parser.parse_args()

    model = taxi_model(rainy=True)
    optimum = mean_initial_return(model, optimal_values(model))
    base = TaxiRun(max_steps=args.max_steps, eval_every=args.eval_every, tolerance=args.tolerance)
    polling = TaxiRun(
        max_steps=args.max_steps,
        eval_every=args.eval_every,
        tolerance=args.tolerance,
        maxq_evaluation="polling",
    )
    rows = [Row("MAXQ-Q", []), Row("flat Q", [])]
    if not args.no_polling:
        rows.append(Row("MAXQ-Q (polling)", []))
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        rows[0].results.append(train_maxq(MAXQ_TAXI_CONFIG, base, seed, model)[1])
        rows[1].results.append(train_flat(FLAT_TAXI_CONFIG, base, seed, model)[1])
        if not args.no_polling:
            rows[2].results.append(train_maxq(MAXQ_TAXI_CONFIG, polling, seed, model)[1])
        line = ", ".join(f"{r.name} {r.results[-1].steps_to_success}" for r in rows)
        print(f"seed {seed}: steps to success: {line}", flush=True)

    print()
    print(
        f"Taxi-v4 is_rainy=True, seeds {args.first_seed}..{args.first_seed + args.seeds - 1}, "
        "optimum mean expected return "
        f"{optimum:.3f} (200-step horizon, gamma 1), success within {args.tolerance} of it, "
        f"evaluated every {args.eval_every} steps, budget {args.max_steps} steps"
    )
    header = (
        f"{'method':<18} {'reached':>8} {'median steps':>13} {'median s':>9} "
        f"{'updates/s':>10} {'updates/cpu-s':>14}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        ms, sec = row.median_steps(), row.median_seconds()
        print(
            f"{row.name:<18} {len(row.steps())}/{len(row.results):<6} "
            f"{'n/a' if ms is None else f'{ms:,.0f}':>13} "
            f"{'n/a' if sec is None else f'{sec:.2f}':>9} {row.updates_per_s():>10,.0f} "
            f"{row.updates_per_cpu_s():>14,.0f}"
        )
    m, f = rows[0].median_steps(), rows[1].median_steps()
    if m is not None and f is not None:
        print(f"ratio MAXQ-Q / flat Q (median primitive steps): {m / f:.2f}  (target <= 0.5)")
    else:
        print("ratio MAXQ-Q / flat Q: n/a (a method missed the budget on most seeds)")
    if args.throughput_steps > 0:
        run = TaxiRun(
            max_steps=args.throughput_steps,
            eval_every=args.throughput_steps,
            stop_at_success=False,
        )
        _, res = train_maxq(MAXQ_TAXI_CONFIG, run, args.first_seed, model)
        print(
            f"MAXQ-Q throughput over a {args.throughput_steps:,}-step run: "
            f"{res.updates_per_s:,.0f} updates/s wall, {res.updates_per_cpu_s:,.0f} per CPU-s "
            f"(final mean expected return {res.curve[-1][1]:.3f})"
        )
    print(f"model sampler alone: {simulator_steps_per_s(model):,.0f} steps/s")


if __name__ == "__main__":
    main()

"""What the envs' default reward pays scripted policies, beside the coverage they reach.

Checks that exploring pays under ``usarteam.envs.rewards.ExplorationReward`` (the default)
and that its penalties do not swamp it: each policy runs ``--steps`` steps of
``usarteam/Rescue-v0`` on ``--layouts`` layouts (seeds 10_000 + i, the same ones
``examples/ppo_sb3.py`` evaluates on), and the table gives the mean return, coverage,
collisions and newly classified cells, under the default reward and under the paper's
table (``table_reward``).

    python benchmarks/env_rewards.py --layouts 4 --steps 200
"""

from __future__ import annotations

import argparse

import numpy as np

from usarteam.control.frontier import primitive_towards
from usarteam.envs import RescueEnv, exploration_reward, table_reward
from usarteam.envs.core import NO_DIRECTION
from usarteam.world.types import Primitive

POLICIES = (
    "random (6 actions)",
    "random moves (4)",
    "turn on the spot",
    "forward if free",
    "nearest frontier",
)


def act(policy: str, obs: dict, rng: np.random.Generator) -> int:
    """One action of a scripted policy."""
    if policy == "random (6 actions)":
        return int(rng.integers(6))
    if policy == "random moves (4)":
        return int(rng.integers(4))
    if policy == "turn on the spot":
        return int(Primitive.ROTATE_LEFT)
    if policy == "forward if free":
        free = obs["neighbours"][0] in (1, 2) and not obs["robots_adjacent"][0]
        return int(Primitive.FORWARD if free else Primitive.ROTATE_LEFT)
    d = int(obs["direction"])
    return int(Primitive.STANDBY) if d == NO_DIRECTION else int(primitive_towards(0, d))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cluttered-96")
    ap.add_argument("--layouts", type=int, default=4)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args(argv)
    print(f"{args.scenario}, {args.layouts} layouts (seeds 10000+), {args.steps} steps each")
    print(
        f"{'policy':20s} {'default return':>15s} {'table return':>13s} {'coverage':>9s} "
        f"{'collisions':>10s} {'new cells':>9s}"
    )
    for policy in POLICIES:
        rows = []
        for reward in (exploration_reward, table_reward):
            for i in range(args.layouts):
                seed = 10_000 + i
                env = RescueEnv(args.scenario, max_steps=args.steps, reward_fn=reward)
                obs, info = env.reset(seed=seed, options={"scene_seed": seed})
                rng = np.random.default_rng(seed)
                total, coll, cells, done = 0.0, 0, 0, False
                while not done:
                    obs, r, term, trunc, info = env.step(act(policy, obs, rng))
                    total += r
                    coll += int(info["collided"])
                    cells += info["new_cells"]
                    done = term or trunc
                rows.append((reward is exploration_reward, total, info["coverage"], coll, cells))
        arr = np.array(rows, dtype=float)
        default, table = arr[arr[:, 0] == 1], arr[arr[:, 0] == 0]
        print(
            f"{policy:20s} {default[:, 1].mean():15.1f} {table[:, 1].mean():13.1f} "
            f"{100 * default[:, 2].mean():8.1f}% {default[:, 3].mean():10.1f} "
            f"{default[:, 4].mean():9.1f}"
        )


if __name__ == "__main__":
    main()

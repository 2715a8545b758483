"""A flat tabular Q-learner on one rescue robot (Gymnasium ``usarteam/Rescue-v0``).

The state is the observation's desired direction and four of the surrounding cells (no
hierarchy, no map crop): a plain lookup table over at most 11,250 states. It learns, from the
controller's reward table, to follow the desired direction without colliding; the greedy
policy is then compared with a random one on unseen layouts (every episode, training or test,
runs on a fresh layout of the scenario: ``reset(options={"scene_seed": ...})``).

    python examples/tabular_q.py --episodes 20 --steps 300 --seed 0
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import gymnasium
import numpy as np

import usarteam.envs  # noqa: F401  (registers usarteam/Rescue-v0)
from usarteam.envs import table_reward


def state_key(obs: dict) -> tuple[int, ...]:
    """Desired direction (0..8), the classes of the cells ahead, ahead-left, ahead-right and
    behind (BACKWARD drives there), and whether a robot stands ahead: at most
    9 x 5^4 x 2 = 11,250 states."""
    n = obs["neighbours"]
    ahead_robot = int(obs["robots_adjacent"][0])
    return (int(obs["direction"]), int(n[0]), int(n[1]), int(n[7]), int(n[4]), ahead_robot)


def run_episode(
    env: gymnasium.Env,
    q: defaultdict,
    rng: np.random.Generator,
    *,
    seed: int,
    epsilon: float,
    alpha: float,
    gamma: float,
    learn: bool,
) -> tuple[float, float, int]:
    """One episode; returns (return, coverage, collisions)."""
    n_actions = int(env.action_space.n)
    # A fresh layout of the scenario every episode: the table must generalise.
    obs, info = env.reset(seed=seed, options={"scene_seed": seed})
    s = state_key(obs)
    total, collisions = 0.0, 0
    done = False
    while not done:
        if rng.random() < epsilon:
            a = int(rng.integers(n_actions))
        else:
            values = q[s]
            a = int(rng.choice(np.flatnonzero(values == values.max())))
        obs, r, term, trunc, info = env.step(a)
        s2 = state_key(obs)
        if learn:
            target = r if term else r + gamma * float(q[s2].max())
            q[s][a] += alpha * (target - q[s][a])
        total += r
        collisions += int(info["collided"])
        s = s2
        done = term or trunc
    return total, info["coverage"], collisions


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="cluttered-96", help="built-in name or YAML path")
    parser.add_argument("--episodes", type=int, default=40, help="training episodes")
    parser.add_argument("--steps", type=int, default=300, help="primitives per episode")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything")
    parser.add_argument("--alpha", type=float, default=0.1, help="learning rate")
    parser.add_argument("--gamma", type=float, default=0.95, help="discount per primitive")
    parser.add_argument("--tests", type=int, default=3, help="unseen evaluation seeds")
    args = parser.parse_args(argv)

    # The paper's reward table (the controller's), not the env's default exploration reward:
    # a flat table learns to follow the desired direction from it.
    env = gymnasium.make(
        "usarteam/Rescue-v0", scenario=args.scenario, max_steps=args.steps, reward_fn=table_reward
    )
    n_actions = int(env.action_space.n)
    q: defaultdict = defaultdict(lambda: np.zeros(n_actions))
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    print(f"flat Q-learning on {args.scenario!r}, {args.episodes} episodes x {args.steps} steps")
    for ep in range(args.episodes):
        epsilon = max(0.05, 1.0 - ep / max(1, args.episodes * 0.6))
        ret, cover, coll = run_episode(
            env,
            q,
            rng,
            seed=args.seed * 1000 + ep,
            epsilon=epsilon,
            alpha=args.alpha,
            gamma=args.gamma,
            learn=True,
        )
        if ep % max(1, args.episodes // 5) == 0 or ep == args.episodes - 1:
            print(
                f"  episode {ep:3d}  eps {epsilon:.2f}  return {ret:8.1f}  "
                f"coverage {100 * cover:5.1f} %  collisions {coll}"
            )
    train_s = time.perf_counter() - start
    print(f"trained in {train_s:.1f} s, {len(q)} states in the table")
    test_seeds = [args.seed * 1000 + 900 + k for k in range(args.tests)]
    for name, eps in (("greedy Q", 0.0), ("Q eps .05", 0.05), ("random", 1.0)):
        runs = [
            run_episode(env, q, rng, seed=s, epsilon=eps, alpha=0.0, gamma=args.gamma, learn=False)
            for s in test_seeds
        ]
        ret, cover, coll = (float(np.mean([r[i] for r in runs])) for i in range(3))
        print(
            f"  {name:8s} on {len(test_seeds)} unseen layouts: mean return {ret:8.1f}  "
            f"coverage {100 * cover:5.1f} %  collisions {coll:.1f}"
        )


if __name__ == "__main__":
    main()

"""A flat tabular Q-learner on one rescue robot (Gymnasium ``usarteam/Rescue-v0``).

The state is the observation's desired direction and the three cells in front (no hierarchy,
no map crop): a plain lookup table over at most 2,250 states. It learns, from the
controller's reward table, to follow the desired direction without colliding; the greedy
policy is then compared with a random one on an unseen seed.

    python examples/tabular_q.py --episodes 20 --steps 300 --seed 0
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import gymnasium
import numpy as np

import usarteam.envs  # noqa: F401  (registers usarteam/Rescue-v0)


def state_key(obs: dict) -> tuple[int, ...]:
    """Desired direction (0..8), the classes of the cells ahead, ahead-left and ahead-right,
    and whether a robot stands ahead: 9 x 5^3 x 2 = 2,250 states at most."""
    n = obs["neighbours"]
    return (int(obs["direction"]), int(n[0]), int(n[1]), int(n[7]), int(obs["robots_adjacent"][0]))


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
    obs, info = env.reset(seed=seed)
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
    parser.add_argument("--episodes", type=int, default=20, help="training episodes")
    parser.add_argument("--steps", type=int, default=300, help="primitives per episode")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything")
    parser.add_argument("--alpha", type=float, default=0.3, help="learning rate")
    parser.add_argument("--gamma", type=float, default=0.9, help="discount per primitive")
    args = parser.parse_args(argv)

    env = gymnasium.make("usarteam/Rescue-v0", scenario=args.scenario, max_steps=args.steps)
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
    test_seed = args.seed * 1000 + 999
    greedy = run_episode(
        env, q, rng, seed=test_seed, epsilon=0.0, alpha=0.0, gamma=args.gamma, learn=False
    )
    random_ = run_episode(
        env, q, rng, seed=test_seed, epsilon=1.0, alpha=0.0, gamma=args.gamma, learn=False
    )
    print(f"trained in {train_s:.1f} s, {len(q)} states in the table")
    for name, (ret, cover, coll) in (("greedy Q", greedy), ("random", random_)):
        print(
            f"  {name:8s} on seed {test_seed}: return {ret:8.1f}  coverage {100 * cover:5.1f} %"
            f"  collisions {coll}"
        )


if __name__ == "__main__":
    main()

"""A random policy on the rescue team (PettingZoo ParallelEnv): what chance alone explores.

python examples/random_policy.py --scenario default --robots 5 --steps 2000 --seed 0
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from usarteam.envs import parallel_env


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="default", help="built-in name or YAML path")
    parser.add_argument("--robots", type=int, default=5, help="team size")
    parser.add_argument("--steps", type=int, default=2000, help="env steps (max_cycles)")
    parser.add_argument("--seed", type=int, default=0, help="reset and action seed")
    args = parser.parse_args(argv)

    env = parallel_env(scenario=args.scenario, n_robots=args.robots, max_cycles=args.steps)
    _, infos = env.reset(seed=args.seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(args.seed + i)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    steps = 0
    info: dict = infos
    term: dict = {}
    start = time.perf_counter()
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        _, rewards, term, _, info = env.step(actions)
        for a, r in rewards.items():
            returns[a] += r
        steps += 1
    wall_s = time.perf_counter() - start
    world = env.sim.world
    first = info[env.possible_agents[0]]
    ended = "terminated (no reachable frontier)" if any(term.values()) else "truncated"
    print(f"random policy, {args.robots} robots on {args.scenario!r}, seed {args.seed}")
    print(
        f"  {steps} env steps, {world.n_steps} primitives, "
        f"{first['time_s']:.1f} s simulated, {ended}"
    )
    print(
        f"  coverage {100 * first['coverage']:.1f} % of accessible cells, "
        f"{int(world.collisions.sum())} collisions, {len(world.tags)} tags"
    )
    print(f"  mean return per robot {np.mean(list(returns.values())):.1f}")
    print(f"  {steps / wall_s:.0f} env steps/s, {world.n_steps / wall_s:.0f} robot-primitives/s")


if __name__ == "__main__":
    main()

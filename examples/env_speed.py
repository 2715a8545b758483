"""How fast the envs step, next to the raw pipeline they wrap (camera off).

Three loops over the same scene and team, each driven by random navigation primitives
(rotate / forward / backward) for the same number of clock advances:

- ``raw``: the mission loop's body alone: ``World.advance`` -> ``classify_terrain`` ->
  ``TeamMap.update`` / ``mark_visited``;
- ``raw+plan``: the same plus one frontier distance map per advance (what the nearest-frontier
  explorer and the env's ``direction`` observation need);
- ``env``: ``RescueTeamEnv.step`` (PettingZoo) or ``RescueEnv.step`` (Gymnasium, 1 robot):
  the above plus observations, rewards and infos (the env replans only when the map, the
  frontier or the passable cells changed, so it may beat ``raw+plan``).

Then the cost of ``RescueEnv.reset()``: on a pinned layout, the same without the world's
range-noise table (``noise_table_size=0``: the table the world rebuilds from every new seed),
on a warm set of 4 layouts (``num_layouts=4``), and on a fresh layout (the default: the scene
generator and the world's ray tables run for every new layout).

Rates are per CPU second of this process (``time.process_time``), so that other load on the
machine does not skew them.

    python examples/env_speed.py --advances 2000
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from usarteam.control.mission import new_team_map
from usarteam.envs import RescueEnv, parallel_env
from usarteam.perception.terrain import classify_terrain
from usarteam.scene import builtin_scene
from usarteam.world import World, WorldConfig
from usarteam.world.config import DepthSensorConfig
from usarteam.world.types import Primitive


def raw_loop(scenario: str, n_robots: int, advances: int, plan: bool) -> tuple[float, int]:
    """Seconds and primitives of ``advances`` clock advances of the bare pipeline."""
    scene = builtin_scene(scenario)
    world = World(scene, n_robots, seed=0)
    first = world.reset(seed=0)
    tm = new_team_map(scene, n_robots)
    tm.update(classify_terrain(first.scan, scene.shape, scene.cell_size_m, n_robots=n_robots))
    rng = np.random.default_rng(0)
    start = time.process_time()
    for _ in range(advances):
        for r in world.idle_robots():
            world.command(int(r), int(rng.integers(4)))
        res = world.advance()
        tm.update(classify_terrain(res.scan, scene.shape, scene.cell_size_m, n_robots=n_robots))
        moved = res.robots[
            ((res.primitives == Primitive.FORWARD) | (res.primitives == Primitive.BACKWARD))
            & ~res.collided
        ]
        tm.mark_visited(moved, world.rows[moved], world.cols[moved])
        if plan:
            passable = tm.traversable()
            passable[world.rows, world.cols] = True
            tm.distance_map(tm.frontiers() & ~tm.visited_any, passable=passable)
    return time.process_time() - start, world.n_steps


def team_env_loop(scenario: str, n_robots: int, advances: int) -> tuple[float, int]:
    env = parallel_env(
        scenario=scenario, n_robots=n_robots, max_cycles=advances, scene_seed="builtin"
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.process_time()
    while env.agents:
        env.step({a: int(rng.integers(4)) for a in env.agents})
    return time.process_time() - start, env.sim.world.n_steps


def gym_env_loop(scenario: str, advances: int) -> tuple[float, int]:
    env = RescueEnv(scenario, max_steps=advances, scene_seed="builtin")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.process_time()
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(int(rng.integers(4)))
        done = term or trunc
    return time.process_time() - start, env.sim.world.n_steps


NO_NOISE_TABLE = DepthSensorConfig(noise_table_size=0)
"""Depth sensors drawing fresh normals per scan: no range-noise table to rebuild per reset."""


def reset_cost(kwargs: dict, seeded: bool, calls: int) -> float:
    """CPU seconds per ``reset()`` of a Rescue-v0 env built with ``kwargs`` (a warm-up
    reset of each layout first, except for fresh layouts, which are new on every call)."""
    env = RescueEnv("study-5", **kwargs)
    if "num_layouts" in kwargs:
        for k in range(8 * kwargs["num_layouts"]):
            env.reset(seed=k)
    else:
        env.reset(seed=0)
    start = time.process_time()
    for k in range(calls):
        env.reset(seed=1000 + k) if seeded else env.reset()
    return (time.process_time() - start) / calls


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--advances", type=int, default=2000, help="clock advances per loop")
    parser.add_argument("--resets", type=int, default=20, help="reset() calls per row")
    args = parser.parse_args(argv)
    n = args.advances
    rows: list[tuple[str, int, str, Callable[[], tuple[float, int]]]] = []
    for scenario, robots in (("study-5", 5), ("study-20", 20)):
        rows += [
            (scenario, robots, "raw", lambda s=scenario, k=robots: raw_loop(s, k, n, False)),
            (scenario, robots, "raw+plan", lambda s=scenario, k=robots: raw_loop(s, k, n, True)),
            (
                scenario,
                robots,
                "env (PettingZoo)",
                lambda s=scenario, k=robots: team_env_loop(s, k, n),
            ),
        ]
    rows += [
        ("study-5", 1, "raw+plan", lambda: raw_loop("study-5", 1, n, True)),
        ("study-5", 1, "env (Gymnasium)", lambda: gym_env_loop("study-5", n)),
    ]
    print(f"{'scene':10s} {'robots':>6s}  {'loop':18s} {'advances/s':>11s} {'robot-steps/s':>14s}")
    for scenario, robots, name, fn in rows:
        seconds, prims = fn()
        print(f"{scenario:10s} {robots:6d}  {name:18s} {n / seconds:11.0f} {prims / seconds:14.0f}")
    print(f"\nRescue-v0 reset() on study-5, CPU ms per call ({args.resets} calls each)")
    for name, kwargs, seeded in (
        ("pinned layout", {"scene_seed": "builtin"}, True),
        (
            "pinned, no table",
            {"scene_seed": "builtin", "world_config": WorldConfig(depth=NO_NOISE_TABLE)},
            True,
        ),
        ("4 layouts (warm)", {"num_layouts": 4}, False),
        ("fresh layout", {}, True),
    ):
        print(f"  {name:18s} {1000 * reset_cost(kwargs, seeded, args.resets):8.2f}")


if __name__ == "__main__":
    main()

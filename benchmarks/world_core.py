"""World core speed: robot-primitive-steps/s with depth sensing on, and camera frames/s.

Measures the world alone (``World.command_many`` + ``World.advance``, which includes the depth
scans of the robots that complete); perception and mapping are not included (see
``benchmarks/world.py`` for the whole pipeline). Robots pick random primitives (forward-heavy,
as explorers are). Prints a table; run with ``--profile`` to print the top of a cProfile run.

    .venv/bin/python benchmarks/world_core.py [--steps 20000] [--repeats 3] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from dataclasses import replace

import numpy as np

from usarteam.scene import builtin_scene
from usarteam.world import Primitive, World, WorldConfig

# Built-in scene per team size (the paper's study scenes; 100 robots use the largest).
SCENES = {5: "study-5", 20: "study-20", 100: "study-20"}
MIX = np.array(
    [Primitive.FORWARD] * 4
    + [Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT, Primitive.BACKWARD, Primitive.STANDBY],
    dtype=np.int64,
)


def run_steps(world: World, n_steps: int, rng: np.random.Generator) -> tuple[int, int, int]:
    """Drive ``world`` with random primitives; returns (steps, advances, points)."""
    steps = advances = points = 0
    while steps < n_steps:
        idle = world.idle_robots()
        world.command_many(idle, MIX[rng.integers(0, MIX.size, idle.size)])
        res = world.advance()
        steps += res.robots.size
        advances += 1
        points += res.scan.points_m.shape[0]
    return steps, advances, points


def bench_steps(n_robots: int, n_steps: int, repeats: int, config: WorldConfig) -> dict:
    scene = builtin_scene(SCENES[n_robots], seed=0)
    if len(scene.starts) < n_robots:
        raise SystemExit(
            f"scene {scene.name} has only {len(scene.starts)} starts for {n_robots} robots"
        )
    world = World(scene, n_robots, config, seed=0)
    world.reset(seed=0)
    rng = np.random.default_rng(0)
    run_steps(world, min(2000, n_steps), rng)  # warm up
    rates, cpu_rates = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        steps, advances, points = run_steps(world, n_steps, rng)
        rates.append(steps / (time.perf_counter() - t0))
        cpu_rates.append(steps / (time.process_time() - c0))
    sensors = world.depth_sensors
    lookups = sensors.cache_hits + sensors.cache_misses
    return {
        "hit": sensors.cache_hits / lookups if lookups else 0.0,
        "robots": n_robots,
        "scene": scene.name,
        "best": max(rates),
        "cpu": max(cpu_rates),
        "median": float(np.median(rates)),
        "batch": steps / advances,
        "points": points / steps,
    }


def bench_camera(n_frames: int, repeats: int) -> tuple[float, float]:
    scene = builtin_scene("study-5", seed=0)
    world = World(scene, 5, seed=0)
    world.render_camera(0)  # builds the tables
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(n_frames):
            world.render_camera(i % 5)
        rates.append(n_frames / (time.perf_counter() - t0))
    return max(rates), float(np.median(rates))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="robot-steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--frames", type=int, default=100, help="camera frames per repeat")
    parser.add_argument("--quantum", type=float, default=None, help="override time_quantum_s")
    parser.add_argument("--no-cache", action="store_true", help="turn the visibility cache off")
    parser.add_argument("--profile", action="store_true", help="cProfile 20 robots")
    args = parser.parse_args()
    config = WorldConfig()
    if args.quantum is not None:
        config = replace(config, time_quantum_s=args.quantum)
    if args.no_cache:
        config = replace(config, depth=replace(config.depth, visibility_cache_poses=0))
    if args.profile:
        scene = builtin_scene(SCENES[20], seed=0)
        world = World(scene, 20, config, seed=0)
        world.reset(seed=0)
        prof = cProfile.Profile()
        prof.runcall(run_steps, world, args.steps, np.random.default_rng(0))
        pstats.Stats(prof).sort_stats("tottime").print_stats(15)
        return
    cache = config.depth.visibility_cache_poses
    print(
        f"world core (command_many + advance + depth scans), quantum {config.time_quantum_s} s, "
        f"visibility cache {'off' if cache == 0 else f'{cache} poses'}"
    )
    print(
        f"{'robots':>6} {'scene':>9} {'steps/s best':>13} {'median':>9} {'per cpu-s':>11} "
        f"{'batch':>6} "
        f"{'pts/scan':>8} {'cache hits':>10}"
    )
    for n in (5, 20, 100):
        r = bench_steps(n, args.steps, args.repeats, config)
        print(
            f"{r['robots']:>6} {r['scene']:>9} {r['best']:>13,.0f} {r['median']:>9,.0f} "
            f"{r['cpu']:>11,.0f} {r['batch']:>6.2f} {r['points']:>8.0f} {r['hit']:>10.0%}"
        )
    best, median = bench_camera(args.frames, args.repeats)
    print(
        f"camera 320x240: {best:,.1f} frames/s best, {median:,.1f} median "
        f"({1e3 / best:.1f} ms/frame)"
    )


if __name__ == "__main__":
    main()

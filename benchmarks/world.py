"""Robot-primitive-steps per second of the full sensing pipeline (camera off).

Per completed primitive: the world step (kinematics, collisions, event clock), the four depth
sensors with line of sight, the least-squares plane fit of every observed cell, and the team
map update with merging. Robots take random primitives (forward-biased), so the figure is the
pipeline's, not a controller's. A second table adds the nearest-frontier explorer (one
multi-source distance map per instant) to show what a controller costs on top.

Run: ``.venv/bin/python benchmarks/world.py [--seconds 3] [--quantum 0.5]``
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from usarteam.control.frontier import FrontierConfig, NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, new_team_map, run_mission
from usarteam.perception.terrain import classify_terrain
from usarteam.scene import builtin_scene, generate_scene
from usarteam.world import World, WorldConfig
from usarteam.world.types import Primitive

PRIMS = np.array([Primitive.FORWARD, Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT])
PROBS = np.array([0.6, 0.2, 0.2])


def scene_for(n_robots: int):
    if n_robots <= 5:
        return builtin_scene("study-5")
    if n_robots <= 20:
        return builtin_scene("study-20")
    # Beyond the paper: ~59 m2 per robot, as in the study scenes.
    return generate_scene(59.0 * n_robots, n_robots, seed=1, name=f"team-{n_robots}")


def pipeline_rate(scene, n_robots: int, seconds: float, quantum_s: float) -> dict:
    rng = np.random.default_rng(0)
    world = World(scene, n_robots, WorldConfig(time_quantum_s=quantum_s), seed=0)
    first = world.reset(seed=0)
    tmap = new_team_map(scene, n_robots)
    shape, cell = scene.shape, scene.cell_size_m
    tmap.update(classify_terrain(first.scan, shape, cell))
    steps = points = advances = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        idle = world.idle_robots()
        if idle.size:
            world.command_many(idle, rng.choice(PRIMS, size=idle.size, p=PROBS))
        res = world.advance()
        obs = classify_terrain(res.scan, shape, cell)
        tmap.update(obs)
        tmap.mark_visited(res.robots, world.rows[res.robots], world.cols[res.robots])
        steps += int(res.robots.size)
        points += int(res.scan.points_m.shape[0])
        advances += 1
    dt = time.perf_counter() - t0
    return {
        "steps_s": steps / dt,
        "batch": steps / max(advances, 1),
        "points": points / max(steps, 1),
        "merged_known": float((tmap.merged != 0).mean()),
    }


def explorer_rate(scene, n_robots: int, quantum_s: float) -> dict:
    t0 = time.perf_counter()
    out = run_mission(
        scene,
        n_robots,
        NearestFrontierExplorer(FrontierConfig(identify_victims=False)),  # camera off
        seed=0,
        world_config=WorldConfig(time_quantum_s=quantum_s),
        config=MissionConfig(record_trails=False, max_primitives=60_000),
    )
    dt = time.perf_counter() - t0
    return {"steps_s": out.primitives / dt, "primitives": out.primitives, "wall_s": dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="wall time per pipeline row")
    ap.add_argument("--quantum", type=float, default=WorldConfig().time_quantum_s)
    ap.add_argument("--teams", type=int, nargs="+", default=[5, 20, 100])
    ap.add_argument("--profile", action="store_true", help="print a cProfile of 20 robots")
    args = ap.parse_args()
    con = Console()
    table = Table(
        title=f"Pipeline (depth + plane fit + map merge, camera off), quantum {args.quantum} s"
    )
    for col in ("robots", "scene", "robot-steps/s", "robots per instant", "points per scan"):
        table.add_column(col, justify="right")
    scenes = {n: scene_for(n) for n in args.teams}
    for n in args.teams:
        r = pipeline_rate(scenes[n], n, args.seconds, args.quantum)
        table.add_row(
            str(n),
            scenes[n].name,
            f"{r['steps_s']:,.0f}",
            f"{r['batch']:.1f}",
            f"{r['points']:.0f}",
        )
    con.print(table)
    table2 = Table(title="Whole mission with the nearest-frontier explorer (camera off)")
    for col in ("robots", "scene", "robot-steps/s", "primitives", "wall s"):
        table2.add_column(col, justify="right")
    for n in args.teams:
        r = explorer_rate(scenes[n], n, args.quantum)
        table2.add_row(
            str(n),
            scenes[n].name,
            f"{r['steps_s']:,.0f}",
            str(r["primitives"]),
            f"{r['wall_s']:.1f}",
        )
    con.print(table2)
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        pipeline_rate(scenes.get(20, scene_for(20)), 20, args.seconds, args.quantum)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
        con.print(buf.getvalue())


if __name__ == "__main__":
    main()

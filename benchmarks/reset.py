"""Rescue-v0 ``reset()`` on fresh layouts, in parts: CPU ms per call.

Three figures per batch of fresh ``default`` layouts (seeds no batch used before), best of
``--repeats`` batches: the layout generation (``builtin_scene``), the world and sim build
with the first reset (``RescueSim.started(scene, 1, ...)``, or ``RescueSim(scene, 1, ...)``
then ``reset`` on a revision without it) on those layouts, and the
env's ``reset(seed=k)`` (which generates its own fresh layouts). A fourth: the range-noise
table's draw of 2^17 normals (``NoiseTable(seed, 2^17).upto(2^17)`` into one reused array,
about what a reset draws of the world's 2^18), per fresh seed. ``--baseline DIR`` runs the
same in a subprocess on the package in ``DIR`` (e.g. ``src/`` of another revision, through
``PYTHONPATH``), alternating with this checkout, so both see the same load. ``--where`` adds
where a fresh reset's time goes: CPU ms per ``reset(seed=k)`` of the env and of its parts
(the generator's kernels, the sim's build, first scans and start; timed by wrappers, so the
parts add up to the reset).

Run: ``.venv/bin/python benchmarks/reset.py [--batch 20] [--repeats 5] [--baseline DIR]
[--where]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np


def parts(batch: int, repeats: int, base: int) -> dict[str, float]:
    """Best-of-``repeats`` CPU ms per call of generation, sim build + reset, env reset."""
    from usarteam.envs.core import RescueSim
    from usarteam.envs.rescue import RescueEnv
    from usarteam.scene import builtin_scene
    from usarteam.world import WorldConfig
    from usarteam.world.sensors import NoiseTable

    builtin_scene("default", 10_000_000)  # compiles (or loads) the kernels
    env = RescueEnv("default")
    env.reset(seed=10_000_001)
    config = WorldConfig()
    noise_key = "noise table, 2^17 normals"
    best = {
        "env reset()": 1e9,
        "generation": 1e9,
        "world + sim + first reset": 1e9,
        noise_key: 1e9,
    }
    n_noise = 1 << 17
    noise_out = np.empty(n_noise, dtype=np.float32)
    NoiseTable(0, n_noise, out=noise_out).upto(n_noise)  # compiles (or loads) the kernel
    for rep in range(repeats):
        seeds = range(base + rep * 1000, base + rep * 1000 + batch)
        c0 = time.process_time()
        for k in seeds:
            env.reset(seed=k + 500)
        best["env reset()"] = min(best["env reset()"], (time.process_time() - c0) / batch)
        c0 = time.process_time()
        scenes = [builtin_scene("default", k) for k in seeds]
        best["generation"] = min(best["generation"], (time.process_time() - c0) / batch)
        c0 = time.process_time()
        for i, scene in enumerate(scenes):
            _started(RescueSim, scene, config, i)
        t = (time.process_time() - c0) / batch
        best["world + sim + first reset"] = min(best["world + sim + first reset"], t)
        c0 = time.process_time()
        for k in seeds:
            NoiseTable(k, n_noise, out=noise_out).upto(n_noise)
        best[noise_key] = min(best[noise_key], (time.process_time() - c0) / batch)
    return {k: v * 1e3 for k, v in best.items()}


def _started(sim_class: type, scene: object, config: object, seed: int) -> object:
    """A one-robot sim of ``scene`` after its first reset, as the env builds it: through
    ``RescueSim.started`` where the revision has it, else built, then reset."""
    started = getattr(sim_class, "started", None)
    if started is not None:
        return started(scene, 1, config, seed)
    sim = sim_class(scene, 1, config)
    sim.reset(seed)
    return sim


def where(batch: int, base: int) -> list[tuple[str, float]]:
    """CPU ms per fresh ``reset(seed=k)`` of ``Rescue-v0`` and of its parts: ``batch``
    resets on seeds no run used (after 40 on others, so the ray tables of most padded widths
    are built), the parts timed by wrappers round the generator's kernels, the env's scene
    and sim builders and the sim's steps; each "rest" row is its parent less its timed
    parts."""
    from usarteam.envs import base as env_base
    from usarteam.envs import core
    from usarteam.envs.rescue import RescueEnv
    from usarteam.scene import kernels
    from usarteam.world import sensors
    from usarteam.world import world as world_mod

    acc: dict[str, float] = {}

    def wrap(owner: object, name: str, label: str) -> None:
        func: Callable = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return func(*args, **kwargs)
            finally:
                acc[label] = acc.get(label, 0.0) + time.process_time() - t0

        setattr(owner, name, timed)

    env = RescueEnv("default")
    for k in range(40):  # kernels compiled or loaded before any is wrapped
        env.reset(seed=base + 900_000 + k)
    gen_kernels = ("generate_kernel", "reachable_kernel", "regions_kernel")
    for name in gen_kernels:
        if hasattr(kernels, name):  # regions_kernel: on revisions that have it
            wrap(kernels, name, f"generation: {name}")
    wrap(env_base.SimEnvCore, "_scene_for", "generation")
    wrap(core.RescueSim, "started", "sim: RescueSim.started")
    wrap(core.RescueSim, "_build", "sim: build (arrays, tag lookup; World.__init__)")
    wrap(world_mod.World, "__init__", "sim: World.__init__")
    wrap(world_mod.World, "_first_scans", "sim: the first scans")
    wrap(sensors.NoiseTable, "upto", "sim: the noise table drawn")
    wrap(core.RescueSim, "_start", "sim: classification, team map, plan, observation")
    acc.clear()
    t0 = time.process_time()
    for k in range(batch):
        env.reset(seed=base + k)
    total = time.process_time() - t0

    def ms(label: str) -> float:
        return acc.get(label, 0.0) / batch * 1e3

    present = [n for n in gen_kernels if hasattr(kernels, n)]
    gen_k = sum(ms(f"generation: {n}") for n in present)
    rows = [("env reset(), fresh layout", total / batch * 1e3)]
    rows += [(f"  generation: {n}", ms(f"generation: {n}")) for n in present]
    rows.append(
        ("  generation: the rest (layout draws, canvas, records, Scene)", ms("generation") - gen_k)
    )
    rows.append(("  sim: build, World.__init__", ms("sim: World.__init__")))
    rows.append(
        (
            "  sim: build, the rest",
            ms("sim: build (arrays, tag lookup; World.__init__)") - ms("sim: World.__init__"),
        )
    )
    rows.append(("  sim: first scans, the noise table drawn", ms("sim: the noise table drawn")))
    rows.append(
        (
            "  sim: first scans, the rest (rays, depth points)",
            ms("sim: the first scans") - ms("sim: the noise table drawn"),
        )
    )
    rows.append(
        (
            "  sim: terrain classes, team map, plan, observation",
            ms("sim: classification, team map, plan, observation"),
        )
    )
    sim_parts = (
        ms("sim: build (arrays, tag lookup; World.__init__)")
        + ms("sim: the first scans")
        + ms("sim: classification, team map, plan, observation")
    )
    rows.append(("  sim: the rest of RescueSim.started", ms("sim: RescueSim.started") - sim_parts))
    rows.append(
        (
            "  the env's own reset (seeding, caches, observation, info)",
            total / batch * 1e3 - ms("generation") - ms("sim: RescueSim.started"),
        )
    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=20, help="fresh layouts per batch")
    ap.add_argument("--repeats", type=int, default=5, help="batches (the best is shown)")
    ap.add_argument("--seed", type=int, default=2_000_000, help="first layout seed")
    ap.add_argument("--baseline", help="src/ directory of another revision to alternate with")
    ap.add_argument("--where", action="store_true", help="where a fresh reset's time goes")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.json:  # the baseline's subprocess
        print(json.dumps(parts(args.batch, args.repeats, args.seed)))
        return
    runs: dict[str, list[dict[str, float]]] = {"this checkout": []}
    if args.baseline:
        runs["baseline"] = []
    for rep in range(2):
        seed = args.seed + rep * 100_000
        for name in runs:
            env = dict(os.environ)
            if name == "baseline":
                env["PYTHONPATH"] = os.path.abspath(args.baseline)
            cmd = [sys.executable, __file__, "--json", "--batch", str(args.batch)]
            cmd += ["--repeats", str(args.repeats), "--seed", str(seed)]
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"fresh default layouts, CPU ms per call (best of {args.repeats} batches of")
    print(f"{args.batch}; two runs each, alternating; load average {load:.1f})")
    keys = list(runs["this checkout"][0])
    print(f"  {'':28s}" + "".join(f"{name:>22s}" for name in runs))
    for key in keys:
        cells = "".join(
            f"{' / '.join(f'{r[key]:.2f}' for r in results):>22s}" for results in runs.values()
        )
        print(f"  {key:28s}{cells}")
    if args.where:
        n_where = max(args.batch * args.repeats, 200)
        print(f"\nwhere a fresh reset goes (CPU ms per reset, {n_where} resets, timed parts)")
        rows = where(n_where, args.seed + 500_000)
        total = rows[0][1]
        for label, ms in rows:
            print(f"  {label:62s} {ms:6.3f}  {ms / total:4.0%}")


if __name__ == "__main__":
    main()

"""Cold and warm starts of the compiled kernels: import plus first calls, per process.

Each run is a fresh process with its own ``NUMBA_CACHE_DIR``: the first one (cold) compiles
every kernel the workload calls and writes the caches, the next ``--repeats`` (warm) load them.
The workload is the Gymnasium env and the batched env's fused step: ``usarteam/Rescue-v0``
``reset`` and 20 steps, then a ``BatchedRescue`` of 2 worlds x 3 robots, ``reset`` and 5
steps (the scene generator's, the world's, the classification's, the map's, the planner's and
the fused step's kernels); with ``--workload scene`` one ``builtin_scene("default")`` (the
generator's kernels alone). Printed per run: wall seconds of the imports and of the workload,
CPU seconds of the whole process, and how many kernel signatures were loaded from the cache
(hits) and compiled (misses).

``--baseline DIR`` does the same for the package in ``DIR`` (``src/`` of another revision,
through ``PYTHONPATH``), its warm runs alternating with this checkout's so both see the same
load; the cold runs go first, one after the other.

Run: ``.venv/bin/python benchmarks/kernel_cache.py [--repeats 5] [--baseline DIR]
[--workload env|scene]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time


def workload(kind: str = "env") -> dict[str, float]:
    """Import the envs and run the workload (``kind``: ``env`` or ``scene``); the figures of
    this process."""
    t0 = time.perf_counter()
    if kind == "scene":
        from usarteam.scene import builtin_scene

        t1 = time.perf_counter()
        builtin_scene("default", 3)
        return _figures(t0, t1, time.perf_counter())
    import gymnasium
    import numpy as np

    import usarteam.envs  # noqa: F401  (registers usarteam/Rescue-v0)
    from usarteam.envs.batched import BatchedRescue

    t1 = time.perf_counter()
    env = gymnasium.make("usarteam/Rescue-v0")
    env.reset(seed=1)
    for _ in range(20):
        env.step(env.action_space.sample())
    batch = BatchedRescue(2, "default", 3)
    batch.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        batch.step_arrays(rng.integers(0, 6, size=(2, 3)))
    return _figures(t0, t1, time.perf_counter())


def _figures(t0: float, t1: float, t2: float) -> dict[str, float]:
    hits = misses = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("usarteam"):
            continue
        for value in vars(module).values():
            func, stats = getattr(value, "py_func", None), getattr(value, "stats", None)
            if hasattr(stats, "cache_hits") and getattr(func, "__module__", None) == name:
                hits += sum(stats.cache_hits.values())
                misses += sum(stats.cache_misses.values())
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {
        "import_s": t1 - t0,
        "work_s": t2 - t1,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "hits": hits,
        "misses": misses,
    }


def run(src: str | None, cache_dir: str, kind: str = "env") -> dict[str, float]:
    """:func:`workload` ``kind`` in a fresh process on the package in ``src`` (this
    checkout's when ``None``) with ``NUMBA_CACHE_DIR=cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, USARTEAM_NUMBA="1")
    if src is not None:
        env["PYTHONPATH"] = os.path.abspath(src)
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--workload", kind],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="warm runs per package")
    ap.add_argument("--baseline", help="src/ directory of another revision")
    ap.add_argument(
        "--workload", choices=("env", "scene"), default="env", help="what each process runs"
    )
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(workload(args.workload)))
        return
    packages: dict[str, str | None] = {"this checkout": None}
    if args.baseline:
        packages = {"baseline": args.baseline, **packages}
    with tempfile.TemporaryDirectory(prefix="kernel_cache_") as tmp:
        dirs = {name: os.path.join(tmp, str(i)) for i, name in enumerate(packages)}
        rows: dict[str, list[dict[str, float]]] = {name: [] for name in packages}
        for name, src in packages.items():
            rows[name].append(run(src, dirs[name], args.workload))
        for _ in range(args.repeats):
            for name, src in packages.items():
                rows[name].append(run(src, dirs[name], args.workload))
    print(f"load average {os.getloadavg()[0]:.1f}; warm: median of {args.repeats} runs")
    print(f"{'package':<14} {'run':<5} {'import s':>9} {'work s':>8} {'CPU s':>7} {'hits':>5} "
          f"{'misses':>6}")  # fmt: skip
    for name, runs in rows.items():
        cold, warm = runs[0], runs[1:]
        med = {k: statistics.median(r[k] for r in warm) for k in cold}
        for label, r in (("cold", cold), ("warm", med)):
            print(
                f"{name:<14} {label:<5} {r['import_s']:>9.2f} {r['work_s']:>8.2f} "
                f"{r['cpu_s']:>7.2f} {r['hits']:>5.0f} {r['misses']:>6.0f}"
            )
    if args.baseline:
        b, t = rows["baseline"][1:], rows["this checkout"][1:]
        ratio = statistics.median(x["cpu_s"] for x in t) / statistics.median(x["cpu_s"] for x in b)
        print(f"warm CPU s, this checkout / baseline: {ratio:.3f}")


if __name__ == "__main__":
    main()

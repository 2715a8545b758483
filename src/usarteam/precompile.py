"""Compile the numba kernels ahead of their first use, in processes side by side.

numba compiles a kernel on its first call and caches the machine code on disk
(:mod:`usarteam.jit`). On a fresh checkout the first scene, env reset or mission therefore
spends one to two minutes of CPU compiling, one kernel after the other, in whichever process
gets there first; two processes that start at once (a study's server and a sweep, or the test
suite's two workers) both compile the same kernels. :func:`precompile` does that work up front,
split into :data:`JOBS` that share few kernels, each job in its own process, and leaves every
kernel in the on-disk cache: later processes load them (about 0.1 s each).

``usarteam compile`` runs it; ``make demo`` and ``make test`` run it first. With a warm cache it
only loads the kernels (a few seconds). Results do not depend on it: a kernel compiled here or
on first use is the same machine code.
"""

from __future__ import annotations

import multiprocessing
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from usarteam import jit

__all__ = ["JOBS", "JobResult", "precompile"]

# A small hand-made scenario (scenarios/small-handmade.yaml trimmed to four objects and two
# starts; the package does not ship that directory): the world job loads it instead of a
# generated layout, so that it never compiles the generator's kernels (the scene jobs' work).
_SCENARIO_YAML = """\
name: precompile
seed: 3
rows: 16
cols: 24
hall: {row0: 12, col0: 1, row1: 15, col1: 23}
subscenes:
  - {row0: 1, col0: 1, row1: 11, col1: 14}
  - {row0: 1, col0: 15, row1: 11, col1: 23}
doorways:
  - {row0: 11, col0: 5, row1: 12, col1: 7}
  - {row0: 11, col0: 18, row1: 12, col1: 20}
  - {row0: 4, col0: 14, row1: 6, col1: 15}
objects:
  - {kind: climbable_pile, row0: 2, col0: 3, row1: 5, col1: 7, height_m: 0.25}
  - {kind: non_climbable_pile, row0: 6, col0: 9, row1: 9, col1: 12, height_m: 1.0}
  - {kind: furniture, row0: 1, col0: 9, row1: 2, col1: 13, height_m: 0.7}
  - {kind: wall, row0: 8, col0: 2, row1: 9, col1: 6, height_m: 1.5}
victims:
  - {row: 5, col: 8, heading: N, covered_fraction: 0.0}
  - {row: 5, col: 20, heading: W, covered_fraction: 0.3}
distractors:
  - {row: 1, col: 2, kind: wood}
  - {row: 9, col: 16, kind: cardboard}
starts:
  - {row: 13, col: 11, heading: N}
  - {row: 13, col: 12, heading: N}
"""


def _scenes() -> None:
    """The generator of the built-in families without ridges (``generate_kernel``'s tree)."""
    from usarteam.scene.builtins import builtin_scene

    builtin_scene("default", 0)
    builtin_scene("study-5", 0)


def _ridged_scenes() -> None:
    """The generator's per-sub-scene path (the families with ridges and dead ends)."""
    from usarteam.scene.builtins import builtin_scene

    builtin_scene("cluttered-96", 0)


def _world() -> None:
    """The world, the envs (single, team, batched) and the missions, on a hand-made scene."""
    import numpy as np

    from usarteam.control.mission import MissionConfig
    from usarteam.envs import RescueEnv, RescueTeamEnv
    from usarteam.envs.batched import BatchedRescue
    from usarteam.experiments.trial import run_trial
    from usarteam.scene import load_scene

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "precompile.yaml"
        path.write_text(_SCENARIO_YAML)
        scene = load_scene(path)
        env = RescueEnv(str(path), render_mode="rgb_array")
        env.reset(seed=0)
        for _ in range(20):
            env.step(env.action_space.sample())
        env.render()
        team = RescueTeamEnv(str(path), n_robots=2)
        team.reset(seed=0)
        for _ in range(10):
            team.step({a: team.action_space(a).sample() for a in team.agents})
        batch = BatchedRescue(2, str(path), n_robots=2)
        batch.reset(seed=0)
        for _ in range(10):
            batch.step_arrays(np.zeros((2, 2), dtype=np.int64))
    config = MissionConfig(max_time_s=20.0)
    run_trial(scene, 2, "semi", 0, config=config)
    run_trial(scene, 2, "teleop", 0, config=config)


JOBS: dict[str, Callable[[], None]] = {
    "scenes": _scenes,
    "world": _world,
    "ridged-scenes": _ridged_scenes,
}
"""The jobs by name, the longest first from a cold cache (``usarteam compile`` prints each
job's CPU seconds)."""


@dataclass(frozen=True)
class JobResult:
    """One job's outcome."""

    name: str
    """The job's name (a key of :data:`JOBS`)."""
    cpu_s: float
    """CPU seconds the job's process spent on it (compiling, or loading cached kernels)."""
    error: str | None = None
    """What went wrong, in one line (``None``: the job ran)."""


def _run_job(name: str) -> JobResult:
    start = time.process_time()
    try:
        JOBS[name]()
    except Exception as exc:  # reported to the caller as one line, not raised in the pool
        return JobResult(name, time.process_time() - start, f"{type(exc).__name__}: {exc}")
    return JobResult(name, time.process_time() - start)


def precompile(
    jobs: Iterable[str] | None = None,
    *,
    workers: int = 2,
    on_done: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run ``jobs`` (default: all of :data:`JOBS`) in up to ``workers`` fresh processes.

    Args:
        jobs: Names of :data:`JOBS`, run in :data:`JOBS`' order (the longest first).
        workers: Processes at once (``1``: one after the other, still in a child process).
        on_done: Called with each job's result as it finishes.

    Returns:
        The results in the order the jobs finished (empty when numba is off:
        :func:`usarteam.jit.enabled`).

    Raises:
        ValueError: An unknown job name, or ``workers`` below 1.
    """
    names = list(JOBS) if jobs is None else list(dict.fromkeys(jobs))
    unknown = [n for n in names if n not in JOBS]
    if unknown:
        raise ValueError(f"unknown job {unknown[0]!r} (known: {', '.join(JOBS)})")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive int, got {workers!r}")
    if not jit.enabled():
        return []
    names = [n for n in JOBS if n in names]
    results: list[JobResult] = []
    # Fresh interpreters ("spawn"): a forked child would inherit the parent's compiled state.
    # A multiprocessing pool, so that an interrupt (Ctrl-C, SIGTERM turned into an exception)
    # ends the children at once instead of waiting for their compiles.
    pool = multiprocessing.get_context("spawn").Pool(min(workers, len(names)))
    try:
        for result in pool.imap_unordered(_run_job, names):
            results.append(result)
            if on_done is not None:
                on_done(result)
        pool.close()
    finally:
        pool.terminate()
        pool.join()
    return results

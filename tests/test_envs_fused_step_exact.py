"""``RescueSim.step_team``'s fused kernels (``command_step_kernel``, ``map_step_kernel``,
``tail_kernel``) give what ``command_many`` + ``advance`` give, with the kernels and under
``jit.numpy_only()`` (the numpy reference), bit for bit.

Whole missions to their end (an explorer that follows each robot's ``direction``, with random
actions and TAGs mixed in), bound to batch-like rows and unbound, with and without
``mask_known_obstacles``; the digest covers every observation, outcome row, coverage, the end
rule and the saved state. The fused step's fallback to the numpy distance map (scipy: costs
spread over too many buckets, or no frontier left) is run by lowering the kernel's bucket
limit to 0.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from test_envs_kernels_exact import _feed  # the digest feed the env kernels' test uses
from usarteam.envs import _kernels as kern
from usarteam.envs import core
from usarteam.envs.core import NO_DIRECTION, RescueSim
from usarteam.scene.builtins import builtin_scene
from usarteam.world import WorldConfig, jit
from usarteam.world.types import Primitive

pytestmark = pytest.mark.skipif(
    not jit.enabled(), reason="the kernels are off (numba missing or USARTEAM_NUMBA=0)"
)

_OUTCOME = {
    "reward": np.float64,
    "busy": bool,
    "primitive": np.int64,
    "collided": bool,
    "duration_s": np.float64,
    "new_cells": np.int64,
}


def _explorer_actions(sim: RescueSim, rng: np.random.Generator) -> np.ndarray:
    """Follow the plan's direction (ahead: FORWARD, left half: ROTATE_LEFT, right half:
    ROTATE_RIGHT, none: STANDBY); one action in five random (TAGs included)."""
    d = sim.stacked_observations()["direction"]
    acts = np.full(sim.n_robots, int(Primitive.STANDBY), dtype=np.int64)
    acts[d == 0] = int(Primitive.FORWARD)
    acts[(d >= 1) & (d <= 4)] = int(Primitive.ROTATE_LEFT)
    acts[(d >= 5) & (d < NO_DIRECTION)] = int(Primitive.ROTATE_RIGHT)
    noisy = rng.random(sim.n_robots) < 0.2
    acts[noisy] = rng.integers(0, len(Primitive), int(noisy.sum()))
    return acts


def _mission(step: str, *, bound: bool, mask: bool, scene_name: str) -> tuple[str, int, int]:
    """Digest of one mission to its end (or 1,500 steps), the steps taken and how many
    steps ran the fused kernels."""
    scene = builtin_scene(scene_name)
    sim = RescueSim(scene, 3, WorldConfig(), mask_known_obstacles=mask)
    if bound:
        obs = {k: np.zeros_like(v) for k, v in sim.stacked_observations().items()}
        out = {k: np.zeros(3, dtype=t) for k, t in _OUTCOME.items()}
        sim.bind(obs, out)
    sim.reset(11)
    h = hashlib.sha256()
    rng = np.random.default_rng(4)
    run: Callable[[np.ndarray], float]
    if step == "fused":
        run = sim.step_team
    else:

        def run(acts: np.ndarray) -> float:
            idle = sim.world.idle_robots()
            sim.command_many(idle, acts[idle])
            return sim.advance().time_s

    fused = 0
    t = 0
    for t in range(1500):
        before = sim._fused
        _feed(h, run(_explorer_actions(sim, rng)))
        fused += int(sim._fused is not None and before is not None)
        _feed(h, sim.stacked_observations())
        if bound:
            _feed(h, out)
        _feed(h, (sim.coverage(), sim.mission_over, sim.victims_found))
        if t % 100 == 0:
            _feed(h, sim.get_state())
        if sim.mission_over:
            break
    _feed(h, sim.get_state())
    return h.hexdigest(), t + 1, fused


@pytest.mark.parametrize(
    ("scene_name", "bound", "mask", "scipy"),
    [
        ("default", True, False, False),
        ("default", False, True, False),
        ("cluttered-96", True, True, False),
        ("default", True, False, True),
    ],
    ids=["default-bound", "default-unbound-mask", "cluttered-bound-mask", "scipy-fallback"],
)
def test_step_team_matches_command_many_and_advance_and_the_numpy_reference(
    scene_name: str, bound: bool, mask: bool, scipy: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    states: list[int] = []
    if scipy:  # every new plan takes the fallback (the kernel's Dijkstra gives up at once)
        monkeypatch.setattr(core, "DIJKSTRA_TABLES", (*core.DIJKSTRA_TABLES[:3], 0))
    step_kernel = kern.map_step_kernel

    def counted(*args: Any) -> tuple:
        out = step_kernel(*args)
        states.append(int(out[0]))
        return out

    monkeypatch.setattr(kern, "map_step_kernel", counted)
    kwargs = {"bound": bound, "mask": mask, "scene_name": scene_name}
    fused, steps, n_fused = _mission("fused", **kwargs)
    unfused, steps_u, _ = _mission("unfused", **kwargs)
    with jit.numpy_only():
        reference, steps_r, n_ref = _mission("fused", **kwargs)
    assert fused == unfused == reference
    assert steps == steps_u == steps_r
    assert n_fused >= steps - 2  # the fused kernels ran (all but the first steps)
    # The map step's kernel ran on every step, the first after the reset too (its map
    # version is the reset's mark_visited, not the plan's: the kernel compares the grids).
    assert len(states) == steps
    assert n_ref == 0  # and the reference did not
    assert steps < 1500  # the mission ended
    assert (2 in states) == scipy


def test_step_team_raises_what_command_many_raises() -> None:
    """A TAG facing off the grid: the fused command step starts nothing and raises the
    world's error, as ``command_many`` does."""
    from usarteam.scene.cells import HEADING_DELTAS

    errors = []
    for step in ("fused", "unfused"):
        sim = RescueSim(builtin_scene("default"), 2, WorldConfig())
        sim.reset(3)
        state = sim.get_state()
        north = int(np.flatnonzero((HEADING_DELTAS[:, 0] == -1) & (HEADING_DELTAS[:, 1] == 0))[0])
        state["world"]["rows"] = np.array([0, *state["world"]["rows"][1:]])
        state["world"]["headings"] = np.array([north, *state["world"]["headings"][1:]])
        sim.set_state(state)
        acts = np.array([int(Primitive.TAG), int(Primitive.STANDBY)], dtype=np.int64)
        with pytest.raises(ValueError, match="off the") as err:
            if step == "fused":
                sim.step_team(acts)
            else:
                idle = sim.world.idle_robots()
                sim.command_many(idle, acts[idle])
        errors.append(str(err.value))
        assert sim.world.busy_robots().size == 0  # nothing was started
    assert errors[0] == errors[1]


def test_a_map_call_between_steps_keeps_the_fused_step_exact(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A ``TeamMap`` call between two steps (here ``mark_visited`` on a random cell every
    seventh step) leaves the plan's map version behind the map's, as a reset does: the fused
    step still runs and gives what ``command_many`` + ``advance`` and the numpy reference give."""
    step_kernel = kern.map_step_kernel
    calls = [0]

    def counted(*args: Any) -> tuple:
        calls[0] += 1
        return step_kernel(*args)

    monkeypatch.setattr(kern, "map_step_kernel", counted)

    def mission(fused: bool) -> tuple[str, int]:
        sim = RescueSim(builtin_scene("default"), 3, WorldConfig())
        sim.reset(11)
        h = hashlib.sha256()
        rng, poke = np.random.default_rng(4), np.random.default_rng(9)
        rows, cols = sim.scene.shape
        t = 0
        for t in range(300):
            if t % 7 == 3:
                cell = (np.array([poke.integers(rows)]), np.array([poke.integers(cols)]))
                sim.team_map.mark_visited(np.array([0]), *cell)
            acts = _explorer_actions(sim, rng)
            if fused:
                _feed(h, sim.step_team(acts))
            else:
                idle = sim.world.idle_robots()
                sim.command_many(idle, acts[idle])
                _feed(h, sim.advance().time_s)
            _feed(h, sim.stacked_observations())
            _feed(h, (sim.coverage(), sim.mission_over, sim.victims_found))
            if sim.mission_over:
                break
        _feed(h, sim.get_state())
        return h.hexdigest(), t + 1

    fused, steps = mission(True)
    assert calls[0] == steps
    assert mission(False) == (fused, steps)
    with jit.numpy_only():
        assert mission(True) == (fused, steps)

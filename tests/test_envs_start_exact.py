"""A reset's fused start (``RescueSim._start_fused``: ``start_kernel`` after the terrain
classification) leaves the sim exactly as the step-by-step start does (``_ingest``,
``TeamMap.mark_visited``, ``_observe``), bit for bit: observations, the team map's grids and
counters, the plan's arrays and versions, the coverage; and the missions stepped on from
both agree. The fallback to the numpy distance map (scipy) is run by lowering the Dijkstra
kernel's bucket limit to 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from usarteam.envs import core
from usarteam.envs.core import RescueSim
from usarteam.scene.builtins import builtin_scene
from usarteam.world import WorldConfig, jit

pytestmark = pytest.mark.skipif(not jit.enabled(), reason="the numba kernels are off")


def _state(sim: RescueSim) -> dict[str, Any]:
    """Everything a start writes, as plain copies."""
    tm = sim.team_map
    out: dict[str, Any] = {f"obs.{k}": v.copy() for k, v in sim._obs.items()}
    for name in ("merged", "visited", "votes", "robot_cls", "candidate_conf", "tagged"):
        out[f"map.{name}"] = np.array(getattr(tm, name))
    for name in (
        "_dist",
        "_frontier",
        "_passable",
        "_raw_frontier",
        "_plan_copy",
        "_new_cells",
        "_cost",
        "_traversable",
        "_faced",
    ):
        out[name] = np.array(getattr(sim, name))
    out["scalars"] = (
        tm.version,
        tm._n_updates,
        sim._plan_valid,
        sim._plan_map_version,
        sim._plan_version,
        sim._reachable,
        sim._coverage,
        sim.coverage(),
        len(sim.last_terrain),
    )
    return out


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].dtype == b[key].dtype, key
            assert np.array_equal(a[key], b[key]), key
        else:
            assert a[key] == b[key], key


def _step_by_step(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(RescueSim, "_start_fused", lambda self, first: False)


@pytest.mark.parametrize("n_robots", [1, 3])
@pytest.mark.parametrize("fallback", [False, True])
def test_fused_start_equals_step_by_step(
    monkeypatch: pytest.MonkeyPatch, n_robots: int, fallback: bool
) -> None:
    if fallback:
        half, d_row, d_col, _ = core.DIJKSTRA_TABLES
        monkeypatch.setattr(core, "DIJKSTRA_TABLES", (half, d_row, d_col, 0))
    calls = {"start_kernel": 0, "distance_map": 0}

    def counted(name: str, func: Any) -> Any:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            calls[name] += 1
            return func(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(core.kern, "start_kernel", counted("start_kernel", core.kern.start_kernel))
    monkeypatch.setattr(core, "distance_map", counted("distance_map", core.distance_map))
    config = WorldConfig()
    for k in range(6):
        scene = builtin_scene("default", 41_000 + k)
        fused = RescueSim.started(scene, n_robots, config, k)
        with monkeypatch.context() as m:
            _step_by_step(m)
            plain = RescueSim.started(scene, n_robots, config, k)
        _assert_same(_state(fused), _state(plain))
        # A second mission on the same sims (RescueSim.reset), after a few steps.
        rng = np.random.default_rng(k)
        for _ in range(15):
            actions = rng.integers(0, 6, n_robots)
            fused.step_team(actions)
            plain.step_team(actions)
        _assert_same(_state(fused), _state(plain))
        fused.reset(k + 100)
        with monkeypatch.context() as m:
            _step_by_step(m)
            plain.reset(k + 100)
        _assert_same(_state(fused), _state(plain))
    assert calls["start_kernel"] == 12  # the fused sims' two starts each, not the others'
    if fallback:
        assert calls["distance_map"] >= 24  # both sims' starts finished in numpy

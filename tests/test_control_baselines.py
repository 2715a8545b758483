"""The autonomous baselines: direction-based reactive, coordinated (Burgard), nearest-frontier."""

from __future__ import annotations

import ast
import inspect
import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from usarteam.control import coordinated, direction, frontier
from usarteam.control.base import Command, TeamController, TeamView
from usarteam.control.coordinated import (
    CoordinatedConfig,
    CoordinatedExplorer,
    assign_targets,
    robot_distances,
    trace_path,
)
from usarteam.control.direction import DirectionConfig, DirectionExplorer, sector_utilities
from usarteam.control.frontier import FrontierConfig, NearestFrontierExplorer
from usarteam.control.mission import run_mission
from usarteam.experiments.metrics import coverage_pct
from usarteam.experiments.trial import MODES, make_controller
from usarteam.mapping import TeamMap
from usarteam.mapping.grid import distance_map
from usarteam.perception.terrain import TerrainObservation
from usarteam.scene import HEADING_DELTAS, CellClass, generate_scene
from usarteam.world.types import Primitive


@pytest.fixture(scope="module")
def simple_scene():
    """One small, lightly cluttered sub-scene: every explorer should cover it."""
    return generate_scene(60, 1, (0.20, 0.30), (1, 1), 4)


# --------------------------------------------------------------------------- missions


@pytest.mark.parametrize("mode", ["direction", "coordinated"])
def test_baseline_covers_a_simple_scene(simple_scene, mode) -> None:
    controller, operator = make_controller(mode)
    assert operator is None and controller.name == mode
    out = run_mission(simple_scene, 2, controller, seed=1)
    assert out.ended_by == "controller"
    assert coverage_pct(simple_scene, out.team_map.merged) >= 90.0


@pytest.mark.parametrize("cls", [DirectionExplorer, CoordinatedExplorer])
def test_same_seed_same_mission(simple_scene, cls) -> None:
    a = run_mission(simple_scene, 3, cls(), seed=5)
    b = run_mission(simple_scene, 3, cls(), seed=5)
    assert a.primitives == b.primitives and a.trails == b.trails
    assert a.team_map.digest() == b.team_map.digest() and a.world.time_s == b.world.time_s
    assert a.world.tags == b.world.tags


def test_modes_are_registered() -> None:
    assert {"direction", "coordinated", "frontier", "semi"} <= set(MODES)
    assert isinstance(make_controller("direction")[0], DirectionExplorer)
    assert isinstance(make_controller("coordinated")[0], CoordinatedExplorer)


# --------------------------------------------------------------------------- no ground truth


class _Sanitised(TeamController):
    """Passes the wrapped controller fresh TeamViews that hold only what a TeamView declares:
    copies of the poses, the team map and a camera function with no way back to the world."""

    def __init__(self, inner: TeamController) -> None:
        self.inner = inner
        self.name = inner.name

    @staticmethod
    def _clean(view: TeamView) -> TeamView:
        render = view.camera

        def camera(i: int):
            return render(i)

        return TeamView(
            float(view.time_s),
            view.rows.copy(),
            view.cols.copy(),
            view.headings.copy(),
            view.team_map,
            camera,
            view.cell_size_m,
        )

    def reset(self, view, rng):
        self.inner.reset(self._clean(view), rng)

    def act(self, robot, view):
        return self.inner.act(robot, self._clean(view))

    def observe(self, result, terrain, view):
        self.inner.observe(result, terrain, self._clean(view))

    def finished(self, view):
        return self.inner.finished(self._clean(view))


@pytest.mark.parametrize("cls", [DirectionExplorer, CoordinatedExplorer, NearestFrontierExplorer])
def test_decisions_come_from_the_team_view_only(simple_scene, cls) -> None:
    plain = run_mission(simple_scene, 2, cls(), seed=2)
    clean = run_mission(simple_scene, 2, _Sanitised(cls()), seed=2)
    assert plain.trails == clean.trails and plain.world.tags == clean.world.tags


@pytest.mark.parametrize("module", [direction, coordinated, frontier])
def test_baselines_import_nothing_of_the_scene_or_world_but_enums_and_types(module) -> None:
    tree = ast.parse(inspect.getsource(module))
    allowed = {
        "usarteam.scene.cells",
        "usarteam.world.types",
        "usarteam.perception.terrain",
        "usarteam.perception.victims",
        "usarteam.mapping.grid",
        "usarteam.control.base",
        "usarteam.control.features",
        "usarteam.control.frontier",
    }
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("usarteam"):
            assert node.module in allowed, f"{module.__name__} imports {node.module}"
        if isinstance(node, ast.Attribute):
            assert node.attr not in {"scene", "accessible", "terrain_truth", "__self__"}


def test_direction_explorer_plans_no_paths() -> None:
    tree = ast.parse(inspect.getsource(direction))
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    for alias in (a for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names):
        names.add(alias.name)
    planners = {"distance_map", "next_step_towards", "next_steps_towards", "dijkstra"}
    assert not names & planners


# --------------------------------------------------------------------------- hand-made map

# '?' unknown, '.' open, 'c' climbable, '#' non-climbable; 'R' the robot (open), facing north.
# The robot stands at the top of a dead end (a U open to the south). Both frontier cells
# (row 3, cols 1 and 9: known floor next to the unknown room above) lie north-east and
# north-west of it, behind the dead end's walls: the way there first leads south, away from
# them, then round along row 7 and up a side corridor.
TRAP_MAP = """
###########
#?????????#
#?????????#
#.#######.#
#.#######.#
#.###R###.#
#.###.###.#
#.........#
###########
"""

# The same room without the dead end: the frontier is in plain sight.
OPEN_MAP = """
###########
#?????????#
#?????????#
#.#######.#
#.........#
#....R....#
#.........#
#.........#
###########
"""

_CLS = {"?": CellClass.UNKNOWN, ".": CellClass.OPEN, "R": CellClass.OPEN}
_CLS.update({"c": CellClass.CLIMBABLE, "#": CellClass.NON_CLIMBABLE})


def _hand_made(text: str) -> tuple[TeamMap, np.ndarray, tuple[int, int]]:
    lines = [line for line in text.strip().splitlines()]
    grid = np.array([[_CLS[ch] for ch in line] for line in lines], dtype=np.uint8)
    start = next((r, c) for r, line in enumerate(lines) for c, ch in enumerate(line) if ch == "R")
    tm = TeamMap(grid.shape, 1)
    rr, cc = np.nonzero(grid != CellClass.UNKNOWN)
    m = rr.size
    tm.update(
        TerrainObservation(
            np.zeros(m, np.int32),
            rr.astype(np.int32),
            cc.astype(np.int32),
            grid[rr, cc].astype(np.uint8),
            np.full(m, 25, np.int32),
            np.zeros(m, np.float32),
            np.zeros(m, np.float32),
            np.zeros(m, np.float32),
        )
    )
    tm.mark_visited(np.array([0]), np.array([start[0]]), np.array([start[1]]))
    return tm, grid, start


def _drive(controller: TeamController, text: str, decisions: int = 200) -> dict:
    """A one-robot kinematic loop on a static hand-made map (no sensing: the map never
    changes except the visited cells). Stops when the robot stands on a frontier cell."""
    tm, grid, (r, c) = _hand_made(text)
    frontier = tm.frontiers() & ~tm.visited_any
    h = 2  # north
    t = 0.0

    def view() -> TeamView:
        def no_camera(i: int):
            raise AssertionError("the camera is off in this test")

        return TeamView(t, np.array([r]), np.array([c]), np.array([h]), tm, no_camera)

    controller.reset(view(), np.random.default_rng(0))
    for k in range(decisions):
        if frontier[r, c]:
            return {"reached": True, "decisions": k, "finished": False}
        if controller.finished(view()):
            return {"reached": False, "decisions": k, "finished": True}
        cmd: Command = controller.act(0, view())
        if cmd.primitive == Primitive.ROTATE_LEFT:
            h = (h + 1) % 8
        elif cmd.primitive == Primitive.ROTATE_RIGHT:
            h = (h - 1) % 8
        elif cmd.primitive in (Primitive.FORWARD, Primitive.BACKWARD):
            dr, dc = HEADING_DELTAS[h if cmd.primitive == Primitive.FORWARD else (h + 4) % 8]
            nr, nc = r + int(dr), c + int(dc)
            free = {CellClass.OPEN, CellClass.CLIMBABLE}
            corner_ok = dr == 0 or dc == 0 or grid[r, nc] in free or grid[nr, c] in free
            if grid[nr, nc] in free and corner_ok:
                r, c = nr, nc
                tm.mark_visited(np.array([0]), np.array([r]), np.array([c]))
        t += 1.0
        controller.observe(SimpleNamespace(robots=np.array([0])), None, view())
    return {"reached": False, "decisions": decisions, "finished": False}


def test_direction_explorer_is_trapped_where_nearest_frontier_is_not() -> None:
    nf = _drive(NearestFrontierExplorer(FrontierConfig(identify_victims=False)), TRAP_MAP)
    assert nf["reached"] and nf["decisions"] < 40  # it plans the way round
    co = _drive(CoordinatedExplorer(CoordinatedConfig(identify_victims=False)), TRAP_MAP)
    assert co["reached"]
    explorer = DirectionExplorer(DirectionConfig(identify_victims=False))
    dr = _drive(explorer, TRAP_MAP)
    # Both frontier directions (NE, NW) have no free neighbour within 90 deg: trapped, and
    # with the map unchanged the mission is over for it.
    assert not dr["reached"] and dr["finished"]
    assert explorer.trapped[0] and explorer.trap_events >= 1


def test_direction_explorer_reaches_a_frontier_in_plain_sight() -> None:
    dr = _drive(DirectionExplorer(DirectionConfig(identify_victims=False)), OPEN_MAP)
    assert dr["reached"] and dr["decisions"] < 20


def test_sector_utilities_follow_the_bearings() -> None:
    f = np.zeros((9, 9), dtype=bool)
    f[4, 8] = True  # due east, 4 cells
    f[0, 4] = True  # due north, 4 cells
    f[0, 0] = True  # north-west, 5.66 cells
    u = sector_utilities(f, 4, 4)
    assert u[0] == pytest.approx(1 / 5) and u[2] == pytest.approx(1 / 5)
    assert u[3] == pytest.approx(1 / (1 + np.hypot(4, 4)))
    assert u[[1, 4, 5, 6, 7]].sum() == 0


# --------------------------------------------------------------------------- Burgard assignment


def test_assignment_spreads_robots_over_distant_targets() -> None:
    # Two robots side by side, two targets 1 cell apart on the left, one far on the right.
    targets = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 20.0]])
    cost = np.array([[0.10, 0.12, 0.9], [0.11, 0.13, 0.8]])
    # Robot 0 takes target 0 (1 - 0.10 is the best score). Target 1 loses P(1) = 1 - 1/6 of
    # its utility: robot 1 scores 1/6 - 0.13 = 0.037 there, 1 - 0.8 = 0.2 on the far target.
    assert assign_targets(cost, targets, beta=1.0, range_cells=6.0).tolist() == [0, 2]
    # Nearest-frontier would send both left; when the far target costs almost everything
    # (1 - 0.99 = 0.01 < 0.037), robot 1 does take the near one.
    cost[1, 2] = 0.99
    assert assign_targets(cost, targets, beta=1.0, range_cells=6.0).tolist() == [0, 1]
    # With beta = 0 only the utilities count: the far, untouched target.
    assert assign_targets(cost, targets, beta=0.0, range_cells=6.0).tolist() == [0, 2]
    # An unreachable robot gets no target.
    cost2 = np.array([[0.1, 0.2, 0.3], [np.inf, np.inf, np.inf]])
    assert assign_targets(cost2, targets, 1.0, 6.0).tolist() == [0, -1]


def test_one_robot_coordinated_goes_to_the_nearest_frontier() -> None:
    cost = np.array([[0.5, 0.2, 0.9]])
    targets = np.array([[0.0, 0.0], [5.0, 5.0], [9.0, 9.0]])
    assert assign_targets(cost, targets, 1.0, 6.0).tolist() == [1]


def test_bad_configs_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="beta"):
        CoordinatedConfig(beta=-1.0)
    with pytest.raises(ValueError, match="max_deviation_deg"):
        DirectionConfig(max_deviation_deg=60.0)
    with pytest.raises(ValueError, match="trap_patience"):
        DirectionConfig(trap_patience=0)


def test_robot_distances_match_the_mapping_distance_map() -> None:
    rng = np.random.default_rng(7)
    passable = rng.random((12, 15)) < 0.7
    cost = np.where(rng.random((12, 15)) < 0.3, 2.0, 1.0)
    rows, cols = np.nonzero(passable)
    pick = rng.choice(rows.size, size=3, replace=False)
    got = robot_distances(passable, cost, rows[pick], cols[pick])
    for k, i in enumerate(pick):
        src = np.array([[rows[i], cols[i]]])
        want = distance_map(src, passable, cost)
        assert np.allclose(np.nan_to_num(got[k], posinf=-1), np.nan_to_num(want, posinf=-1))
        # A traced path is a chain of 8-neighbour steps that ends on the target.
        reach = np.argwhere(np.isfinite(want))
        target = tuple(int(v) for v in reach[-1])
        path = trace_path(got[k], passable, (int(rows[i]), int(cols[i])), target)
        if target != (rows[i], cols[i]):
            assert path[-1] == target
            steps = [(int(rows[i]), int(cols[i])), *path]
            for a, b in itertools.pairwise(steps):
                assert max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 and passable[b]

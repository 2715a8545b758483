"""World kinematics: durations, collisions, the event clock, determinism and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers_world import make_scene, walled_scene
from usarteam.scene.cells import HEADING_ANGLES_RAD, CellClass, Heading
from usarteam.world import (
    DepthSensorConfig,
    NoRobotBusyError,
    Primitive,
    RobotBusyError,
    World,
    WorldConfig,
)


def open_world(n: int = 1, starts=((5, 5, 0),), **kw) -> World:
    scene = walled_scene(12, 12, starts=starts, **kw)
    return World(scene, n, seed=0)


def test_turn_and_straight_durations() -> None:
    w = open_world()
    assert w.duration_s(0, Primitive.ROTATE_LEFT) == pytest.approx(0.5)
    assert w.duration_s(0, Primitive.ROTATE_RIGHT) == pytest.approx(0.5)
    # 0.5 m cell at 0.5 m/s.
    assert w.duration_s(0, Primitive.FORWARD) == pytest.approx(1.0)
    assert w.duration_s(0, Primitive.BACKWARD) == pytest.approx(1.0)
    assert w.duration_s(0, Primitive.TAG) == pytest.approx(1.0)
    assert w.duration_s(0, Primitive.STANDBY) == pytest.approx(1.0)


def test_diagonal_move_is_sqrt2_longer_rounded_to_quantum() -> None:
    w = open_world(starts=((5, 5, int(Heading.NE)),))
    assert w.duration_s(0, Primitive.FORWARD) == pytest.approx(1.5)  # 1.414 -> 6 x 0.25 s
    fine = World(w.scene, 1, WorldConfig(time_quantum_s=0.05), seed=0)
    assert fine.duration_s(0, Primitive.FORWARD) == pytest.approx(1.4)  # 28 x 0.05 s
    cfg = WorldConfig(time_quantum_s=0.001)
    w2 = World(w.scene, 1, cfg, seed=0)
    assert w2.duration_s(0, Primitive.FORWARD) == pytest.approx(math.sqrt(2), abs=1e-3)


def test_climbable_target_is_slower() -> None:
    # A 0.2 m high flat box: climbable (above the open step, below the climb limits).
    w = open_world(boxes=[(5, 6, 6, 7, 0.2)])
    assert w.scene.terrain[5, 6] == CellClass.CLIMBABLE
    assert w.duration_s(0, Primitive.FORWARD) == pytest.approx(2.0)  # 0.5 speed factor
    w.command(0, Primitive.FORWARD)
    step = w.advance()
    assert step.time_s == pytest.approx(2.0)
    assert not step.collided[0]
    assert (w.rows[0], w.cols[0]) == (5, 6)
    # Diagonal climb: 0.5 m x sqrt(2) / 0.25 m/s = 2.83 s -> 2.75 s (11 quanta of 0.25 s).
    wd = open_world(starts=((6, 5, int(Heading.NE)),), boxes=[(5, 6, 6, 7, 0.2)])
    assert wd.duration_s(0, Primitive.FORWARD) == pytest.approx(2.75)


def test_move_into_non_climbable_collides_and_stays() -> None:
    w = open_world(boxes=[(5, 6, 6, 7, 1.0)])
    assert w.scene.terrain[5, 6] == CellClass.NON_CLIMBABLE
    duration = w.command(0, Primitive.FORWARD)
    assert duration == pytest.approx(1.0)  # the attempt costs a full move
    step = w.advance()
    assert step.collided.tolist() == [True]
    assert (w.rows[0], w.cols[0]) == (5, 5)
    assert w.collisions[0] == 1 and w.env_collisions[0] == 1 and w.robot_collisions[0] == 0
    # Backward is free.
    w.command(0, Primitive.BACKWARD)
    step = w.advance()
    assert not step.collided[0]
    assert (w.rows[0], w.cols[0]) == (5, 4)
    assert w.collisions[0] == 1


def test_move_off_the_grid_collides() -> None:
    scene = make_scene(4, 4, starts=[(0, 0, int(Heading.N))])
    w = World(scene, 1, seed=0)
    w.command(0, Primitive.FORWARD)
    assert w.advance().collided[0]
    assert (w.rows[0], w.cols[0]) == (0, 0)
    assert w.env_collisions[0] == 1


def test_diagonal_corner_cutting_between_two_blocked_cells() -> None:
    # Robot at (5, 5) heading NE to (4, 6); (4, 5) and (5, 6) are walls.
    w = open_world(starts=((5, 5, int(Heading.NE)),), boxes=[(4, 5, 5, 6, 1.0), (5, 6, 6, 7, 1.0)])
    assert w.scene.terrain[4, 6] == CellClass.OPEN
    w.command(0, Primitive.FORWARD)
    assert w.advance().collided[0]
    assert (w.rows[0], w.cols[0]) == (5, 5)
    # With only one of the two cells blocked the diagonal is allowed.
    w1 = open_world(starts=((5, 5, int(Heading.NE)),), boxes=[(4, 5, 5, 6, 1.0)])
    w1.command(0, Primitive.FORWARD)
    assert not w1.advance().collided[0]
    assert (w1.rows[0], w1.cols[0]) == (4, 6)


def test_robot_robot_collision_counts_and_stays() -> None:
    w = open_world(n=2, starts=((5, 5, 0), (5, 6, 0)))
    w.command(0, Primitive.FORWARD)
    step = w.advance()
    assert step.robots.tolist() == [0] and step.collided.tolist() == [True]
    assert (w.rows[0], w.cols[0]) == (5, 5)
    assert w.robot_collisions.tolist() == [1, 0]
    assert w.env_collisions.tolist() == [0, 0]
    assert w.collisions.tolist() == [1, 0]


def test_same_batch_moves_use_positions_of_earlier_robots() -> None:
    # Robots 0 and 1 both move into (5, 6) and finish at the same tick: 0 wins (lower id).
    w = open_world(n=2, starts=((5, 5, int(Heading.E)), (5, 7, int(Heading.W))))
    w.command(0, Primitive.FORWARD)
    w.command(1, Primitive.FORWARD)
    step = w.advance()
    assert step.robots.tolist() == [0, 1]
    assert step.collided.tolist() == [False, True]
    assert (w.rows[0], w.cols[0]) == (5, 6) and (w.rows[1], w.cols[1]) == (5, 7)
    # A robot can follow one that has just left, in the same batch.
    w2 = open_world(n=2, starts=((5, 5, int(Heading.E)), (5, 6, int(Heading.E))))
    w2.command(0, Primitive.FORWARD)
    w2.command(1, Primitive.FORWARD)
    step = w2.advance()
    # Robot 0 is applied first: robot 1 still stands in (5, 6), so robot 0 collides.
    assert step.collided.tolist() == [True, False]
    assert (w2.cols[0], w2.cols[1]) == (5, 7)


def test_rotations_change_heading() -> None:
    w = open_world(starts=((5, 5, 0),))
    w.command(0, Primitive.ROTATE_LEFT)
    w.advance()
    assert w.headings[0] == 1
    w.command(0, Primitive.ROTATE_RIGHT)
    w.advance()
    w.command(0, Primitive.ROTATE_RIGHT)
    w.advance()
    assert w.headings[0] == 7
    assert w.time_s == pytest.approx(1.5)


def test_concurrency_completion_order_and_monotone_clock() -> None:
    w = open_world(n=2, starts=((3, 3, 0), (8, 8, 2)))
    assert w.command(0, Primitive.FORWARD) == pytest.approx(1.0)
    assert w.command(1, Primitive.ROTATE_LEFT) == pytest.approx(0.5)
    first = w.advance()
    assert first.robots.tolist() == [1] and first.time_s == pytest.approx(0.5)
    assert w.idle_robots().tolist() == [1]
    assert w.busy_robots().tolist() == [0]
    w.command(1, Primitive.STANDBY)  # ends at 1.5 s
    second = w.advance()
    assert second.robots.tolist() == [0] and second.time_s == pytest.approx(1.0)
    third = w.advance()
    assert third.robots.tolist() == [1] and third.time_s == pytest.approx(1.5)
    assert w.busy_until_s.tolist() == pytest.approx([1.0, 1.5])


def test_tag_records_target_and_time() -> None:
    w = open_world(starts=((5, 5, int(Heading.N)),))
    w.command(0, Primitive.TAG)
    w.advance()
    w.command(0, Primitive.TAG, target=(2, 3))
    w.advance()
    assert [(t.robot, t.row, t.col) for t in w.tags] == [(0, 4, 5), (0, 2, 3)]
    assert [t.time_s for t in w.tags] == pytest.approx([1.0, 2.0])
    assert (w.rows[0], w.cols[0]) == (5, 5)


def test_ins_pose_exact_by_default_and_noisy_when_configured() -> None:
    w = open_world(starts=((5, 7, int(Heading.N)),))
    x, y, a = w.ins_pose(0)
    assert (x, y) == pytest.approx((3.75, 2.75))
    assert a == pytest.approx(HEADING_ANGLES_RAD[2])
    noisy = World(w.scene, 1, WorldConfig(ins_xy_noise_m=0.05, ins_heading_noise_rad=0.02), seed=1)
    noisy.reset()
    readings = []
    for _ in range(200):
        # One reading per scan: stable between completions, fresh after each.
        assert noisy.ins_pose(0) == noisy.ins_pose(0)
        readings.append(noisy.ins_pose(0))
        noisy.command(0, Primitive.STANDBY)
        noisy.advance()
    arr = np.array(readings)
    assert arr[:, 0].mean() == pytest.approx(3.75, abs=0.02)
    assert 0.03 < arr[:, 0].std() < 0.07
    assert 0.01 < arr[:, 2].std() < 0.03


def run_script(world: World, seed: int, n_steps: int) -> tuple[list, list]:
    """Random primitives on idle robots; returns trajectory and per-step scan digests."""
    rng = np.random.default_rng(seed)
    traj, scans = [], []
    start = world.reset(seed=seed)
    scans.append(start.scan.points_m.copy())
    done = 0
    while done < n_steps:
        for r in world.idle_robots():
            world.command(int(r), int(rng.integers(0, 6)))
        step = world.advance()
        done += len(step.robots)
        traj.append(
            (
                step.time_s,
                step.robots.tolist(),
                step.collided.tolist(),
                world.rows.tolist(),
                world.cols.tolist(),
                world.headings.tolist(),
            )
        )
        scans.append(step.scan.points_m.copy())
    return traj, scans


def test_determinism_same_seed_identical_different_seed_differs() -> None:
    scene = walled_scene(
        16,
        16,
        starts=[(3, 3, 0), (3, 6, 2), (8, 8, 4), (12, 4, 6)],
        boxes=[(6, 6, 8, 7, 1.0), (10, 10, 12, 12, 0.2)],
    )
    a = run_script(World(scene, 4, seed=0), 7, 200)
    b = run_script(World(scene, 4, seed=99), 7, 200)  # reset(seed=7) re-seeds both
    assert a[0] == b[0]
    assert all(np.array_equal(p, q) for p, q in zip(a[1], b[1], strict=True))
    c = run_script(World(scene, 4, seed=0), 8, 200)
    assert a[0] != c[0]
    # Re-seeding reproduces the noise; another seed gives the same points with other noise.
    w = World(scene, 4, seed=0)
    e7 = w.reset(seed=7).scan.points_m
    e8 = w.reset(seed=8).scan.points_m
    assert np.array_equal(a[1][0], e7)
    assert e7.shape == e8.shape and not np.array_equal(e7, e8)
    assert np.abs(e7 - e8).max() < 0.1


def test_event_log_and_step_counter() -> None:
    scene = walled_scene(12, 12, starts=[(5, 5, 0)])
    w = World(scene, 1, WorldConfig(record_events=True), seed=0)
    w.command(0, Primitive.FORWARD)
    w.advance()
    w.command(0, Primitive.ROTATE_LEFT)
    w.advance()
    assert w.n_steps == 2
    assert w.events == [
        (1.0, 0, int(Primitive.FORWARD), False, 5, 6, 0),
        (1.5, 0, int(Primitive.ROTATE_LEFT), False, 5, 6, 1),
    ]


def test_reset_restores_start_state() -> None:
    w = open_world(n=2, starts=((3, 3, 0), (8, 8, 2)))
    w.command(0, Primitive.FORWARD)
    w.command(1, Primitive.TAG)
    w.advance()
    first = w.reset()
    assert w.time_s == 0.0
    assert w.rows.tolist() == [3, 8] and w.cols.tolist() == [3, 8]
    assert w.idle_robots().tolist() == [0, 1]
    assert w.tags == [] and w.collisions.tolist() == [0, 0]
    assert first.robots.tolist() == [0, 1]
    assert first.primitives.tolist() == [-1, -1]
    assert first.scan.counts is not None and (first.scan.counts > 100).all()


def test_errors_name_the_value() -> None:
    w = open_world(n=2, starts=((5, 5, 0), (8, 8, 0)))
    w.command(0, Primitive.FORWARD)
    with pytest.raises(RobotBusyError, match="robot 0 is busy with FORWARD"):
        w.command(0, Primitive.ROTATE_LEFT)
    with pytest.raises(ValueError, match="got 9"):
        w.command(1, 9)
    with pytest.raises(ValueError, match="got 'forward'"):
        w.command(1, "forward")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="robot id 5 is out of range"):
        w.command(5, Primitive.FORWARD)
    with pytest.raises(ValueError, match="target is only for TAG"):
        w.command(1, Primitive.FORWARD, target=(1, 1))
    with pytest.raises(ValueError, match=r"TAG target \(40, 1\)"):
        w.command(1, Primitive.TAG, target=(40, 1))
    w.advance()
    with pytest.raises(NoRobotBusyError, match="no robot busy"):
        w.advance()
    with pytest.raises(ValueError, match="has 2 start poses but n_robots=3"):
        World(w.scene, 3, seed=0)
    with pytest.raises(ValueError, match="seed must be an int"):
        World(w.scene, 1, seed="abc")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be an int"):
        w.reset(seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="must be > 0, got -1"):
        WorldConfig(speed_m_s=-1)
    blocked = walled_scene(12, 12, starts=[(0, 0, 0)])
    with pytest.raises(ValueError, match="NON_CLIMBABLE"):
        World(blocked, 1, seed=0)
    shared = walled_scene(12, 12, starts=[(3, 3, 0), (3, 3, 2)])
    with pytest.raises(ValueError, match="share cell"):
        World(shared, 2, seed=0)


def test_command_many_matches_command() -> None:
    starts = [(3, 3, 0), (8, 8, 1), (5, 10, 4), (1, 1, 2)]
    scene = walled_scene(12, 12, starts=starts, boxes=[(7, 9, 8, 10, 0.2), (5, 9, 6, 10, 1.0)])
    a, b = World(scene, 4, seed=0), World(scene, 4, seed=0)
    prims = np.array([Primitive.FORWARD, Primitive.FORWARD, Primitive.FORWARD, Primitive.TAG])
    durations = a.command_many(np.arange(4), prims)
    singles = [b.command(r, int(p)) for r, p in enumerate(prims)]
    assert durations.tolist() == pytest.approx(singles)
    assert durations.tolist() == pytest.approx([1.0, 2.75, 1.0, 1.0])
    assert a.idle_robots().size == 0
    rng = np.random.default_rng(2)
    for _ in range(40):
        sa, sb = a.advance(), b.advance()
        assert sa.time_s == sb.time_s and sa.robots.tolist() == sb.robots.tolist()
        assert np.array_equal(sa.scan.points_m, sb.scan.points_m)
        idle = a.idle_robots()
        p = rng.integers(0, 6, size=idle.size)
        a.command_many(idle, p)
        for r, q in zip(idle.tolist(), p.tolist(), strict=True):
            b.command(r, q)
    assert a.tags == b.tags and a.collisions.tolist() == b.collisions.tolist()


def test_command_many_validates_everything_first() -> None:
    w = open_world(n=2, starts=((5, 5, 0), (8, 8, 0)))
    w.command(1, Primitive.STANDBY)
    with pytest.raises(RobotBusyError, match="robot 1 is busy"):
        w.command_many(np.array([0, 1]), np.array([2, 2]))
    assert w.idle_robots().tolist() == [0]  # robot 0 was not started
    with pytest.raises(ValueError, match="distinct"):
        w.command_many(np.array([0, 0]), np.array([2, 2]))
    with pytest.raises(ValueError, match="got 7"):
        w.command_many(np.array([0]), np.array([7]))
    with pytest.raises(ValueError, match="robot id 3"):
        w.command_many(np.array([3]), np.array([2]))
    edge = World(make_scene(4, 4, starts=[(0, 0, int(Heading.N))]), 1, seed=0)
    with pytest.raises(ValueError, match="off the 4x4 grid"):
        edge.command_many(np.array([0]), np.array([Primitive.TAG]))


def test_random_walk_on_a_generated_scene_keeps_invariants() -> None:
    from usarteam.scene import builtin_scene

    scene = builtin_scene("study-5", seed=3)
    exact = WorldConfig(depth=DepthSensorConfig(range_noise_m=0.0))
    w = World(scene, 5, exact, seed=0)
    first = w.reset(seed=0)
    assert first.scan.points_m.shape[0] > 100
    rng = np.random.default_rng(1)
    last_t = 0.0
    px = scene.cell_size_m / scene.px_per_cell
    for _ in range(300):
        for r in w.idle_robots():
            w.command(int(r), int(rng.choice([2, 2, 2, 0, 1, 3])))
        step = w.advance()
        assert step.time_s >= last_t
        last_t = step.time_s
        cells = scene.terrain[w.rows, w.cols]
        assert np.isin(cells, [CellClass.OPEN, CellClass.CLIMBABLE]).all()
        assert len(set(zip(w.rows.tolist(), w.cols.tolist(), strict=True))) == 5
        pts = step.scan.points_m
        if pts.shape[0]:
            r_px = np.clip((pts[:, 1] / px).astype(int), 0, scene.heightmap_m.shape[0] - 1)
            c_px = np.clip((pts[:, 0] / px).astype(int), 0, scene.heightmap_m.shape[1] - 1)
            # Noise-free points are the surface at pixel centres.
            assert np.allclose(pts[:, 2], scene.heightmap_m[r_px, c_px], atol=1e-5)
    assert w.n_steps >= 300
    assert int(w.collisions.sum()) == int(w.env_collisions.sum() + w.robot_collisions.sum())
    frame = w.render_camera(0)
    assert frame.rgb.shape == (240, 320, 3)


def test_state_views_stay_live_across_steps_and_reset() -> None:
    w = open_world(starts=((5, 5, 0),))
    rows, cols, heads = w.rows, w.cols, w.headings
    with pytest.raises(ValueError):
        rows[0] = 1  # read-only
    w.command(0, Primitive.FORWARD)
    w.advance()
    assert cols[0] == 6
    w.command(0, Primitive.ROTATE_LEFT)
    w.advance()
    assert heads[0] == 1
    w.reset()
    assert (rows[0], cols[0], heads[0]) == (5, 5, 0)


def test_get_state_set_state_round_trip() -> None:
    scene = walled_scene(16, 16, starts=[(3, 3, 0), (8, 8, 2)], boxes=[(6, 6, 8, 7, 1.0)])
    a = World(scene, 2, seed=4)
    a.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        for r in a.idle_robots():
            a.command(int(r), int(rng.integers(0, 6)))
        a.advance()
    state = a.get_state()
    b = World(scene, 2, seed=123)
    b.set_state(state)
    for _ in range(20):
        for r in a.idle_robots():
            p = int(rng.integers(0, 6))
            a.command(int(r), p)
            b.command(int(r), p)
        sa, sb = a.advance(), b.advance()
        assert sa.time_s == sb.time_s
        assert np.array_equal(sa.scan.points_m, sb.scan.points_m)
    assert a.rows.tolist() == b.rows.tolist() and a.tags == b.tags


@settings(max_examples=8, deadline=None)
@given(scene_seed=st.integers(0, 10_000), action_seed=st.integers(0, 10_000))
def test_invariants_hold_on_random_cluttered_scenes(scene_seed: int, action_seed: int) -> None:
    from usarteam.scene import builtin_scene

    scene = builtin_scene("cluttered-96", seed=scene_seed)
    n = min(4, len(scene.starts))
    w = World(scene, n, seed=scene_seed)
    w.reset()
    rng = np.random.default_rng(action_seed)
    last = 0.0
    for _ in range(60):
        idle = w.idle_robots()
        w.command_many(idle, rng.integers(0, 6, size=idle.size))
        step = w.advance()
        assert step.time_s > last  # strictly: at least one quantum per primitive
        last = step.time_s
        assert np.isin(scene.terrain[w.rows, w.cols], [CellClass.OPEN, CellClass.CLIMBABLE]).all()
        assert np.unique(w.rows * scene.shape[1] + w.cols).size == n
        assert step.scan.counts is not None
        assert step.scan.counts.sum() == step.scan.points_m.shape[0]
        assert np.isfinite(step.scan.points_m).all()
    assert (w.collisions == w.env_collisions + w.robot_collisions).all()

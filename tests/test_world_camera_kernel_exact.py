"""The camera's numba y-buffer kernel gives the frames of its numpy reference, byte for byte.

``CameraRenderer.render`` runs ``_ybuffer_kernel`` when the kernels are on and the numpy
y-buffer (``CameraRenderer._ybuffer``) under ``jit.numpy_only()``; every array of the frame
(``rgb``, ``depth_m``, ``points_m``, the painted samples, partial ``rows``) and the victim
detections must be the same bytes on many poses of several built-in scenes, with every other
robot of the team drawn.
"""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.jit import available, numpy_only
from usarteam.perception import detect_victims
from usarteam.scene import builtin_scene
from usarteam.world import World, WorldConfig
from usarteam.world.types import CameraFrame

pytestmark = pytest.mark.skipif(not available(), reason="numba not installed")


def _frame_bytes(frame: CameraFrame) -> list[tuple[str, str, tuple[int, ...], bytes]]:
    arrays = {"rgb": frame.rgb, "depth_m": frame.depth_m, "points_m": frame.points_m}
    p = frame.painted
    assert p is not None
    arrays |= {"p.rgb": p.rgb, "p.xy_m": p.xy_m, "p.pixels": p.pixels}
    if p.z_m is not None:
        arrays["p.z_m"] = p.z_m
    return [
        (k, str(a.dtype), a.shape, np.ascontiguousarray(a).tobytes())
        for k, a in sorted(arrays.items())
    ]


def _poses(world: World, n: int, rng: np.random.Generator) -> list[tuple[int, int, int]]:
    rr, cc = np.nonzero(world.scene.accessible)
    idx = rng.choice(rr.size, size=min(n, rr.size), replace=False)
    poses = [(int(rr[i]), int(cc[i]), int(rng.integers(8))) for i in idx]
    # Facing every victim from next to it (the frames the detector works on).
    for v in world.scene.victims:
        for dr, dc, hd in ((0, -2, 0), (2, 0, 2), (0, 2, 4), (-2, 0, 6), (2, -2, 1)):
            r, c = v.row + dr, v.col + dc
            if 0 <= r < rr.max() + 1 and 0 <= c < cc.max() + 1 and world.scene.accessible[r, c]:
                poses.append((r, c, hd))
    return poses


@pytest.mark.parametrize(
    ("name", "n_robots"), [("study-5", 5), ("study-10", 10), ("cluttered-96", 3)]
)
def test_kernel_frames_and_detections_match_numpy(name: str, n_robots: int) -> None:
    scene = builtin_scene(name)
    world = World(scene, n_robots, WorldConfig(), seed=0)
    cam = world._renderer()
    others_r = np.array([s.row for s in scene.starts[:n_robots]], dtype=np.int64)
    others_c = np.array([s.col for s in scene.starts[:n_robots]], dtype=np.int64)
    rng = np.random.default_rng(11)
    poses = _poses(world, 40, rng)
    # From next to the team's starts, every heading: other robots' boxes in view.
    for s in scene.starts[:2]:
        poses += [(s.row, s.col, hd) for hd in range(8)]
    n_dets = 0
    robot_rgb = np.array(world.config.camera.robot_rgb)
    n_robot_frames = 0
    for r, c, hd in poses:
        kw = {"robot": 0, "time_s": 1.5, "other_rows": others_r, "other_cols": others_c}
        fast = cam.render(r, c, hd, **kw)
        fast_rows = fast.rows(100, 180)
        fast_rows = [np.ascontiguousarray(a).tobytes() for a in fast_rows]
        dets = detect_victims(fast)
        with numpy_only():
            ref = cam.render(r, c, hd, **kw)
            ref_rows = [np.ascontiguousarray(a).tobytes() for a in ref.rows(100, 180)]
            ref_dets = detect_victims(ref)
            ref_bytes = _frame_bytes(ref)  # gathered here: the numpy gathers
        assert fast_rows == ref_rows, (name, r, c, hd)
        assert _frame_bytes(fast) == ref_bytes, (name, r, c, hd)
        assert fast.pose == ref.pose
        assert repr(dets) == repr(ref_dets), (name, r, c, hd)
        n_dets += len(dets)
        n_robot_frames += bool((np.abs(fast.rgb.astype(int) - robot_rgb).max(axis=-1) < 8).any())
    assert len(poses) >= 40
    assert n_robot_frames > 0  # some frames show other robots (recoloured slots)
    if scene.victims:
        assert n_dets > 0  # the victim poses exercise the detector on real blobs

"""Milliseconds per frame of the controller's camera path on a fixed set of poses.

Per frame: ``CameraRenderer.render`` (the world's camera), ``detect_victims`` (skin blobs),
and ``CameraCoverage.record`` (which cells the frame covered), plus what
``PaddedHeights.pixel_xy_m`` costs on the frame's painted pixels (the per-pixel world
``x, y`` the renderer used to compute; it now takes them from per-sample tables).

The poses are fixed: on the built-in scenes study-5 (5 robots at their starts), study-10
(10) and cluttered-96 (2), every victim and distractor seen from up to 3 accessible cells
within 3 m facing it, plus 40 random accessible poses per scene (seed 0): 237 frames, 75 of
them with victim candidates (column ``cands``). Every robot of the scene is drawn.

``record`` is timed three times on the same frames: ``record_old``, a verbatim copy of the
version in ``usarteam.control.features`` at commit ef56fcc (every finite pixel binned onto
the whole grid, on the installed class's state and cone), ``record_new``, the
installed ``CameraCoverage.record`` with one look per cell (only the pixels in the window of
cells within range, binned onto that window), checked to give the same coverage frame by
frame, and ``record_live``, the installed one with the controller's two looks per cell.

``--baseline DIR`` (the ``src/`` directory of another revision, e.g. from
``git archive <rev> src | tar -x -C /tmp/base``) loads that revision's ``world/camera.py``
and ``perception/victims.py`` beside the installed ones and times them on the same poses,
interleaved frame by frame, checking identical frames and detections: the ratios it prints
come from one run (the machine is shared; figures from separate runs are noisy).

    .venv/bin/python benchmarks/camera.py [--repeats 3] [--random-poses 40] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from usarteam.control.features import CameraCoverage, camera_targets
from usarteam.perception import detect_victims
from usarteam.scene import CellClass, Scene, builtin_scene
from usarteam.world import World, WorldConfig
from usarteam.world.types import CameraFrame

# The sibling benchmark's poses facing a cell (this script's folder is on sys.path when run).
sys.path.insert(0, str(Path(__file__).resolve().parent))
from perception import viewpoints

SCENES: tuple[tuple[str, int], ...] = (("study-5", 5), ("study-10", 10), ("cluttered-96", 2))
"""Built-in scene and team size (robots at the scene's starts, all drawn in the frames)."""


def pose_set(scene: Scene, n_random: int, seed: int = 0) -> list[tuple[int, int, int]]:
    """The fixed poses of one scene: facing each victim and distractor, then random."""
    rng = np.random.default_rng(seed)
    poses: list[tuple[int, int, int]] = []
    for obj in (*scene.victims, *scene.distractors):
        poses += viewpoints(scene, obj.row, obj.col, rng)
    rr, cc = np.nonzero(scene.accessible)
    for i in rng.choice(rr.size, size=min(n_random, rr.size), replace=False):
        poses.append((int(rr[i]), int(cc[i]), int(rng.integers(8))))
    return poses


# ------------------------------------------------------------------ CameraCoverage.record


class WholeGridCoverage(CameraCoverage):
    """``record`` of ``usarteam.control.features`` at commit ef56fcc: every finite pixel is
    binned onto the whole grid (on the installed class's state and cone, which that version's
    ``record`` used unchanged)."""

    def record(
        self, interesting: np.ndarray, row: int, col: int, heading: int, points_m: np.ndarray
    ) -> None:
        """The original ``record`` (copied verbatim)."""
        pts = points_m.reshape(-1, 3)
        ok = np.isfinite(pts[:, 0])
        if ok.any():
            pts = pts[ok]
            pc = (pts[:, 0] / self.cell_size_m).astype(np.int64)
            pr = (pts[:, 1] / self.cell_size_m).astype(np.int64)
            near = np.hypot(pr - row, pc - col) * self.cell_size_m <= self.range_m
            inside = (pr >= 0) & (pr < self.shape[0]) & (pc >= 0) & (pc < self.shape[1]) & near
            flat = pr[inside] * self.shape[1] + pc[inside]
            hits = np.bincount(flat, minlength=self.shape[0] * self.shape[1])
            self.covered |= (hits >= self.min_pixels).reshape(self.shape)
        r, c = self.cone(row, col, heading)
        look = interesting[r, c] & ~self.covered[r, c]
        self._tries[r[look], c[look]] += 1
        gave_up = self._tries >= self.attempts
        self.covered |= gave_up


# ---------------------------------------------------------------------------- timing


def load_baseline(src_dir: Path) -> tuple[ModuleType, ModuleType]:
    """The ``world/camera.py`` and ``perception/victims.py`` of another source tree, loaded
    beside the installed package (their own imports resolve to the installed package)."""
    mods = []
    for name, rel in (
        ("camera", "usarteam/world/camera.py"),
        ("victims", "usarteam/perception/victims.py"),
    ):
        path = src_dir / rel
        if not path.is_file():
            raise ValueError(f"--baseline {src_dir}: no {rel} there (give a src/ directory)")
        spec = importlib.util.spec_from_file_location(f"baseline_{name}", path)
        if spec is None or spec.loader is None:
            raise ValueError(f"cannot load {path}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
        mods.append(mod)
    return mods[0], mods[1]


def _same_frame(a: CameraFrame, b: CameraFrame) -> bool:
    return (
        np.array_equal(a.rgb, b.rgb)
        and np.array_equal(a.depth_m, b.depth_m)
        and np.array_equal(a.points_m, b.points_m, equal_nan=True)
    )


def time_scene(
    name: str,
    n_robots: int,
    n_random: int,
    repeats: int,
    baseline: tuple[ModuleType, ModuleType] | None,
) -> tuple[dict[str, float], int, int]:
    """Seconds spent per stage over all frames and repeats of one scene.

    With a ``baseline``, its renderer and detector run on the same poses and frames right
    after the installed ones (interleaved, so load on the machine hits both alike), and
    their outputs must be identical.

    Returns:
        ``(seconds per stage, frames timed, frames with victim candidates)``.
    """
    scene = builtin_scene(name)
    world = World(scene, n_robots, WorldConfig(), seed=0)
    cam = world._renderer()
    base_cam = None if baseline is None else baseline[0].CameraRenderer(cam.heights, cam.config)
    poses = pose_set(scene, n_random)
    rows, cols = world._rows, world._cols
    interesting = camera_targets(scene.terrain, scene.terrain != CellClass.NON_CLIMBABLE)
    cam_cfg = world.config.camera
    t = dict.fromkeys(STAGES, 0.0)
    with_blobs = 0
    clock = time.perf_counter
    for rep in range(repeats):
        old = WholeGridCoverage(scene.shape, scene.cell_size_m, cam_cfg.hfov_deg)
        new = CameraCoverage(scene.shape, scene.cell_size_m, cam_cfg.hfov_deg, looks=1)
        live = CameraCoverage(scene.shape, scene.cell_size_m, cam_cfg.hfov_deg, looks=2)
        for r, c, h in poses:
            t0 = clock()
            frame: CameraFrame = cam.render(r, c, h, other_rows=rows, other_cols=cols)
            t1 = clock()
            cands = detect_victims(frame, cell_size_m=scene.cell_size_m, shape=scene.shape)
            t2 = clock()
            old.record(interesting, r, c, h, frame.points_m)
            t3 = clock()
            new.record(interesting, r, c, h, frame.points_m)
            t4 = clock()
            live.record(interesting, r, c, h, frame.points_m)
            t4b = clock()
            painted = np.flatnonzero(np.isfinite(frame.depth_m))
            idx = cam.heights.robot_pixel(np.int64(r), np.int64(c)) + painted
            t5 = clock()
            cam.heights.pixel_xy_m(idx)
            t6 = clock()
            t["render"] += t1 - t0
            t["detect"] += t2 - t1
            t["record_old"] += t3 - t2
            t["record_new"] += t4 - t3
            t["record_live"] += t4b - t4
            t["pixel_xy_m"] += t6 - t5
            with_blobs += int(rep == 0 and len(cands) > 0)
            if not np.array_equal(old.covered, new.covered):
                raise RuntimeError(
                    f"CameraCoverage.record differs from the whole grid at {r, c, h}"
                )
            if baseline is not None and base_cam is not None:
                t7 = clock()
                base_frame = base_cam.render(r, c, h, other_rows=rows, other_cols=cols)
                t8 = clock()
                base_cands = baseline[1].detect_victims(
                    base_frame, cell_size_m=scene.cell_size_m, shape=scene.shape
                )
                t9 = clock()
                t["render_base"] += t8 - t7
                t["detect_base"] += t9 - t8
                if not _same_frame(frame, base_frame):
                    raise RuntimeError(f"frame differs from the baseline's at {name} {r, c, h}")
                if [vars(x) for x in cands] != [vars(x) for x in base_cands]:
                    raise RuntimeError(f"detections differ from the baseline's at {r, c, h}")
        if not np.array_equal(old._tries, new._tries):
            raise RuntimeError(f"record_window counts other tries than record_whole_grid on {name}")
    return t, len(poses) * repeats, with_blobs


STAGES: tuple[str, ...] = (
    "render",
    "pixel_xy_m",
    "detect",
    "record_old",
    "record_new",
    "record_live",
    "render_base",
    "detect_base",
)


def main() -> None:
    """Print ms/frame per stage and scene, and the ratios measured in this run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="passes over the pose set")
    parser.add_argument("--random-poses", type=int, default=40, help="random poses per scene")
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help="src/ directory of another revision: time its camera and detector too",
    )
    args = parser.parse_args()
    baseline = None if args.baseline is None else load_baseline(args.baseline)
    stages = STAGES if baseline is not None else STAGES[:6]
    total = dict.fromkeys(stages, 0.0)
    n_total = 0
    print(f"{'scene':<14}{'frames':>7}{'cands':>7}" + "".join(f"{s:>12}" for s in stages))
    for name, n_robots in SCENES:
        t, n, blobs = time_scene(name, n_robots, args.random_poses, args.repeats, baseline)
        per = n // args.repeats
        print(f"{name:<14}{per:>7}{blobs:>7}" + "".join(f"{1e3 * t[s] / n:>12.3f}" for s in stages))
        for s in stages:
            total[s] += t[s]
        n_total += n
    ms = {s: 1e3 * total[s] / n_total for s in stages}
    print(
        f"{'all (ms/frame)':<14}{n_total // args.repeats:>7}{'':>7}"
        + "".join(f"{ms[s]:>12.3f}" for s in stages)
    )
    print(f"render + detect: {ms['render'] + ms['detect']:.3f} ms/frame")
    print(
        f"record: whole grid {ms['record_old']:.3f} ms/frame, installed window "
        f"{ms['record_new']:.3f} ms/frame ({ms['record_old'] / ms['record_new']:.1f}x, identical "
        f"coverage); with two looks {ms['record_live']:.3f} ms/frame"
    )
    if baseline is not None:
        base = ms["render_base"] + ms["detect_base"]
        print(
            f"baseline {args.baseline}: render {ms['render_base'] / ms['render']:.2f}x, detect "
            f"{ms['detect_base'] / ms['detect']:.2f}x, render + detect "
            f"{base / (ms['render'] + ms['detect']):.2f}x slower (identical frames, detections)"
        )


if __name__ == "__main__":
    main()

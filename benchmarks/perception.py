"""Perception against ground truth on generated scenes: terrain agreement, victim detection.

Terrain: a team explores each scene with a minimal frontier descent (every idle robot steps
down the multi-source distance map of the frontier cells), every depth scan is classified by
``classify_terrain`` and merged by ``TeamMap``; we print the agreement of the merged map with
``scene.terrain`` on the observed cells (overall and per true class), the agreement of single
observations, and the time of classification + map update per robot-scan.

Victims: camera frames are rendered from accessible cells within 3 m that face a victim or a
distractor (up to 3 per object) and from random poses. A victim is *in view* when at least 15
of the frame's pixels see its skin (ground-truth albedo); a detection is a true positive when
its cell is within one cell (Chebyshev) of a victim's body. We print precision and recall at
the two confidence bands, and the confidence distributions of victims' and distractors' blobs.

    .venv/bin/python benchmarks/perception.py [--seeds 2] [--first-seed 0] [--steps 600]
        [--quick] [--step-method range|rms] [--vote-weights 1,1,4] [--ins-noise 0.02]
        [--no-victims] [--slope-rule]

``--slope-rule`` measures the few-points slope rule (``PlaneFitConfig.min_points_slope``): every
scan of the exploration (driven by the default fit) is also classified with the rule off
(``min_points_slope=4``) into a second team map, so both maps see the same points; we print the
merged maps' wrong cells per true class for both, and the true classes of the fits the rule
drops.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field, replace

import numpy as np

from usarteam.mapping import TeamMap, TeamMapConfig, distance_map, next_steps_towards
from usarteam.perception import (
    DEFAULT_PLANE_FIT,
    PlaneFitConfig,
    TerrainClassifier,
    TerrainObservation,
    VictimDetectorConfig,
    detect_victims,
)
from usarteam.perception.victims import skin_mask, to_ycrcb
from usarteam.scene import HEADING_DELTAS, CellClass, Scene, builtin_scene
from usarteam.scene.render import victim_footprint_cells
from usarteam.scene.traversability import DEFAULT_THRESHOLDS
from usarteam.world import Primitive, World, WorldConfig
from usarteam.world.types import CameraFrame

DEFAULT_TEAM_MAP = TeamMapConfig()
DEFAULT_WORLD = WorldConfig()
TERRAIN_CLASSES = (CellClass.OPEN, CellClass.CLIMBABLE, CellClass.NON_CLIMBABLE)


# ---------------------------------------------------------------------------- exploration


def _turn_towards(heading: int, want: tuple[int, int]) -> int:
    """Primitive that turns ``heading`` one step towards the direction ``want``."""
    target = next(h for h in range(8) if tuple(HEADING_DELTAS[h]) == want)
    diff = (target - heading) % 8
    return int(Primitive.ROTATE_LEFT if diff <= 4 else Primitive.ROTATE_RIGHT)


@dataclass
class TerrainRun:
    """Result of one exploration run."""

    scene: Scene
    team: TeamMap
    obs_correct: int
    obs_total: int
    robot_scans: int
    classify_s: float
    update_s: float
    advances: int
    shadows: list[TeamMap] = field(default_factory=list)
    """Team maps of ``explore``'s ``shadow_fits``, fed the same scans."""
    dropped_truth: list[int] = field(default_factory=list)
    """True class of every fit that a shadow fit keeps and the main fit drops."""
    low_steep_fits: list[tuple[float, int]] = field(default_factory=list)
    """``(slope_deg, true class)`` of the shadow fits with fewer than the main fit's
    ``min_points_slope`` points, steeper than ``climb_slope_deg``, a climbable step and a mean
    height of at most ``climb_step_m`` (what the rule looks at, before its slope cap)."""


def _fit_keys(obs: TerrainObservation, scene: Scene) -> np.ndarray:
    """One integer per ``(robot, row, col)`` entry of ``obs``."""
    rows, cols = scene.shape
    return (obs.robot.astype(np.int64) * rows + obs.row) * cols + obs.col


def explore(
    scene: Scene,
    n_robots: int,
    n_steps: int,
    seed: int,
    fit: PlaneFitConfig = DEFAULT_PLANE_FIT,
    map_config: TeamMapConfig = DEFAULT_TEAM_MAP,
    world_config: WorldConfig = DEFAULT_WORLD,
    shadow_fits: tuple[PlaneFitConfig, ...] = (),
) -> TerrainRun:
    """Explore ``scene`` with a minimal frontier descent; classify and merge every scan.

    Each of ``shadow_fits`` gets a team map of its own (``TerrainRun.shadows``), fed the same
    scans classified with that fit; the exploration follows ``fit``'s map.
    """
    world = World(scene, n_robots, world_config, seed=seed)
    team = TeamMap(scene.shape, n_robots, scene.region, config=map_config)
    clf = TerrainClassifier(scene.shape, scene.cell_size_m, fit=fit)
    shadows = [
        (
            TerrainClassifier(scene.shape, scene.cell_size_m, fit=f),
            TeamMap(scene.shape, n_robots, scene.region, config=map_config),
        )
        for f in shadow_fits
    ]
    first = world.reset()
    team.update(clf.classify(first.scan, n_robots))
    team.mark_visited(np.arange(n_robots), world.rows, world.cols)
    for s_clf, s_team in shadows:
        s_team.update(s_clf.classify(first.scan, n_robots))
        s_team.mark_visited(np.arange(n_robots), world.rows, world.cols)
    run = TerrainRun(scene, team, 0, 0, n_robots, 0.0, 0.0, 0, [t for _, t in shadows])
    rng = np.random.default_rng(seed)
    bumped = np.zeros(n_robots, dtype=bool)
    for _ in range(n_steps):
        idle = world.idle_robots()
        if idle.size:
            frontier = team.frontiers()
            passable = team.traversable()
            dist = distance_map(frontier, passable, team.path_cost())
            rows, cols = world.rows[idle], world.cols[idle]
            nr, nc = next_steps_towards(dist, rows, cols, passable)
            for r, r1, c1, r0, c0 in zip(idle, nr, nc, rows, cols, strict=True):
                want = (int(r1 - r0), int(c1 - c0))
                heading = int(world.headings[r])
                if want == (0, 0) or bumped[r]:
                    # No reachable frontier, or blocked (often by another robot): wander.
                    prim = int(
                        rng.choice(
                            [Primitive.FORWARD, Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT]
                        )
                    )
                elif tuple(HEADING_DELTAS[heading]) == want:
                    prim = int(Primitive.FORWARD)
                else:
                    prim = _turn_towards(heading, want)
                world.command(int(r), prim)
        step = world.advance()
        bumped[step.robots] = step.collided
        t0 = time.perf_counter()
        obs = clf.classify(step.scan, n_robots)
        t1 = time.perf_counter()
        team.update(obs)
        team.mark_visited(step.robots, world.rows[step.robots], world.cols[step.robots])
        t2 = time.perf_counter()
        run.classify_s += t1 - t0
        run.update_s += t2 - t1
        run.robot_scans += int(step.robots.size)
        run.advances += 1
        run.obs_correct += int((scene.terrain[obs.row, obs.col] == obs.cls).sum())
        run.obs_total += len(obs)
        for s_clf, s_team in shadows:
            s_obs = s_clf.classify(step.scan, n_robots)
            s_team.update(s_obs)
            s_team.mark_visited(step.robots, world.rows[step.robots], world.cols[step.robots])
            th = DEFAULT_THRESHOLDS
            low_steep = (
                (s_obs.n_points < fit.min_points_slope)
                & (s_obs.slope_deg > th.climb_slope_deg)
                & (s_obs.step_m <= th.climb_step_m)
                & (s_obs.height_m <= th.climb_step_m)
            )
            run.low_steep_fits += list(
                zip(
                    s_obs.slope_deg[low_steep].tolist(),
                    scene.terrain[s_obs.row[low_steep], s_obs.col[low_steep]].tolist(),
                    strict=True,
                )
            )
            if len(s_obs) > len(obs):
                # Fits the main rule dropped: the shadow's entries not in the main observation.
                extra = ~np.isin(_fit_keys(s_obs, scene), _fit_keys(obs, scene))
                run.dropped_truth += scene.terrain[s_obs.row[extra], s_obs.col[extra]].tolist()
    return run


def terrain_report(runs: list[TerrainRun]) -> dict[str, float]:
    """Print agreement and timings over several runs; return the headline figures."""
    print("\n== Terrain classification (merged map vs scene.terrain, observed cells) ==")
    print(
        f"{'scene':<16}{'robots':>7}{'observed':>10}{'coverage':>10}{'agree':>8}"
        f"{'open':>8}{'climb':>8}{'non-cl':>8}{'single obs':>12}"
    )
    tot = {c: [0, 0] for c in TERRAIN_CLASSES}
    all_ok = all_n = obs_ok = obs_n = 0
    for run in runs:
        sc, tm = run.scene, run.team
        seen = tm.votes.sum(axis=0) > 0  # observed by the depth sensors (not just visited)
        merged, truth = tm.merged, sc.terrain
        ok = (merged == truth) & seen
        per = []
        for c in TERRAIN_CLASSES:
            m = seen & (truth == c)
            tot[c][0] += int((ok & m).sum())
            tot[c][1] += int(m.sum())
            per.append(f"{(ok & m).sum() / max(m.sum(), 1):8.3f}")
        all_ok += int(ok.sum())
        all_n += int(seen.sum())
        obs_ok += run.obs_correct
        obs_n += run.obs_total
        print(
            f"{sc.name + '/' + str(sc.seed):<16}{tm.n_robots:>7}{int(seen.sum()):>10}"
            f"{tm.coverage(sc.accessible):>10.3f}{ok.sum() / max(seen.sum(), 1):>8.3f}"
            f"{''.join(per)}{run.obs_correct / max(run.obs_total, 1):>12.3f}"
        )
    per_class = {c.name: tot[c][0] / max(tot[c][1], 1) for c in TERRAIN_CLASSES}
    print(
        f"{'all':<16}{'':>7}{all_n:>10}{'':>10}{all_ok / max(all_n, 1):>8.3f}"
        + "".join(f"{per_class[c.name]:8.3f}" for c in TERRAIN_CLASSES)
        + f"{obs_ok / max(obs_n, 1):>12.3f}"
    )
    scans = sum(r.robot_scans for r in runs)
    adv = sum(r.advances for r in runs)
    cls_us = 1e6 * sum(r.classify_s for r in runs)
    upd_us = 1e6 * sum(r.update_s for r in runs)
    print(
        f"\ntimings over {adv} advances, {scans} robot-scans "
        f"({scans / max(adv, 1):.2f} robots per scan):"
    )
    print(
        f"  classify_terrain   {cls_us / scans:7.1f} us per robot-scan "
        f"({cls_us / adv:7.1f} us per call)"
    )
    print(
        f"  TeamMap.update     {upd_us / scans:7.1f} us per robot-scan "
        f"({upd_us / adv:7.1f} us per call)"
    )
    print(f"  both               {(cls_us + upd_us) / scans:7.1f} us per robot-scan")
    return {
        "agreement": all_ok / max(all_n, 1),
        **{f"agreement_{k.lower()}": v for k, v in per_class.items()},
        "us_per_robot_scan": (cls_us + upd_us) / scans,
    }


def slope_rule_report(runs: list[TerrainRun]) -> None:
    """Wrong cells of the merged maps with the few-points slope rule and without it (the
    shadow map of ``min_points_slope=4``), on the cells both observed; the true classes of
    the fits the rule dropped."""
    names = {c: c.name for c in TERRAIN_CLASSES}
    wrong = {"rule on": np.zeros((4, 4), np.int64), "rule off": np.zeros((4, 4), np.int64)}
    for run in runs:
        truth = run.scene.terrain
        on, off = run.team, run.shadows[0]
        seen = (on.votes.sum(axis=0) > 0) & (off.votes.sum(axis=0) > 0)
        for label, tm in (("rule on", on), ("rule off", off)):
            np.add.at(wrong[label], (truth[seen], tm.merged[seen]), 1)
    print("\n== Few-points slope rule (PlaneFitConfig.min_points_slope) ==")
    print("merged map vs scene.terrain on the cells both maps observed:")
    for label, m in wrong.items():
        parts = [
            f"{names[g]}->{names[c]} {int(m[g, c])}"
            for g in TERRAIN_CLASSES
            for c in TERRAIN_CLASSES
            if g != c
        ]
        print(f"  {label:<9} of {int(m.sum())} cells: " + ", ".join(parts))
    fits = np.array([f for run in runs for f in run.low_steep_fits]).reshape(-1, 2)
    print("few-point, low, steep fits (rule off) by true class: slope deg 10/25/50/75/90 % / max")
    for c in (CellClass.CLIMBABLE, CellClass.NON_CLIMBABLE):
        sl = fits[fits[:, 1] == c, 0]
        if sl.size:
            q = " / ".join(f"{v:.1f}" for v in np.percentile(sl, [10, 25, 50, 75, 90]))
            print(f"  {names[c]:<14} {sl.size:6d} fits: {q} / {sl.max():.1f}")
    dropped = np.array([t for run in runs for t in run.dropped_truth], np.int64)
    counts = ", ".join(f"{names[c]} {int((dropped == c).sum())}" for c in TERRAIN_CLASSES)
    print(f"fits the rule dropped: {dropped.size} ({counts} by ground truth)")


def scan_timing(scene: Scene, repeats: int = 200) -> None:
    """Time classify_terrain + TeamMap.update on one scan of 1, 3, 5 and 20 robots."""
    world = World(scene, 20, WorldConfig(), seed=0)
    clf = TerrainClassifier(scene.shape, scene.cell_size_m)
    team = TeamMap(scene.shape, 20, scene.region)
    print(f"\none scan on {scene.name}, best of 5 x {repeats}:")
    for k in (1, 3, 5, 20):
        scan = world.scan(np.arange(k))
        obs = clf.classify(scan)
        best_c = best_u = float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(repeats):
                clf.classify(scan)
            t1 = time.perf_counter()
            for _ in range(repeats):
                team.update(obs)
            t2 = time.perf_counter()
            best_c = min(best_c, (t1 - t0) / repeats)
            best_u = min(best_u, (t2 - t1) / repeats)
        print(
            f"  {k:2d} robots, {scan.points_m.shape[0]:5d} points: classify "
            f"{best_c * 1e6:6.0f} us, update {best_u * 1e6:5.0f} us "
            f"({(best_c + best_u) * 1e6 / k:5.0f} us per robot)"
        )


def distance_map_timing(scene: Scene, repeats: int = 20) -> None:
    """Time one multi-source distance map over the ground-truth traversable cells."""
    passable = (scene.terrain == CellClass.OPEN) | (scene.terrain == CellClass.CLIMBABLE)
    cost = np.where(scene.terrain == CellClass.CLIMBABLE, 2.0, 1.0)
    rng = np.random.default_rng(0)
    rr, cc = np.nonzero(passable)
    pick = rng.choice(rr.size, size=min(50, rr.size), replace=False)
    sources = np.stack([rr[pick], cc[pick]], axis=1)
    distance_map(sources, passable, cost)
    t0 = time.perf_counter()
    for _ in range(repeats):
        d = distance_map(sources, passable, cost)
    dt = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    for _ in range(repeats):
        next_steps_towards(d, rr[pick[:20]], cc[pick[:20]], passable)
    dn = (time.perf_counter() - t0) / repeats
    print(
        f"\ndistance_map on {scene.name} ({scene.shape[0]}x{scene.shape[1]} cells, "
        f"{scene.area_m2:.0f} m2, {int(passable.sum())} passable, 50 sources): "
        f"{dt * 1e3:.2f} ms; next_steps_towards for 20 robots: {dn * 1e6:.0f} us"
    )


# ---------------------------------------------------------------------------- victims


def viewpoints(
    scene: Scene, row: int, col: int, rng: np.random.Generator, k: int = 3, max_cells: int = 6
) -> list[tuple[int, int, int]]:
    """Up to ``k`` accessible poses within ``max_cells`` (3 m) whose heading faces the cell."""
    rr, cc = np.nonzero(scene.accessible)
    d = np.maximum(np.abs(rr - row), np.abs(cc - col))
    sel = (d >= 1) & (d <= max_cells)
    rr, cc = rr[sel], cc[sel]
    bearing = np.arctan2(-(row - rr), col - cc)  # map frame: y north = -row
    h = np.round(bearing / (np.pi / 4)).astype(np.int64) % 8
    off = np.abs((bearing - h * np.pi / 4 + np.pi) % (2 * np.pi) - np.pi)
    ok = off < np.radians(25.0)
    rr, cc, h = rr[ok], cc[ok], h[ok]
    if rr.size == 0:
        return []
    idx = rng.choice(rr.size, size=min(k, rr.size), replace=False)
    return [(int(rr[i]), int(cc[i]), int(h[i])) for i in idx]


def objects_in_view(
    scene: Scene, frame: CameraFrame, cells: list[list[tuple[int, int]]], min_px: int = 15
) -> list[int]:
    """Objects (by their cells) whose skin-coloured albedo at least ``min_px`` pixels see."""
    pts = frame.points_m.reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 0])]
    p = scene.px_per_cell
    sy = np.clip(
        (pts[:, 1] / (scene.cell_size_m / p)).astype(np.int64), 0, scene.albedo.shape[0] - 1
    )
    sx = np.clip(
        (pts[:, 0] / (scene.cell_size_m / p)).astype(np.int64), 0, scene.albedo.shape[1] - 1
    )
    skin = skin_mask(to_ycrcb(scene.albedo[sy, sx]))
    cell_key = (sy // p) * scene.shape[1] + sx // p
    out = []
    for i, obj_cells in enumerate(cells):
        keys = np.array([r * scene.shape[1] + c for r, c in obj_cells])
        if int((np.isin(cell_key, keys) & skin).sum()) >= min_px:
            out.append(i)
    return out


@dataclass
class FrameRecord:
    """Detections of one frame, labelled."""

    conf: np.ndarray
    """Confidence of each candidate."""
    label: np.ndarray
    """1 near a victim, 0 near a distractor, -1 elsewhere."""
    near_victim: list[set[int]]
    """Per candidate: victims within one cell."""
    in_view: list[int]
    """Victims in view (ground truth)."""


def victim_frames(
    scene: Scene, rng: np.random.Generator, config: VictimDetectorConfig, n_random: int = 10
) -> tuple[list[FrameRecord], float]:
    """Render labelled frames of ``scene``; returns records and seconds spent detecting."""
    world = World(scene, 1, WorldConfig(), seed=0)
    vcells = [victim_footprint_cells(v) for v in scene.victims]
    dcells = [[(d.row, d.col)] for d in scene.distractors]
    poses = []
    for obj in (*scene.victims, *scene.distractors):
        poses += viewpoints(scene, obj.row, obj.col, rng)
    rr, cc = np.nonzero(scene.accessible)
    for i in rng.choice(rr.size, size=n_random, replace=False):
        poses.append((int(rr[i]), int(cc[i]), int(rng.integers(8))))
    records, det_s = [], 0.0
    for r, c, h in poses:
        frame = world.render_view(r, c, h)
        t0 = time.perf_counter()
        cands = detect_victims(
            frame, config=config, cell_size_m=scene.cell_size_m, shape=scene.shape
        )
        det_s += time.perf_counter() - t0
        conf, label, near = [], [], []
        for cand in cands:

            def cheb(cells: list[tuple[int, int]], cand=cand) -> int:
                return min(max(abs(cand.row - a), abs(cand.col - b)) for a, b in cells)

            nv = {i for i, cells in enumerate(vcells) if cheb(cells) <= 1}
            nd = any(cheb(cells) <= 1 for cells in dcells)
            conf.append(cand.confidence)
            label.append(1 if nv else (0 if nd else -1))
            near.append(nv)
        records.append(
            FrameRecord(
                np.array(conf),
                np.array(label, dtype=np.int64),
                near,
                objects_in_view(scene, frame, vcells),
            )
        )
    return records, det_s


def precision_recall(records: list[FrameRecord], threshold: float) -> tuple[float, float, int]:
    """Precision and recall of detections with confidence >= ``threshold``."""
    tp = fp = hit = total = 0
    for rec in records:
        sel = rec.conf >= threshold
        tp += int((rec.label[sel] == 1).sum())
        fp += int((rec.label[sel] != 1).sum())
        found = (
            set().union(*[rec.near_victim[i] for i in np.flatnonzero(sel)]) if sel.any() else set()
        )
        hit += len(found & set(rec.in_view))
        total += len(rec.in_view)
    return tp / max(tp + fp, 1), hit / max(total, 1), tp + fp


def victim_report(
    records: list[FrameRecord], config: VictimDetectorConfig, det_s: float
) -> dict[str, float]:
    """Print the confidence distributions and precision / recall at the bands."""
    conf = np.concatenate([r.conf for r in records]) if records else np.zeros(0)
    label = np.concatenate([r.label for r in records]) if records else np.zeros(0)
    n_view = sum(len(r.in_view) for r in records)
    print(
        f"\n== Victim detection: {len(records)} frames, {n_view} victims in view, "
        f"{conf.size} candidates ({det_s / max(len(records), 1) * 1e3:.1f} ms per frame) =="
    )
    bins = np.linspace(0.0, 1.0, 11)
    print("confidence histogram (bins of 0.1 from 0 to 1):")
    for lab, name in ((1, "victims"), (0, "distractors"), (-1, "other")):
        c = conf[label == lab]
        if c.size:
            hist = np.histogram(c, bins=bins)[0]
            print(
                f"  {name:<12}n={c.size:<5} mean={c.mean():.2f}  "
                + " ".join(f"{v:4d}" for v in hist)
            )
        else:
            print(f"  {name:<12}n=0")
    print(
        f"bands: high_confidence={config.high_confidence} (tag), "
        f"low_confidence={config.low_confidence} (ask below high, ignore below low)"
    )
    out = {}
    for name, thr in (("low", config.low_confidence), ("high", config.high_confidence)):
        p, r, n = precision_recall(records, thr)
        print(
            f"  confidence >= {thr:.2f} ({name}): precision {p:.3f}  recall {r:.3f}  "
            f"({n} detections)"
        )
        out[f"precision_{name}"], out[f"recall_{name}"] = p, r
    print("  sweep:   threshold  precision  recall  victims' cands >= t  distractors' >= t")
    vic, dis = conf[label == 1], conf[label == 0]
    for thr in np.arange(0.1, 0.95, 0.1):
        p, r, _ = precision_recall(records, float(thr))
        print(
            f"           {thr:9.1f}  {p:9.3f}  {r:6.3f}  {np.mean(vic >= thr):19.2f}"
            f"  {np.mean(dis >= thr):17.2f}"
        )
    if dis.size and vic.size:
        print(
            f"  highest distractor confidence {dis.max():.3f}; lowest victim confidence "
            f"{vic.min():.3f}"
        )
    print(
        f"  share of victims' candidates: >= high {np.mean(vic >= config.high_confidence):.2f}, "
        f"in band {np.mean((vic >= config.low_confidence) & (vic < config.high_confidence)):.2f}"
        f", < low {np.mean(vic < config.low_confidence):.2f}"
    )
    print(
        f"  share of distractors' candidates: >= high "
        f"{np.mean(dis >= config.high_confidence):.2f}, in band "
        f"{np.mean((dis >= config.low_confidence) & (dis < config.high_confidence)):.2f}, "
        f"< low {np.mean(dis < config.low_confidence):.2f}"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="scene seeds per built-in")
    parser.add_argument("--first-seed", type=int, default=0, help="first scene seed")
    parser.add_argument(
        "--slope-rule",
        action="store_true",
        help="compare the few-points slope rule with it off on the same scans (terrain only)",
    )
    parser.add_argument("--steps", type=int, default=600, help="advances per exploration")
    parser.add_argument("--quick", action="store_true", help="one seed, fewer steps")
    parser.add_argument(
        "--step-method", choices=("range", "rms"), default="range", help="step estimator"
    )
    parser.add_argument("--no-victims", action="store_true", help="terrain part only")
    parser.add_argument(
        "--ins-noise",
        type=float,
        default=0.0,
        help="INS position noise sigma in m (heading noise: half of it in rad)",
    )
    parser.add_argument(
        "--vote-weights",
        default="1,1,4",
        help="TeamMap votes of OPEN,CLIMBABLE,NON_CLIMBABLE observations (default 1,1,4)",
    )
    args = parser.parse_args()
    seeds = 1 if args.quick else args.seeds
    steps = 200 if args.quick else args.steps
    specs = [("cluttered-96", 5), ("study-5", 5), ("study-10", 10), ("study-20", 20)]
    weights = tuple(int(v) for v in args.vote_weights.split(","))
    map_cfg = TeamMapConfig(vote_weights=weights)  # type: ignore[arg-type]
    world_cfg = WorldConfig(
        ins_xy_noise_m=args.ins_noise, ins_heading_noise_rad=args.ins_noise / 2.0
    )
    runs = []
    fit = PlaneFitConfig(step_method=args.step_method)
    shadow = (replace(fit, min_points_slope=4),) if args.slope_rule else ()
    for name, n in specs:
        for seed in range(args.first_seed, args.first_seed + seeds):
            scene = builtin_scene(name, seed=seed)
            runs.append(explore(scene, n, steps, seed, fit, map_cfg, world_cfg, shadow))
    terrain_report(runs)
    if args.slope_rule:
        slope_rule_report(runs)
        return
    if args.no_victims:
        return
    scan_timing(builtin_scene("study-20", seed=0))
    distance_map_timing(builtin_scene("study-20", seed=0))
    config = VictimDetectorConfig()
    rng = np.random.default_rng(0)
    records: list[FrameRecord] = []
    det_s = 0.0
    for name, _ in specs:
        for seed in range(seeds):
            recs, dt = victim_frames(builtin_scene(name, seed=100 + seed), rng, config)
            records += recs
            det_s += dt
    victim_report(records, config, det_s)


if __name__ == "__main__":
    main()

"""The scene kernels against the numpy/Python reference on random inputs: the same arrays
bit for bit, the same answers, and the generator left in the same state."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from usarteam.scene import jit as scene_jit
from usarteam.scene.cells import ObjectKind
from usarteam.scene.render import render_object, render_unit_piles, render_victim
from usarteam.scene.types import RubbleObject, Victim
from usarteam.scene.visibility import skin_visible

pytestmark = pytest.mark.skipif(not scene_jit.enabled(), reason="scene kernels are off")

P = 5


def _canvas(rng: np.random.Generator, rows: int = 14, cols: int = 18):
    hm = np.zeros((rows * P, cols * P), dtype=np.float32)
    hm[rng.random(hm.shape) < 0.15] = rng.uniform(0.0, 1.5)
    albedo = rng.integers(0, 256, size=(*hm.shape, 3), dtype=np.uint8)
    return hm, albedo


def _both(fn, seed: int, *state):
    """``fn(rng, *copies of state)`` with the kernels and under ``numpy_only``."""
    out = []
    for kernels_on in (True, False):
        arrays = [a.copy() for a in state]
        rng = np.random.default_rng(seed)
        if kernels_on:
            ret = fn(rng, *arrays)
        else:
            with scene_jit.numpy_only():
                ret = fn(rng, *arrays)
        out.append((ret, arrays, rng.bit_generator.state))
    return out


def test_render_object_kernel_matches_the_reference() -> None:
    rng = np.random.default_rng(0)
    for seed in range(60):
        hm, albedo = _canvas(rng)
        kind = ObjectKind(seed % 4)
        r0, c0 = int(rng.integers(0, 10)), int(rng.integers(0, 12))
        obj = RubbleObject(
            kind,
            r0,
            c0,
            r0 + int(rng.integers(1, 5)),
            c0 + int(rng.integers(1, 6)),
            round(float(rng.uniform(0.05, 2.0)), 3),
        )
        (_, a, sa), (_, b, sb) = _both(
            lambda g, h, al, obj=obj: render_object(h, al, obj, P, g), seed, hm, albedo
        )
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert sa == sb


def test_render_unit_piles_and_victims_match_the_reference() -> None:
    rng = np.random.default_rng(1)
    for seed in range(60):
        hm, albedo = _canvas(rng)
        flat = rng.choice(14 * 18, size=int(rng.integers(1, 30)), replace=False)
        cells = np.stack(np.divmod(np.sort(flat), 18), axis=1)
        caps = np.round(rng.uniform(0.12, 0.30, size=len(cells)), 3)
        (_, a, sa), (_, b, sb) = _both(
            lambda g, h, al, c=cells, k=caps: render_unit_piles(h, al, c, k, P, g),
            seed,
            hm,
            albedo,
        )
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert sa == sb
        victim = Victim(
            int(rng.integers(2, 12)),
            int(rng.integers(2, 16)),
            int(rng.integers(0, 15)) / 25,
            int(rng.integers(0, 8)),
            0,
        )
        (va, a, sa), (vb, b, sb) = _both(
            lambda g, h, al, v=victim: render_victim(h, al, v, P, g), seed, hm, albedo
        )
        np.testing.assert_array_equal(va, vb)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert sa == sb


def test_skin_visible_kernel_matches_the_reference() -> None:
    rng = np.random.default_rng(2)
    answers = []
    for _ in range(300):
        hm, _ = _canvas(rng)
        mask = rng.random((14, 18)) < rng.uniform(0.0, 0.3)
        r, c = int(rng.integers(0, 14 * P)), int(rng.integers(0, 18 * P))
        skin = np.stack(
            [
                np.clip(r + rng.integers(-3, 4, 12), 0, 14 * P - 1),
                np.clip(c + rng.integers(-3, 4, 12), 0, 18 * P - 1),
            ],
            axis=1,
        )[: int(rng.integers(1, 13))]
        hm[skin[:, 0], skin[:, 1]] = rng.uniform(0.0, 0.4)
        got = skin_visible(hm, P, 0.5, mask, skin)
        with scene_jit.numpy_only():
            ref = skin_visible(hm, P, 0.5, mask, skin)
        assert got == ref
        answers.append(ref)
    assert 20 <= sum(answers) <= len(answers) - 20  # both answers are exercised


def test_reachable_from_and_floor_textures_match_the_reference() -> None:
    from usarteam.scene.build import Canvas
    from usarteam.scene.render import paint_floor
    from usarteam.scene.traversability import reachable_from

    rng = np.random.default_rng(3)
    for _ in range(200):
        shape = (int(rng.integers(1, 30)), int(rng.integers(1, 30)))
        passable = rng.random(shape) < rng.uniform(0.3, 0.9)
        seeds = rng.random(shape) < 0.05
        got = reachable_from(passable, seeds)
        with scene_jit.numpy_only():
            ref = reachable_from(passable, seeds)
        np.testing.assert_array_equal(got, ref)
    for seed in range(20):
        (_, a, sa), (_, b, sb) = _both(
            lambda g, al: paint_floor(al, slice(3, 41), slice(7, 66), (112, 114, 120), g),
            seed,
            np.zeros((50, 80, 3), dtype=np.uint8),
        )
        np.testing.assert_array_equal(a[0], b[0])
        assert sa == sb
        canvases = []
        for kernels_on in (True, False):
            g = np.random.default_rng(seed)
            if kernels_on:
                canvases.append((Canvas(9, 13, g).albedo, g.bit_generator.state))
            else:
                with scene_jit.numpy_only():
                    canvases.append((Canvas(9, 13, g).albedo, g.bit_generator.state))
        np.testing.assert_array_equal(canvases[0][0], canvases[1][0])
        assert canvases[0][1] == canvases[1][1]


def test_plane_fit_step_matches_the_reference() -> None:
    from usarteam.scene.traversability import cell_surface_stats, ground_truth_terrain

    rng = np.random.default_rng(4)
    for _ in range(50):
        hm, _ = _canvas(rng, int(rng.integers(1, 12)), int(rng.integers(1, 12)))
        hm += np.round(rng.uniform(0, 0.2, hm.shape) * (rng.random(hm.shape) < 0.3), 2).astype(
            np.float32
        )
        got = cell_surface_stats(hm, P)
        with scene_jit.numpy_only():
            ref = cell_surface_stats(hm, P)
            ref_terrain = ground_truth_terrain(hm, P)
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(g, r)
        np.testing.assert_array_equal(ground_truth_terrain(hm, P), ref_terrain)


def test_terrain_kernel_gives_the_reference_classes() -> None:
    """The compiled ground-truth classes (fit sums in sample order, not OpenBLAS's) equal the
    numpy reference's on random blocks of random heightmaps: level floor, terraces at the
    renderer's multiples, slopes near the thresholds, tall cells."""
    from usarteam.scene.traversability import (
        cell_surface_stats,
        classify_surface,
        ground_truth_terrain,
        terrain_of_block,
    )

    rng = np.random.default_rng(5)
    for _ in range(60):
        rows, cols = int(rng.integers(2, 16)), int(rng.integers(2, 16))
        hm, _ = _canvas(rng, rows, cols)
        terraces = np.ceil(rng.uniform(0, 0.45, hm.shape) / 0.05) * 0.05
        hm = np.where(rng.random(hm.shape) < 0.3, terraces, hm).astype(np.float32)
        xx = np.mgrid[0 : hm.shape[0], 0 : hm.shape[1]][1] * 0.1
        ramp = (np.tan(np.radians(rng.uniform(5, 35))) * (xx % 0.5)).astype(np.float32)
        hm = np.where(rng.random(hm.shape) < 0.2, ramp, hm).astype(np.float32)
        r0, c0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        r1, c1 = int(rng.integers(r0 + 1, rows + 1)), int(rng.integers(c0 + 1, cols + 1))
        got = terrain_of_block(hm, r0 * P, c0 * P, r1 - r0, c1 - c0, P)
        with scene_jit.numpy_only():
            ref = classify_surface(*cell_surface_stats(hm[r0 * P : r1 * P, c0 * P : c1 * P], P))
            ref_all = ground_truth_terrain(hm, P)
        np.testing.assert_array_equal(got, ref)
        np.testing.assert_array_equal(ground_truth_terrain(hm, P), ref_all)


def _furnishing_states(seed: int):
    """A canvas laid out and carved, and one sub-scene's work state with its rubble placed
    (the generator's own steps), for the victim and distractor kernels."""
    import math as _math

    from usarteam.scene import generator as gen
    from usarteam.scene.build import Canvas

    rng = np.random.default_rng(seed)
    layout = gen.HIGHLY_CLUTTERED_LAYOUT if seed % 3 == 0 else gen.DEFAULT_LAYOUT
    area, n = (96.0, 2) if seed % 3 == 0 else (288.0, 5)
    rows, cols, hall, rects = gen._lay_out(area, n, layout, rng)
    canvas = Canvas(rows, cols, rng)
    gen._carve_regions(canvas, hall, rects)
    gen._cut_doorways(canvas, hall, rects, layout, rng)
    index = int(rng.integers(len(rects)))
    rect = rects[index]
    work = gen._Work.fresh(rect, *gen._entry_mask(canvas, rect, index))
    target = _math.ceil(0.6 * rect.n_cells) if seed % 2 else 0
    if target:
        gen._place_rubble(canvas, work, target, layout, rng)
    return canvas, work, index, rng


def _copied(canvas, work, rng):
    import copy

    c = copy.copy(canvas)
    c.heightmap_m, c.albedo = canvas.heightmap_m.copy(), canvas.albedo.copy()
    w = copy.copy(work)
    w.covered, w.keep_clear, w.occupied = (
        work.covered.copy(),
        work.keep_clear.copy(),
        work.occupied.copy(),
    )
    w.victims, w.distractors = list(work.victims), list(work.distractors)
    g = np.random.default_rng()
    g.bit_generator.state = rng.bit_generator.state
    return c, w, g


def test_place_victims_kernel_matches_the_reference() -> None:
    """Victims placed by the kernel and by ``_place_victim`` one by one: the same victims,
    success, heights, albedo, occupied cells and generator state (rubble-free and cluttered
    sub-scenes, up to 6 victims, so that some placements fail)."""
    from usarteam.scene import generator as gen

    outcomes = set()
    for seed in range(40):
        canvas, work, index, rng = _furnishing_states(seed)
        n_victims = int(np.random.default_rng(seed).integers(1, 7))
        ca, wa, ga = _copied(canvas, work, rng)
        ok_a = gen._place_victims_jit(ca, wa, index, n_victims, ga)
        cb, wb, gb = _copied(canvas, work, rng)
        with scene_jit.numpy_only():
            ok_b = all(gen._place_victim(cb, wb, index, gb) for _ in range(n_victims))
        outcomes.add(ok_a)
        assert ok_a == ok_b
        assert wa.victims == wb.victims
        np.testing.assert_array_equal(ca.heightmap_m, cb.heightmap_m)
        np.testing.assert_array_equal(ca.albedo, cb.albedo)
        np.testing.assert_array_equal(wa.occupied, wb.occupied)
        assert ga.bit_generator.state == gb.bit_generator.state
    assert outcomes == {True, False}


def test_place_distractors_kernel_matches_the_reference() -> None:
    """Distractors placed by the kernel and by ``_place_distractor`` one by one (after some
    victims): the same distractors, heights, albedo, occupied cells and generator state."""
    from usarteam.scene import generator as gen

    for seed in range(30):
        canvas, work, index, rng = _furnishing_states(seed)
        gen._place_victims_jit(canvas, work, index, 2, rng)
        n = int(np.random.default_rng(seed).integers(0, 5))
        ca, wa, ga = _copied(canvas, work, rng)
        gen._place_distractors_jit(ca, wa, index, n, ga)
        cb, wb, gb = _copied(canvas, work, rng)
        with scene_jit.numpy_only():
            for _ in range(n):
                gen._place_distractor(cb, wb, index, gb)
        assert wa.distractors == wb.distractors
        np.testing.assert_array_equal(ca.heightmap_m, cb.heightmap_m)
        np.testing.assert_array_equal(ca.albedo, cb.albedo)
        np.testing.assert_array_equal(wa.occupied, wb.occupied)
        assert ga.bit_generator.state == gb.bit_generator.state


def test_choice_kernel_is_numpys_choice_without_replacement() -> None:
    from usarteam.scene import kernels

    for seed in range(200):
        pop = int(np.random.default_rng(seed).integers(1, 400))
        size = int(np.random.default_rng(seed + 1).integers(0, pop + 1))
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        np.testing.assert_array_equal(
            kernels.choice_kernel(a, pop, size), b.choice(pop, size, replace=False)
        )
        assert a.bit_generator.state == b.bit_generator.state


def test_rubble_kernel_matches_the_reference() -> None:
    """``_place_rubble`` with the kernels and under ``numpy_only``: the same outcome,
    objects, heights, albedo, covered and blocked cells and generator state (study and highly
    cluttered layouts, clutter targets from none to most of the sub-scene)."""
    from usarteam.scene import generator as gen

    outcomes = set()
    for seed in range(40):
        canvas, work, _, rng = _furnishing_states(2 * seed)  # no rubble placed yet
        layout = gen.HIGHLY_CLUTTERED_LAYOUT if seed % 3 == 0 else gen.DEFAULT_LAYOUT
        target = int(np.random.default_rng(seed).integers(0, int(0.9 * work.covered.size)))
        results = []
        for on in (True, False):
            c, w, g = _copied(canvas, work, rng)
            w.blocked, w.objects = work.blocked.copy(), list(work.objects)
            if on:
                ok = gen._place_rubble(c, w, target, layout, g)
            else:
                with scene_jit.numpy_only():
                    ok = gen._place_rubble(c, w, target, layout, g)
            results.append((ok, c, w, g))
        (ok_a, ca, wa, ga), (ok_b, cb, wb, gb) = results
        outcomes.add(ok_a)
        assert ok_a == ok_b
        assert ga.bit_generator.state == gb.bit_generator.state
        np.testing.assert_array_equal(ca.heightmap_m, cb.heightmap_m)
        np.testing.assert_array_equal(ca.albedo, cb.albedo)
        if ok_a:
            assert wa.objects == wb.objects
            np.testing.assert_array_equal(wa.covered, wb.covered)
            np.testing.assert_array_equal(wa.blocked, wb.blocked)
            np.testing.assert_array_equal(wa.keep_clear, wb.keep_clear)
    assert True in outcomes


def test_carve_and_doorway_kernels_match_the_reference() -> None:
    """Regions carved and doorways cut by the kernels and under ``numpy_only``: the same
    heights, albedo, regions, sub-scenes, doorways and generator state (both layouts, side
    doorways drawn or not)."""
    from usarteam.scene import generator as gen
    from usarteam.scene.build import Canvas

    for seed in range(30):
        area, n = ((96.0, 2), (288.0, 5), (544.0, 10), (1184.0, 20))[seed % 4]
        layout = gen.HIGHLY_CLUTTERED_LAYOUT if n == 2 else gen.DEFAULT_LAYOUT
        results = []
        for on in (True, False):
            rng = np.random.default_rng(seed)
            with contextlib.nullcontext() if on else scene_jit.numpy_only():
                rows, cols, hall, rects = gen._lay_out(area, n, layout, rng)
                canvas = Canvas(rows, cols, rng)
                gen._carve_regions(canvas, hall, rects)
                gen._cut_doorways(canvas, hall, rects, layout, rng)
            results.append((canvas, rng.bit_generator.state))
        (a, sa), (b, sb) = results
        for name in ("heightmap_m", "albedo", "region"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.subscenes == b.subscenes
        assert a.doorways == b.doorways
        assert sa == sb


def test_furnish_kernel_matches_the_reference() -> None:
    """A whole sub-scene furnished by the kernel (every attempt in one call) and under
    ``numpy_only``: the same clutter fraction (or error), objects, victims, distractors,
    heights, albedo and generator state; the study layout with few attempts, and clutter
    and victim ranges that need several attempts or fail."""
    import dataclasses

    from usarteam.scene import generator as gen

    outcomes = set()
    for seed in range(24):
        canvas, _, index, rng = _furnishing_states(2 * seed + 2)
        sub = canvas.subscenes[index]
        rect = gen.Rect(sub.row0, sub.col0, sub.row1, sub.col1)
        clutter = ((0.6, 0.75), (0.3, 0.4), (0.85, 0.89))[seed % 3]
        victims = ((1, 4), (5, 6), (30, 30))[seed % 3]  # 30 never fit: every attempt fails
        layout = dataclasses.replace(
            gen.DEFAULT_LAYOUT,
            furnish_attempts=1 + seed % 4,
            max_pocket_cells=0 if seed % 3 == 2 else None,
        )
        results = []
        for on in (True, False):
            c, _, g = _copied(canvas, _empty_work(canvas, rect, index), rng)
            c.objects, c.victims, c.distractors = [], [], []
            with contextlib.nullcontext() if on else scene_jit.numpy_only():
                try:
                    got = gen._furnish_subscene(c, rect, index, clutter, victims, layout, g)
                except ValueError as err:
                    got = str(err)
            results.append((got, c, g))
        (fa, ca, ga), (fb, cb, gb) = results
        outcomes.add(isinstance(fa, float))
        assert fa == fb
        assert (ca.objects, ca.victims, ca.distractors) == (cb.objects, cb.victims, cb.distractors)
        np.testing.assert_array_equal(ca.heightmap_m, cb.heightmap_m)
        np.testing.assert_array_equal(ca.albedo, cb.albedo)
        assert ga.bit_generator.state == gb.bit_generator.state
    assert outcomes == {True, False}


def _empty_work(canvas, rect, index):
    from usarteam.scene import generator as gen

    return gen._Work.fresh(rect, *gen._entry_mask(canvas, rect, index))

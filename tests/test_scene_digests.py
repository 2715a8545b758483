"""Fixed generated scenes and noise tables: a speed-up of the generator must leave them alone.

The digests below were taken from the generator before it was optimised. They cover every
array of a scene (heightmap, albedo, terrain, region, accessible), its sub-scenes, doorways,
objects, victims, distractors, starts, seed and metadata, for several scene families and
sizes and about twenty layout seeds each, and the world's range-noise tables for a few
noise seeds. The mission digests (``tests/test_mission_digests.py``), the shipped models and
every measured figure depend on these scenes: a change meant to change them updates the
digests in the same commit and says why.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from usarteam.scene import builtin_scene, generate_scene, load_scene
from usarteam.scene import jit as scene_jit
from usarteam.scene.generator import HIGHLY_CLUTTERED_LAYOUT
from usarteam.scene.types import Scene
from usarteam.world.sensors import make_noise_table

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def scene_digest(scene: Scene) -> str:
    """sha256 (16 hex digits) of everything a scene holds."""
    h = hashlib.sha256()
    for name in ("heightmap_m", "albedo", "terrain", "region", "accessible"):
        a = np.ascontiguousarray(getattr(scene, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    parts = {
        "name": scene.name,
        "cell_size_m": scene.cell_size_m,
        "px_per_cell": scene.px_per_cell,
        "subscenes": [asdict(s) for s in scene.subscenes],
        "doorways": [asdict(d) for d in scene.doorways],
        "objects": [
            [int(o.kind), o.row0, o.col0, o.row1, o.col1, o.height_m] for o in scene.objects
        ],
        "victims": [asdict(v) for v in scene.victims],
        "distractors": [[d.row, d.col, int(d.kind), d.subscene] for d in scene.distractors],
        "starts": [asdict(s) for s in scene.starts],
        "seed": scene.seed,
        # A file's absolute path differs between checkouts: only its name counts.
        "meta": {k: Path(v).name if k == "source" else v for k, v in scene.meta.items()},
    }
    # repr keeps every float exactly (json would too, but say it explicitly).
    h.update(json.dumps(parts, sort_keys=True, default=repr).encode())
    return h.hexdigest()[:16]


def family_digest(name: str, seeds: list[int]) -> str:
    """One digest over the scenes of ``seeds`` (each scene's digest, in order)."""
    return hashlib.sha256(
        "".join(scene_digest(builtin_scene(name, s)) for s in seeds).encode()
    ).hexdigest()[:16]


# Layout seeds: small ones, and large ones as vector envs draw them (never tuned on).
SEEDS_20 = [*range(11, 21), 0, 7, 123, 4242, 99991, 2**20 + 3, 31337, 2**31 - 2, 1_000_003, 5]
SEEDS_8 = [11, 12, 13, 0, 999, 2**31 - 2, 77, 4321]
SEEDS_4 = [11, 12, 2**30 + 1, 0]

# (family, seeds) -> digest of the family's scenes
FAMILY_DIGESTS = {
    ("study-5", "SEEDS_20"): "35e09860c77ad063",
    ("cluttered-96", "SEEDS_20"): "5770c9f148f5bdfc",
    ("study-10", "SEEDS_8"): "286d85ef4c1defb8",
    ("study-20", "SEEDS_4"): "fc5a224b0c3ec545",
}
_SEED_LISTS = {"SEEDS_20": SEEDS_20, "SEEDS_8": SEEDS_8, "SEEDS_4": SEEDS_4}

# The built-ins' fixed layouts (what the experiments and the mission digests use).
BUILTIN_DIGESTS = {
    "default": "b21722f9908537a6",
    "study-5": "2b1fb05bc9965133",
    "study-10": "d0fdb96ae5a1009d",
    "study-15": "45962f11d4764dcb",
    "study-20": "d9b16e28253bab35",
    "cluttered-96": "5cea6c8eea5f620f",
}

# generate_scene with other arguments, and with a Generator instead of an int seed.
OTHER_DIGESTS = {
    "area-150-n3-int": "b3faaf6d6570e98d",
    "area-150-n3-generator": "67302eb51a18bd68",
    "cluttered-layout-200-n4": "c060599e4c3588eb",
    "no-clutter-no-victims": "3e1762b87fde58e3",
}

SCENARIO_DIGESTS = {
    "small-handmade.yaml": "67a503a12497c858",
    "generated-288.yaml": "3ddef3ca05368177",
}

# noise seed -> digest of make_noise_table(default_rng(seed), size)
NOISE_DIGESTS = {
    (0, 1 << 18): "e55ba72283f2cc87",
    (12345, 1 << 18): "5d769f9d5a8eb1f6",
    (2**63 - 2, 1 << 18): "bec5fc08a7ef8b87",
    (7, 1000): "995107a2f4f2d6d4",
    (8, 1): "9fd1dfd83d7141b4",
}


def _other(case: str) -> Scene:
    if case == "area-150-n3-int":
        return generate_scene(150, 3, seed=3)
    if case == "area-150-n3-generator":
        return generate_scene(150, 3, seed=np.random.default_rng(3))
    if case == "cluttered-layout-200-n4":
        return generate_scene(200, 4, (0.7, 0.75), (2, 3), 9, layout=HIGHLY_CLUTTERED_LAYOUT)
    if case == "no-clutter-no-victims":
        return generate_scene(120, 2, (0.0, 0.0), (0, 0), 4)
    raise KeyError(case)


def _noise_digest(seed: int, size: int) -> str:
    table = make_noise_table(np.random.default_rng(seed), size)
    return hashlib.sha256(
        f"{table.dtype.str}:{table.shape}".encode() + table.tobytes()
    ).hexdigest()[:16]


@pytest.fixture(params=["kernels", "numpy"])
def mode(request):
    """Run the test with the scene kernels (when numba is there) and with the numpy/Python
    reference (``usarteam.scene.jit.numpy_only``): both must give the pinned scenes."""
    if request.param == "numpy":
        with scene_jit.numpy_only():
            yield request.param
    else:
        if not scene_jit.enabled():
            pytest.skip("scene kernels are off (numba missing or USARTEAM_NUMBA=0)")
        yield request.param


@pytest.mark.parametrize("case", sorted(FAMILY_DIGESTS))
def test_generated_families_match_the_recorded_digests(case) -> None:
    name, seeds = case
    assert family_digest(name, _SEED_LISTS[seeds]) == FAMILY_DIGESTS[case]


def test_generated_family_matches_with_the_numpy_reference() -> None:
    """The reference path on the family that uses every step (ridges and dead ends too)."""
    with scene_jit.numpy_only():
        assert (
            family_digest("cluttered-96", SEEDS_20) == FAMILY_DIGESTS[("cluttered-96", "SEEDS_20")]
        )


@pytest.mark.parametrize("name", sorted(BUILTIN_DIGESTS))
def test_builtin_layouts_match_the_recorded_digests(name, mode) -> None:
    assert scene_digest(builtin_scene(name)) == BUILTIN_DIGESTS[name]


@pytest.mark.parametrize("case", sorted(OTHER_DIGESTS))
def test_generator_arguments_match_the_recorded_digests(case, mode) -> None:
    assert scene_digest(_other(case)) == OTHER_DIGESTS[case]


@pytest.mark.parametrize("name", sorted(SCENARIO_DIGESTS))
def test_scenario_files_match_the_recorded_digests(name, mode) -> None:
    assert scene_digest(load_scene(SCENARIOS / name)) == SCENARIO_DIGESTS[name]


@pytest.mark.parametrize("case", sorted(NOISE_DIGESTS))
def test_noise_tables_match_the_recorded_digests(case) -> None:
    assert _noise_digest(*case) == NOISE_DIGESTS[case]


def test_noise_tables_equal_numpys_standard_normal_draws() -> None:
    for seed in (1, 2, 3, 2**40 + 17, 2**63 - 5):
        for size in (1 << 18, 4097, 3):
            got = make_noise_table(np.random.default_rng(seed), size)
            ref = np.random.default_rng(seed).standard_normal(size, dtype=np.float32)
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, ref)
    assert make_noise_table(np.random.default_rng(0), 0) is None


def test_noise_table_kernel_gives_numpys_values_and_generator_state() -> None:
    """The numba ziggurat against numpy's own draws (``jit.numpy_only``), over tables that go
    through the tail and wedge branches, with the generator's state after each call."""
    from numba.np.random import _constants as zig

    from usarteam.world import jit

    tails = wedges = 0
    reuse = np.empty(1 << 16, dtype=np.float32)
    for seed in range(12):
        words = np.random.default_rng(seed).bit_generator.random_raw(1 << 15).view(np.uint32)
        idx = words & 0xFF
        slow = ((words >> 9) & 0x7FFFFF) >= zig.ki_float[idx]
        tails += int((slow & (idx == 0)).sum())
        wedges += int((slow & (idx > 0)).sum())
        for size in (1 << 16, 3, 1):
            r_jit, r_np = np.random.default_rng(seed), np.random.default_rng(seed)
            r_jit.random()  # a generator that has drawn before
            r_np.random()
            got = make_noise_table(r_jit, size, out=reuse if size == 1 << 16 else None)
            with jit.numpy_only():
                ref = make_noise_table(r_np, size)
            np.testing.assert_array_equal(got, ref)
            assert r_jit.bit_generator.state == r_np.bit_generator.state
            # A generator holding a buffered 32-bit half: the kernel starts from it, as numpy.
            np.testing.assert_array_equal(
                make_noise_table(r_jit, 5), r_np.standard_normal(5, dtype=np.float32)
            )
    assert tails > 0 and wedges > 0


def test_kernel_round3_is_pythons_round() -> None:
    from usarteam.scene import kernels

    rng = np.random.default_rng(2026)
    values = [
        *rng.uniform(0.0, 3.0, 20_000).tolist(),
        *rng.uniform(0.1, 0.3, 20_000).tolist(),
        *(k / 16 for k in range(1, 64, 2)),  # exact ties: 1000 x = n + 0.5
        *(np.nextafter(k / 16, 0.0) for k in range(1, 64, 2)),
        *(np.nextafter(k / 16, 1.0) for k in range(1, 64, 2)),
        *(k / 1000 for k in range(0, 3001)),
        *((k + 0.5) / 1000 for k in range(0, 3000)),
        0.0,
        0.6,
        1e-9,
    ]
    got = [kernels.round3(float(v)) for v in values]
    assert got == [round(float(v), 3) for v in values]

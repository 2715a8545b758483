"""A generated scene's sub-scenes, doorways, rubble objects and distractors are built on
first read (``Deferred``): to its users each field behaves as the tuple it holds."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import pytest

from usarteam.scene import builtin_scene, jit
from usarteam.scene.types import Deferred, Distractor, Doorway, RubbleObject, Scene, SubScene


def test_deferred_objects_read_as_the_reference_tuple() -> None:
    scene = builtin_scene("default", 12_345)
    with jit.numpy_only():
        ref = builtin_scene("default", 12_345)
    objects = scene.objects
    assert type(objects) is tuple and objects and all(type(o) is RubbleObject for o in objects)
    assert objects == ref.objects
    assert scene.objects is objects  # built once, then kept
    assert [f.name for f in dataclasses.fields(Scene)][10] == "objects"


@pytest.mark.parametrize(
    ("field", "record"),
    [("subscenes", SubScene), ("doorways", Doorway), ("distractors", Distractor)],
)
def test_deferred_records_read_as_the_reference_tuple(field: str, record: type) -> None:
    for seed in (12_350, 12_351, 12_352):
        scene = builtin_scene("default", seed)
        assert type(scene.__dict__[f"_{field}_deferred"]) is Deferred  # not built yet
        with jit.numpy_only():
            ref = builtin_scene("default", seed)
        value = getattr(scene, field)
        assert type(value) is tuple and all(type(r) is record for r in value)
        assert value == getattr(ref, field)
        assert getattr(scene, field) is value  # built once, then kept
        assert getattr(pickle.loads(pickle.dumps(scene)), field) == value
    assert scene.hall_region == len(ref.subscenes)


def test_deferred_objects_survive_copies_and_stay_frozen() -> None:
    for reads_first in (False, True):
        scene = builtin_scene("default", 12_346)
        if reads_first:
            assert scene.objects
        for other in (
            pickle.loads(pickle.dumps(scene)),
            copy.copy(scene),
            copy.deepcopy(scene),
            dataclasses.replace(scene, name="other"),
        ):
            assert other.objects == builtin_scene("default", 12_346).objects
        with pytest.raises(dataclasses.FrozenInstanceError):
            scene.objects = ()  # type: ignore[misc]
    assert "objects=(RubbleObject(" in repr(builtin_scene("default", 12_347))


def test_scene_takes_a_tuple_or_a_deferred_tuple() -> None:
    scene = builtin_scene("default", 12_348)
    objects = scene.objects
    given = dataclasses.replace(scene, objects=Deferred(lambda: objects[:2]))
    assert given.objects == objects[:2]
    assert dataclasses.replace(scene, objects=objects[:3]).objects == objects[:3]


def test_padded_albedo_is_built_on_first_read() -> None:
    import numpy as np

    from usarteam.world.sensors import OUTSIDE_HEIGHT_M, PaddedHeights

    scene = builtin_scene("default", 12_349)
    pad = 7
    heights = PaddedHeights.from_scene(scene, pad)
    assert type(heights.__dict__["_albedo_flat_deferred"]) is Deferred
    ref = np.pad(scene.albedo, ((pad, pad), (pad, pad), (0, 0))).reshape(-1, 3)
    np.testing.assert_array_equal(heights.albedo_flat, ref)
    assert heights.albedo_flat is heights.albedo_flat
    flat = np.pad(scene.heightmap_m, pad, constant_values=OUTSIDE_HEIGHT_M).ravel()
    np.testing.assert_array_equal(heights.flat, flat)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(heights)).albedo_flat, ref)

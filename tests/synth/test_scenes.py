"""Scene sampling of the synthetic corpus: determinism, geometry, shapes, object pools, splits."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from goalgrasp.objects import builtin_pool, list_gso_objects, load_pool_object, place_object
from goalgrasp.synth import (
    STATURE_M,
    VALIDATION_BUILTINS,
    object_split,
    sample_scene,
    sample_shapes,
    scene_at,
    scene_stream,
    split_of,
)
from goalgrasp.synth.scenes import (
    AGE,
    EDGE_INSET_M,
    HIGH_TOP_M,
    LOW_TOP_M,
    MUSCLE,
    PROPORTIONS,
    WEIGHT,
)

SEED = 11
N = 200


@pytest.fixture(scope="module")
def pool():
    return builtin_pool()


@pytest.fixture(scope="module")
def scenes(pool, anny_body):
    return list(scene_stream(pool, N, SEED, anny_body))


@pytest.fixture(scope="module")
def meshes(pool):
    return {entry.source: load_pool_object(entry) for entry in pool}


def assert_same_scene(a, b):
    for key in a.__dataclass_fields__:
        x, y = getattr(a, key), getattr(b, key)
        if key == "stature":  # float32 body-model sums may differ in the last bit by batch
            assert abs(x - y) < 1e-5
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), key
        else:
            assert x == y, key


def test_deterministic_per_seed_and_index(pool, scenes, anny_body):
    assert [s.index for s in scenes] == list(range(N))
    assert all(s.seed == SEED for s in scenes)
    for i in (0, 17, 199):
        assert_same_scene(scene_at(pool, SEED, i, anny_body), scenes[i])
    for i in (5, 3, 1):  # any order
        assert_same_scene(scene_at(pool, SEED, i, anny_body), scenes[i])
    resumed = list(scene_stream(pool, 10, SEED, anny_body, start=60))
    for scene in resumed:
        assert_same_scene(scene, scenes[scene.index])
    other = scene_at(pool, SEED + 1, 0, anny_body)
    assert not np.array_equal(other.object_position, scenes[0].object_position)


def test_sample_scene_matches_stream(pool, scenes, meshes, anny_body):
    i = 42
    rng = np.random.default_rng([SEED, i])
    entry = pool[int(rng.integers(len(pool)))]
    scene = sample_scene(meshes[entry.source], entry.source, rng, anny_body,
                         object_split(entry.source), seed=SEED, index=i)
    assert_same_scene(scene, scenes[i])


def _footprint(scene):
    lo = scene.support_centre[:2] - scene.support_size[:2] / 2
    hi = scene.support_centre[:2] + scene.support_size[:2] / 2
    return lo, hi


def test_object_rests_on_support_inside_footprint(scenes, meshes):
    for scene in scenes:
        placed = place_object(meshes[scene.object_source], scene.object_position,
                              scene.object_yaw)
        assert scene.support_centre[2] == pytest.approx(scene.support_size[2] / 2)
        assert float(placed.vertices[:, 2].min()) == pytest.approx(scene.support_top, abs=1e-5)
        assert scene.object_position[2] == pytest.approx(scene.support_top, abs=1e-6)
        lo, hi = _footprint(scene)
        assert (placed.vertices[:, :2] >= lo - 1e-6).all()
        assert (placed.vertices[:, :2] <= hi + 1e-6).all()
        np.testing.assert_allclose(scene.object_pose, placed.pose, atol=1e-6)


def test_object_in_edge_band_and_approach_direction(scenes):
    sides = set()
    for scene in scenes:
        a = scene.approach_direction
        assert a.dtype == np.float32 and a[2] == 0.0
        assert float(np.linalg.norm(a)) == pytest.approx(1.0)
        sides.add(tuple(a.tolist()))
        edge = scene.edge_point
        lo, hi = _footprint(scene)
        # The edge point lies on the footprint's boundary, a step back from it is outside.
        assert (edge[:2] >= lo - 1e-5).all() and (edge[:2] <= hi + 1e-5).all()
        outside = edge[:2] - 0.3 * a[:2]
        assert ((outside < lo) | (outside > hi)).any()
        to_object = scene.object_position[:2] - outside
        assert float(to_object @ a[:2]) > 0.3
        inset = float((scene.object_position[:2] - edge[:2]) @ a[:2])
        assert EDGE_INSET_M[0] - 1e-5 <= inset <= EDGE_INSET_M[1] + 1e-5
        assert -1e-5 < float(np.abs(to_object - (to_object @ a[:2]) * a[:2]).max()) < 1e-5
    assert len(sides) == 4


def test_support_heights_and_low_share(scenes):
    tops = np.array([s.support_top for s in scenes])
    low = np.array([s.low_surface for s in scenes])
    assert 0.06 <= low.mean() <= 0.26
    assert ((tops[low] >= LOW_TOP_M[0] - 1e-6) & (tops[low] <= LOW_TOP_M[1] + 1e-6)).all()
    high = tops[~low]
    assert ((high >= HIGH_TOP_M[0] - 1e-6) & (high <= HIGH_TOP_M[1] + 1e-6)).all()
    assert high.max() - high.min() > 0.3


def test_yaw_and_splits_recorded(scenes):
    yaws = np.array([s.object_yaw for s in scenes])
    assert (yaws >= -np.pi).all() and (yaws < np.pi).all() and yaws.std() > 1.0
    for scene in scenes:
        assert scene.split == object_split(scene.object_source)
    assert {s.split for s in scenes} == {"train", "validation"}
    json.dumps(scenes[0].to_dict())


def test_sampled_shapes(anny_body):
    shapes = sample_shapes(anny_body, 48, np.random.default_rng(3))
    assert shapes.shape == (48, 6) and shapes.dtype == np.float32
    statures = anny_body.heights(torch.from_numpy(shapes)).numpy()
    assert (statures >= STATURE_M[0]).all() and (statures <= STATURE_M[1]).all()
    assert statures.min() < 1.60 and statures.max() > 1.85  # spread across the range
    assert np.histogram(statures, bins=3, range=STATURE_M)[0].min() >= 8
    gender = shapes[:, 0]
    assert (gender < 0.3).sum() >= 4 and (gender > 0.7).sum() >= 4  # both genders
    for column, (lo, hi) in ((1, AGE), (2, MUSCLE), (3, WEIGHT), (5, PROPORTIONS)):
        assert (shapes[:, column] >= lo).all() and (shapes[:, column] <= hi).all()
    assert ((shapes[:, 4] >= 0) & (shapes[:, 4] <= 1)).all()
    again = sample_shapes(anny_body, 48, np.random.default_rng(3))
    assert np.array_equal(shapes, again)


def test_scene_statures_measured(scenes, anny_body):
    shapes = torch.from_numpy(np.stack([s.shape for s in scenes[:32]]))
    measured = anny_body.heights(shapes).numpy()
    np.testing.assert_allclose([s.stature for s in scenes[:32]], measured, atol=1e-5)
    assert all(STATURE_M[0] <= s.stature <= STATURE_M[1] for s in scenes)


def test_non_anny_body_refused(pool, meshes):
    class FakeSMPLX:
        name = "smplx"

    with pytest.raises(ValueError, match="SMPL-X shape sampling is not supported yet"):
        sample_shapes(FakeSMPLX(), 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="SMPL-X shape sampling is not supported yet"):
        next(iter(scene_stream(pool, 1, 0, FakeSMPLX())))


def test_stream_argument_errors(pool, anny_body):
    with pytest.raises(ValueError, match="objects is empty"):
        scene_stream([], 3, 0, anny_body)
    with pytest.raises(ValueError, match="seed must be a non-negative int, got -1"):
        scene_stream(pool, 3, -1, anny_body)
    with pytest.raises(ValueError, match="split must be one of"):
        sample_scene(load_pool_object(pool[0]), pool[0].source, np.random.default_rng(0),
                     anny_body, "dev")


def test_builtin_pool_split(pool):
    splits = {entry.name: object_split(entry.source) for entry in pool}
    assert {n for n, s in splits.items() if s == "validation"} == set(VALIDATION_BUILTINS)
    assert set(VALIDATION_BUILTINS) == {"wineglass", "banana"}
    assert all(entry.path is None and entry.source == f"builtin:{entry.name}" for entry in pool)


def test_split_rule_is_fixed():
    # SHA-1 first byte mod 10 == 0 -> validation, by name alone (also for absent objects).
    assert split_of("Lactoferrin") == "validation"
    assert split_of("5_HTP") == "train"
    assert split_of("An_Object_Not_In_Any_Folder") == split_of("An_Object_Not_In_Any_Folder")
    assert object_split("gso:Lactoferrin") == "validation"
    assert object_split("/some/where/Lactoferrin.ply") == "validation"
    names = [f"object_{i}" for i in range(2000)]
    share = np.mean([split_of(n) == "validation" for n in names])
    assert 0.08 < share < 0.125
    with pytest.raises(ValueError, match="non-empty string"):
        split_of("")


def test_gso_split_proportions(gso_dir: Path):
    index = json.loads((gso_dir / "index.json").read_text())
    names = [e["name"] for e in index]
    share = np.mean([split_of(n) == "validation" for n in names])
    assert 0.05 <= share <= 0.20
    pool = list_gso_objects(gso_dir)
    assert len(pool) == len(names)  # every shipped object is present and hand-sized
    assert [e.name for e in pool] == sorted(names)
    assert all(e.source == f"gso:{e.name}" and e.path.is_file() for e in pool)


def test_gso_scenes(gso_dir: Path, anny_body):
    pool = list_gso_objects(gso_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a few scans are not watertight
        scenes = list(scene_stream(pool, 6, 5, anny_body))
        for scene in scenes:
            entry = next(e for e in pool if e.source == scene.object_source)
            placed = place_object(load_pool_object(entry), scene.object_position,
                                  scene.object_yaw)
            lo, hi = _footprint(scene)
            assert (placed.vertices[:, :2] >= lo - 1e-6).all()
            assert (placed.vertices[:, :2] <= hi + 1e-6).all()
            assert float(placed.vertices[:, 2].min()) == pytest.approx(scene.support_top,
                                                                       abs=1e-5)
            assert scene.split == split_of(entry.name)

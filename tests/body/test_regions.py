"""Vertex regions: sizes, containment, anatomy, determinism and the cache."""

import json

import numpy as np
import pytest
import torch

from goalgrasp.body import regions as regions_mod
from goalgrasp.body.regions import (
    BODY_SAMPLE_COUNTS,
    FINGERS,
    VertexRegions,
    compute_regions,
    farthest_point_sampling,
)


def _rest_vertices(body):
    with torch.no_grad():
        return body.rest(body.default_shape()).vertices[0].double().numpy()


def test_sizes_and_containment(anny_body):
    r = anny_body.regions
    assert len(r.body_sample) == sum(BODY_SAMPLE_COUNTS.values()) == 400
    assert len(torch.unique(r.body_sample)) == 400
    assert len(r.right_hand_sample) == 99
    assert set(r.right_hand_sample.tolist()) <= set(r.right_hand.tolist())
    assert set(r.right_hand_sample.tolist()) <= set(r.body_sample.tolist())
    assert not set(r.right_hand.tolist()) & set(r.left_hand.tolist())
    assert set(r.right_sole.tolist()) <= set(r.right_foot.tolist())
    for finger in FINGERS:
        ids = set(r.right_fingers[finger].tolist())
        assert len(ids) > 50 and ids <= set(r.right_hand.tolist())
    assert not set(r.right_fingers["thumb"].tolist()) & set(r.right_fingers["index"].tolist())


def test_anatomy(anny_body):
    """Right hand on the body's right (-x), soles lowest, the head pair front faces -y."""
    v = _rest_vertices(anny_body)
    r = anny_body.regions
    assert v[r.right_hand, 0].mean() < -0.3 and v[r.left_hand, 0].mean() > 0.3
    assert v[r.right_sole, 2].max() < v[:, 2].min() + 0.025
    back, front = v[r.head_pair.numpy()]
    direction = (front - back) / np.linalg.norm(front - back)
    assert direction @ np.array([0.0, -1.0, 0.0]) > 0.95
    assert v[:, 2].max() - 0.3 < front[2] < v[:, 2].max()
    # The fingertips are sampled: FPS reaches the far ends of the hand.
    hand = v[r.right_hand]
    assert v[r.right_hand_sample, 0].min() < hand[:, 0].min() + 0.01


def test_deterministic_and_cached(anny_body, tmp_path, monkeypatch):
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    args = (_rest_vertices(anny_body), anny_body.faces.numpy(),
            anny_body.skin_weights.double().numpy(), anny_body.skin_indices.numpy(),
            anny_body.joint_names, anny_body.roles.region_parts())
    first = regions_mod.load_or_compute_regions("anny-test", *args)
    files = list((tmp_path / "regions").glob("anny-test-*.json"))
    assert len(files) == 1
    assert first.same_as(compute_regions(*args))
    assert first.same_as(anny_body.regions)
    # A damaged cache entry is recomputed, not trusted.
    files[0].write_text("{broken")
    assert regions_mod.load_or_compute_regions("anny-test", *args).same_as(first)
    assert json.loads(files[0].read_text())["head_pair"] == first.head_pair.tolist()


def test_round_trip_through_dict(anny_body):
    r = anny_body.regions
    again = VertexRegions.from_dict(json.loads(json.dumps(r.to_dict())))
    assert again.same_as(r)


def test_missing_part_is_named(anny_body):
    parts = anny_body.roles.region_parts()
    del parts["head"]
    with pytest.raises(ValueError, match=r"lacks the parts \['head'\]"):
        compute_regions(_rest_vertices(anny_body), anny_body.faces.numpy(),
                        anny_body.skin_weights.double().numpy(),
                        anny_body.skin_indices.numpy(), anny_body.joint_names, parts)


def test_farthest_point_sampling_on_a_line():
    points = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0]])
    assert farthest_point_sampling(points, 3, start=0).tolist() == [0, 3, 2]
    with pytest.raises(ValueError, match="cannot sample 5 points from 4"):
        farthest_point_sampling(points, 5, start=0)

"""Naturalness points of a body-model motion: roles from body.roles, the toe points of the
retargeting, the figures at the grasp frame."""

from __future__ import annotations

import math

import numpy as np
import torch

from goalgrasp.metrics.body_naturalness import (
    ROW_KEYS,
    body_naturalness,
    body_points,
    naturalness_row,
    toe_vertex_ids,
)
from goalgrasp.metrics.naturalness import REQUIRED_ROLES
from tests.conftest import scripted_motion


def test_toe_points_are_the_retargetings(anny_body):
    from goalgrasp.synth.mocap_transfer import anny_reference

    shape = anny_body.default_shape()
    ref = anny_reference(anny_body, shape)
    for k, ids in enumerate(toe_vertex_ids(anny_body, shape)):
        assert torch.equal(ids.sort().values, ref.sole_ids[ref.toe_ids[k]].sort().values)


def test_points_roles_and_figures_at_the_grasp(anny_body):
    m = scripted_motion(anny_body, frames=20)
    points, roles, soles = body_points(anny_body, m.joints, m.vertices)
    j = len(anny_body.joint_names)
    assert points.shape == (20, j + 2, 3) and set(REQUIRED_ROLES) <= set(roles)
    assert roles["left_toe"] == j and roles["left_knee"] == anny_body.roles.index("knee", "left")
    assert soles.shape[1] == len(anny_body.regions.left_sole) + len(anny_body.regions.right_sole)
    # The toe point is ahead of the ankle (the standing body faces +x) and lower.
    toe, ankle = points[0, roles["right_toe"]], points[0, roles["right_ankle"]]
    assert toe[0] > ankle[0] + 0.08 and toe[2] < ankle[2]
    fig = body_naturalness(anny_body, m.joints, m.vertices, m.fps, frame=19)
    assert fig["stance_width_at_frame_m"] > 0 and fig["trunk_lateral_lean_at_frame_deg"] < 5
    assert math.isnan(body_naturalness(anny_body, m.joints, m.vertices, m.fps)[
        "head_roll_at_frame_deg"])
    row = naturalness_row(fig)
    assert set(ROW_KEYS) < set(row) and np.isfinite(row["stance_width_grasp_m"])
    assert naturalness_row({})["alternating_pairs"] == 0.0

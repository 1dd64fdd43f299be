"""Naturalness points and figures of a body-model motion (DESIGN §9, "Naturalness").

:func:`goalgrasp.metrics.naturalness.naturalness_figures` reads named points; a body model
gives them from its joint roles (``body.roles``): the root joint (pelvis), hips, knees, ankles,
the first neck joint (neck base), the head, the eyes and the wrists, plus one **toe point** per
foot that a skeleton's toe joint stands for: the mean of the sole vertices within
:data:`TOE_DEPTH` of the sole's front in the rest pose (rigid with the foot; the same points
``goalgrasp.synth.mocap_retarget.retarget_points`` uses). Foot sliding and the lowest point are
measured on the sole vertices.

Beside the walking medians, :func:`body_naturalness` gives the trunk lean and the head roll at
one frame (the grasp frame), the figures the corpus targets are written for.

Conventions (DESIGN §2): world +z up, meters, degrees; arrays (numpy or torch) at any ``fps``.
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp.body import BodyModel
from goalgrasp.metrics._arrays import ArrayLike, as_numpy
from goalgrasp.metrics.naturalness import head_roll, naturalness_figures, trunk_lean

__all__ = ["TOE_DEPTH", "ROW_KEYS", "toe_vertex_ids", "body_points", "body_naturalness",
           "sequence_naturalness", "naturalness_row"]

TOE_DEPTH = 0.03
"""Meters behind the sole's front within which sole vertices make the toe point."""
ROW_KEYS = {
    "stance_width_walk_m": "stance_width_m",
    "stance_width_grasp_m": "stance_width_at_frame_m",
    "peak_knee_flexion_deg": "peak_knee_flexion_deg",
    "trunk_lateral_lean_walk_deg": "trunk_lateral_lean_deg",
    "trunk_lateral_lean_grasp_deg": "trunk_lateral_lean_at_frame_deg",
    "trunk_forward_lean_grasp_deg": "trunk_forward_lean_at_frame_deg",
    "head_roll_walk_deg": "head_roll_deg",
    "head_roll_grasp_deg": "head_roll_at_frame_deg",
    "arm_swing_m": "arm_swing_m",
    "foot_strikes": "n_strikes",
    "alternation": "alternation",
    "double_support_share": "double_support_share",
    "walking_speed_m_s": "walk_speed_m_s",
}
"""Row key (evaluation rows, the corpus report) -> key of the naturalness figures ("walk":
median over the walking frames, "grasp": at the grasp frame, :func:`body_naturalness`)."""


def toe_vertex_ids(body: BodyModel, shape: ArrayLike | None = None
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Full-mesh vertex ids of the left and right toe points (module docstring).

    Args:
        body: the backend (its sole regions; the rest frame faces -y).
        shape: optional (S,) or (1, S) body shape (default ``body.default_shape()``).
    """
    regions = body.regions
    s = body.default_shape() if shape is None else torch.as_tensor(shape).reshape(1, -1)
    with torch.no_grad():
        rest = body.rest(s.to(body.dtype))
        out = body.pose(rest, body.identity_pose(1).to(body.dtype),
                        torch.zeros(1, 3, dtype=body.dtype))
    verts = out.vertices[0]
    ids = []
    for sole in (regions.left_sole, regions.right_sole):
        sole = sole.long()
        along = -verts[sole, 1]  # forward coordinate of the rest frame
        ids.append(sole[along >= along.max() - TOE_DEPTH])
    return ids[0], ids[1]


def body_points(body: BodyModel, joints: ArrayLike, vertices: ArrayLike,
                toe_ids: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[np.ndarray, dict[str, int], np.ndarray]:
    """The naturalness points of a body-model motion.

    Args:
        body: the backend (``body.roles``, ``body.regions``).
        joints: (T, J, 3) joint positions in ``body.joint_names`` order, meters.
        vertices: (T, V, 3) full-mesh vertices, meters.
        toe_ids: (left, right) toe vertex ids (default :func:`toe_vertex_ids` of the default
            shape).
    Returns:
        ``(points, roles, soles)``: (T, J + 2, 3) the joints then the left and right toe
        points; role -> index for ``naturalness_figures``; (T, n, 3) both soles' vertices.
    """
    roles_ = getattr(body, "roles", None)
    if roles_ is None:
        raise ValueError(f"body {body.name!r} has no joint roles (body.roles); the naturalness "
                         "figures need its hips, knees, ankles, neck, eyes and wrists.")
    j, v = as_numpy(joints).astype(np.float64), as_numpy(vertices).astype(np.float64)
    if j.ndim != 3 or v.ndim != 3 or len(j) != len(v):
        raise ValueError(f"joints (T, J, 3) and vertices (T, V, 3) must share T, got {j.shape} "
                         f"and {v.shape}.")
    left, right = toe_ids if toe_ids is not None else toe_vertex_ids(body)
    toes = np.stack([v[:, left.numpy()].mean(1), v[:, right.numpy()].mean(1)], axis=1)
    n = j.shape[1]
    roles = {"pelvis": roles_.index("root"), "neck_base": int(roles_.ids("neck")[0]),
             "head": roles_.index("head"), "left_toe": n, "right_toe": n + 1}
    for side in ("left", "right"):
        for role in ("hip", "knee", "ankle", "wrist", "eye"):
            roles[f"{side}_{role}"] = roles_.index(role, side)
    soles = torch.cat([body.regions.left_sole, body.regions.right_sole]).long().numpy()
    return np.concatenate([j, toes], axis=1), roles, v[:, soles]


def body_naturalness(body: BodyModel, joints: ArrayLike, vertices: ArrayLike, fps: float,
                     frame: int | None = None,
                     toe_ids: tuple[torch.Tensor, torch.Tensor] | None = None
                     ) -> dict[str, float]:
    """:func:`~goalgrasp.metrics.naturalness.naturalness_figures` of a body-model motion
    (lowest points and foot sliding on the sole vertices), plus the figures at ``frame``:
    ``trunk_lateral_lean_at_frame_deg``, ``trunk_forward_lean_at_frame_deg`` and
    ``head_roll_at_frame_deg`` (absolute angles; NaN without ``frame``).

    Args:
        body: the backend.
        joints: (T, J, 3) joint positions, meters, T >= 2.
        vertices: (T, V, 3) full-mesh vertices, meters.
        fps: frames per second.
        frame: the frame (e.g. the grasp frame) of the ``*_at_frame_*`` figures.
        toe_ids: as for :func:`body_points`.
    """
    points, roles, soles = body_points(body, joints, vertices, toe_ids)
    figures = naturalness_figures(points, roles, fps, frame=frame, lowest=soles)
    nan = float("nan")
    lean = trunk_lean(points, roles)[frame] if frame is not None else (nan, nan)
    figures["trunk_lateral_lean_at_frame_deg"] = float(abs(lean[0]))
    figures["trunk_forward_lean_at_frame_deg"] = float(abs(lean[1]))
    figures["head_roll_at_frame_deg"] = (float(abs(head_roll(points, roles)[frame]))
                                         if frame is not None else nan)
    return figures


def sequence_naturalness(seq, body: BodyModel) -> dict[str, float]:
    """:func:`body_naturalness` of a sequence's parameters (``rotations`` (T, J, 3, 3),
    ``translation`` (T, 3), ``shape`` (S,), ``fps``, ``grasp_frame``), posed by ``body``
    without gradients, at its grasp frame."""
    with torch.no_grad():
        out = body(torch.as_tensor(seq.rotations, dtype=body.dtype),
                   torch.as_tensor(seq.translation, dtype=body.dtype),
                   torch.as_tensor(seq.shape, dtype=body.dtype)[None])
    frame = min(max(int(seq.grasp_frame), 0), out.joints.shape[0] - 1)
    return body_naturalness(body, out.joints, out.vertices, seq.fps, frame,
                            toe_vertex_ids(body, seq.shape))


def naturalness_row(figures: dict[str, float]) -> dict[str, float]:
    """The :data:`ROW_KEYS` of naturalness figures (missing ones NaN), plus
    ``alternating_pairs``: consecutive foot strikes by alternating feet, alternation x
    (strikes - 1), 0 with fewer than two strikes."""
    out = {key: float(figures.get(source, float("nan"))) for key, source in ROW_KEYS.items()}
    n, alt = out["foot_strikes"], out["alternation"]
    out["alternating_pairs"] = float(round(alt * (n - 1))) if np.isfinite(alt) and n >= 2 \
        else 0.0
    return out

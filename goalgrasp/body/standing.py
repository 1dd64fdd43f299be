"""A natural standing pose for any body shape, placed on the ground (z = 0).

The pose, built on the backend's identity (reference) pose, joint roles from ``body.roles``:

* **legs**: each leg turns at the hip so that the ankle stands under the hip: the ankle
  joints :data:`STANCE_RATIO` times the hip joints' separation apart, the ankle's fore-aft
  offset from the hip kept from the reference pose; the knee bends by :data:`KNEE_FLEX`
  (forward, in the plane of hip, ankle and the body's forward direction);
* **feet**: each ankle counter-rotates so the sole is level (its plane fit horizontal) and the
  toes point forward, turned out by :data:`TOE_OUT` (preferred quiet stance: about 14° between
  the feet, heels about 0.17 m apart; McIlroy & Maki 1997, Clin. Biomech. 12(1):66-70);
* **arms**: the upper arm points down, :data:`ARM_ABDUCTION` out to the side and
  :data:`ARM_FORWARD` forward, the elbows slightly bent (:data:`ELBOW_FLEX`);

then the lowest sole vertex touches z = 0, the root stands above ``position`` and the body faces
``heading``. Anny's reference pose is an A-pose with the ankles 0.39 m apart for hips 0.23 m
apart; this pose brings them under the hips.

Measured (:func:`stance_figures`, Anny, float32; ``tests/body/test_standing.py`` checks them):
separations between the joint centres, knee angle between thigh and shank, sole tilt of the
sole plane fit from horizontal, toe-out of the footprint's long axis, outward positive; the same
on both sides::

    body (gender, age, muscle, weight, height, proportions)  stature  hips     ankles   knee
    default (0.5, 0.72, 0.5, 0.5, 0.5, 0.5)                  1.83 m   0.230 m  0.196 m  4.0°
    short   (0.5, 0.72, 0.5, 0.5, 0.239, 0.5)                1.55 m   0.208 m  0.177 m  4.0°
    tall    (0.5, 0.72, 0.5, 0.5, 0.606, 0.5)                1.95 m   0.240 m  0.204 m  4.0°
    heavy   (0.5, 0.72, 0.3, 1.0, 0.5, 0.5)                  1.83 m   0.228 m  0.194 m  4.0°

with sole tilt 0.00° and toe-out 7.0° for all four (the reference A-pose: ankles 0.393 m
apart, knees 8.2°). The heavy body's inner thighs meet near the crotch (about 3 mm overlap
when measured with the ankles at the hips' separation; the stance is narrower now).
On a body whose legs differ in length (the synthetic SMPL-X files' random shapes) the lower
sole is lifted to the other by bending that knee more, so both soles touch z = 0.

Heading convention (CLI and everywhere, :mod:`goalgrasp.rotations`): radians about +z,
0 = facing +x, counter-clockwise. Every backend's rest body faces -y, so heading 0 is a +90°
turn of the root about z (:func:`goalgrasp.rotations.heading_rotation`).
"""

from __future__ import annotations

import math
from typing import Literal

import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.base import FORWARD, BodyModel, RestState
from goalgrasp.rotation_maps import rotvec_to_rotmat
from goalgrasp.rotations import heading_rotation, rotation_between, rotz

__all__ = ["standing_pose", "stance_figures", "sole_frames", "ARM_ABDUCTION", "ARM_FORWARD",
           "ELBOW_FLEX", "STANCE_RATIO", "KNEE_FLEX", "TOE_OUT"]

ARM_ABDUCTION = math.radians(9.0)
ARM_FORWARD = math.radians(4.0)
ELBOW_FLEX = math.radians(14.0)
#: Ankle-joint separation over hip-joint separation: the ankles just inside the hips (people
#: stand with the heels about 0.17 m apart, McIlroy & Maki 1997).
STANCE_RATIO = 0.85
#: Knee flexion: the angle between thigh (hip to knee) and shank (knee to ankle).
KNEE_FLEX = math.radians(4.0)
#: Out-toeing of each foot (half the 14° between the feet of McIlroy & Maki 1997).
TOE_OUT = math.radians(7.0)
#: Passes of the sole correction measured on the posed soles (skinning blends foot and shank).
_SOLE_PASSES = 2
#: Sole height difference below which the lower sole is not lifted, meters.
_LIFT_TOLERANCE_M = 1e-4
_SIDES = ("left", "right")


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def _apply(rotation: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return (rotation @ v[..., None])[..., 0]


def _arm_pose(body: BodyModel, rotations: torch.Tensor, joints: torch.Tensor) -> None:
    """Lower both arms and bend the elbows, in place on ``rotations`` (identity elsewhere)."""
    dtype, device = rotations.dtype, rotations.device
    forward = torch.tensor(FORWARD, dtype=dtype, device=device)
    down = torch.tensor([0.0, 0.0, -1.0], dtype=dtype, device=device)
    for side in _SIDES:
        u, lo, h = (body.roles.index(role, side) for role in ("shoulder", "elbow", "wrist"))
        outward = torch.tensor([-1.0 if side == "right" else 1.0, 0.0, 0.0], dtype=dtype,
                               device=device)  # +x is the body's left
        target = (down * math.cos(ARM_ABDUCTION) + outward * math.sin(ARM_ABDUCTION)
                  + forward * math.sin(ARM_FORWARD))
        target = (target / target.norm()).expand(joints.shape[0], 3)
        upper_rot = rotation_between(_unit(joints[:, lo] - joints[:, u]), target)
        rotations[:, u] = upper_rot
        # Forearm: from its reference direction (after the upper arm turned) to the upper arm's
        # direction bent forward by ELBOW_FLEX about the arm's lateral axis.
        axis = _unit(torch.linalg.cross(target, forward.expand_as(target)))
        bent = (rotvec_to_rotmat(axis * ELBOW_FLEX) @ target[..., None])[..., 0]
        forearm = (upper_rot @ _unit(joints[:, h] - joints[:, lo])[..., None])[..., 0]
        world = rotation_between(forearm, bent)
        # Local rotation of the forearm: its parents' chained rotation is upper_rot.
        rotations[:, lo] = upper_rot.transpose(-1, -2) @ world @ upper_rot


def sole_frames(soles: torch.Tensor, ankle: torch.Tensor) -> torch.Tensor:
    """Frames of feet from their sole vertices.

    Args:
        soles: (B, n, 3) one foot's sole vertices.
        ankle: (B, 3) that foot's ankle joint.
    Returns:
        (B, 3, 3) rotations whose columns are the toe direction (the footprint's long axis,
        pointing from the ankle towards the sole's centre), the lateral axis (normal x toe) and
        the sole normal (the plane fit's smallest principal axis, pointing up: +z).
    """
    centre = soles.mean(dim=1)
    axes = torch.linalg.svd(soles - centre[:, None], full_matrices=False).Vh  # (B, 3, 3) rows
    normal = axes[:, 2] * torch.where(axes[:, 2, 2:] < 0, -1.0, 1.0)
    toe = axes[:, 0] * torch.where(((centre - ankle) * axes[:, 0]).sum(-1, keepdim=True) < 0,
                                   -1.0, 1.0)
    toe = _unit(toe - (toe * normal).sum(-1, keepdim=True) * normal)
    return torch.stack([toe, torch.linalg.cross(normal, toe), normal], dim=-1)


def _leg_targets(body: BodyModel, joints: torch.Tensor, lift: torch.Tensor
                 ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Per side, target knee and ankle positions (B, 3) in the rest frame (module docstring);
    ``lift`` (B, 2) raises the left and right ankle by that much (meters, bending the knee)."""
    roles = body.roles
    hips = {s: joints[:, roles.index("hip", s)] for s in _SIDES}
    centre = (hips["left"] + hips["right"]) / 2
    forward = torch.tensor(FORWARD, dtype=joints.dtype, device=joints.device)
    out = {}
    for i, side in enumerate(_SIDES):
        hip, knee = hips[side], joints[:, roles.index("knee", side)]
        ankle = joints[:, roles.index("ankle", side)]
        thigh, shank = (knee - hip).norm(dim=-1), (ankle - knee).norm(dim=-1)
        reach = (thigh ** 2 + shank ** 2 + 2 * thigh * shank * math.cos(KNEE_FLEX)).sqrt()
        lateral = centre[:, 0] + STANCE_RATIO * (hip[:, 0] - centre[:, 0]) - hip[:, 0]
        fore = ankle[:, 1] - hip[:, 1]
        down = (reach ** 2 - lateral ** 2 - fore ** 2).clamp(min=0).sqrt() - lift[:, i]
        target_ankle = hip + torch.stack([lateral, fore, -down], dim=-1)
        reach = (target_ankle - hip).norm(dim=-1)
        u = _unit(target_ankle - hip)
        front = _unit(forward - (forward * u).sum(-1, keepdim=True) * u)
        along = (thigh ** 2 - shank ** 2 + reach ** 2) / (2 * reach)
        off = (thigh ** 2 - along ** 2).clamp(min=0).sqrt()
        out[side] = (hip + along[:, None] * u + off[:, None] * front, target_ankle)
    return out


def _stand_legs(body: BodyModel, rotations: torch.Tensor, joints: torch.Tensor,
                lift: torch.Tensor) -> dict[str, torch.Tensor]:
    """Turn hips and knees to :func:`_leg_targets`, in place on ``rotations`` (root identity);
    returns per side the chained (B, 3, 3) rotation of the ankle's parents."""
    roles = body.roles
    chained = {}
    for side, (target_knee, target_ankle) in _leg_targets(body, joints, lift).items():
        h, k, a = (roles.index(role, side) for role in ("hip", "knee", "ankle"))
        thigh_rot = rotation_between(_unit(joints[:, k] - joints[:, h]),
                                     _unit(target_knee - joints[:, h]))
        shank = _apply(thigh_rot, _unit(joints[:, a] - joints[:, k]))
        world = rotation_between(shank, _unit(target_ankle - target_knee))
        rotations[:, h] = thigh_rot
        rotations[:, k] = thigh_rot.transpose(-1, -2) @ world @ thigh_rot
        chained[side] = world @ thigh_rot
    return chained


def _level_feet(body: BodyModel, rest: RestState, rotations: torch.Tensor,
                chained: dict[str, torch.Tensor]) -> torch.Tensor:
    """Turn the ankles so the soles are level and toed out by :data:`TOE_OUT`, in place on
    ``rotations`` (root identity; ``rest`` holds the sole vertices); returns (B, 2) the left
    and right sole's lowest z."""
    roles = body.roles
    batch, dtype, device = rotations.shape[0], rotations.dtype, rotations.device
    zero = torch.zeros(batch, 3, dtype=dtype, device=device)
    forward = torch.tensor(FORWARD, dtype=dtype, device=device).expand(batch, 3)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=dtype, device=device).expand(batch, 3)
    rows = {s: torch.nonzero(torch.isin(rest.vertex_ids, getattr(body.regions, f"{s}_sole")
                                        .to(device)))[:, 0] for s in _SIDES}
    for _ in range(_SOLE_PASSES):
        posed = body.pose(rest, rotations, zero)
        for side in _SIDES:
            a = roles.index("ankle", side)
            frame = sole_frames(posed.vertices[:, rows[side]], posed.joints[:, a])
            out = TOE_OUT if side == "left" else -TOE_OUT  # +x is the body's left: turn out
            toe = _apply(rotz(torch.full((batch,), out, dtype=dtype, device=device)), forward)
            wanted = torch.stack([toe, torch.linalg.cross(up, toe), up], dim=-1)
            foot = wanted @ frame.transpose(-1, -2) @ chained[side] @ rotations[:, a]
            rotations[:, a] = chained[side].transpose(-1, -2) @ foot
    posed = body.pose(rest, rotations, zero).vertices
    return torch.stack([posed[:, rows[s], 2].min(dim=1).values for s in _SIDES], dim=1)


def _leg_pose(body: BodyModel, rest: RestState, rotations: torch.Tensor,
              joints: torch.Tensor) -> None:
    """Stand the legs and level the feet (module docstring), in place on ``rotations`` (root
    identity); a second pass lifts the lower sole to the other (a leg longer than its twin)."""
    lift = torch.zeros(rotations.shape[0], 2, dtype=rotations.dtype, device=rotations.device)
    for attempt in range(2):
        lowest = _level_feet(body, rest, rotations, _stand_legs(body, rotations, joints, lift))
        gap = lowest.amax(dim=1, keepdim=True) - lowest
        if attempt == 1 or float(gap.max()) < _LIFT_TOLERANCE_M:
            break
        lift = lift + gap


def standing_pose(
    body: BodyModel,
    shape: torch.Tensor,
    position: torch.Tensor | None = None,
    heading: torch.Tensor | None = None,
    legs: Literal["relaxed", "apose"] = "apose",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Standing pose with the soles on z = 0 (module docstring).

    Args:
        body: a body model.
        shape: (B, S) shapes.
        position: (B, 2) ground position (x, y) under the root joint, meters; default origin.
        heading: (B,) facing direction in radians (0 = +x, counter-clockwise); default 0.
        legs: ``"relaxed"``: ankles under the hips, knees nearly straight, soles level (module
            docstring); ``"apose"``: the backend's reference (A-pose) legs, the start pose the
            shipped networks and the current corpus were made with (the default until the
            corpus is rebuilt and the networks retrained on relaxed starts, issues 14 and 15).
    Returns:
        rotations (B, J, 3, 3) and translation (B, 3) for ``body(rotations, translation, shape)``.
    """
    check_shape("shape", shape, ("B", body.shape_dim))
    batch = shape.shape[0]
    dtype, device = shape.dtype, shape.device
    position = torch.zeros(batch, 2, dtype=dtype, device=device) if position is None else position
    heading = torch.zeros(batch, dtype=dtype, device=device) if heading is None else heading
    check_shape("position", position, (batch, 2))
    check_shape("heading", heading, (batch,))
    if legs not in ("relaxed", "apose"):
        raise ValueError(f"legs must be 'relaxed' or 'apose', got {legs!r}.")
    with torch.no_grad():
        rest = body.rest(shape, vertex_ids=body.regions.soles.to(device))
        rotations = body.identity_pose(batch).to(dtype)
        zero = torch.zeros(batch, 3, dtype=dtype, device=device)
        joints = body.pose(rest, rotations, zero).joints
        _arm_pose(body, rotations, joints)
        if legs == "relaxed":
            _leg_pose(body, rest, rotations, joints)
        rotations[:, 0] = heading_rotation(heading)
        soles = body.pose(rest, rotations, zero).vertices
        lowest = soles[..., 2].min(dim=1).values
    translation = torch.cat([position, -lowest[:, None]], dim=1)
    return rotations, translation


def stance_figures(
    body: BodyModel, rotations: torch.Tensor, translation: torch.Tensor, shape: torch.Tensor
) -> dict[str, torch.Tensor]:
    """Figures of a standing body, each (B,) (module docstring's table).

    Args:
        rotations: (B, J, 3, 3), translation: (B, 3), shape: (B, S) or (1, S).
    Returns:
        ``hip_separation_m`` and ``ankle_separation_m`` (between the joint centres, meters);
        per side (``_left``, ``_right``) ``knee_deg`` (angle between thigh and shank),
        ``sole_tilt_deg`` (the sole plane fit's normal from vertical), ``toe_out_deg`` (the
        footprint's long axis from the body's forward direction on the ground, outward
        positive) and ``sole_height_m`` (the sole's lowest vertex).
    """
    with torch.no_grad():
        out = body(rotations, translation, shape)
    roles, j, v = body.roles, out.joints, out.vertices
    forward = _apply(rotations[:, 0], torch.tensor(FORWARD, dtype=j.dtype, device=j.device))
    forward = _unit(forward * torch.tensor([1.0, 1.0, 0.0], dtype=j.dtype, device=j.device))
    left, right = roles.pair("hip")
    figures = {"hip_separation_m": (j[:, left] - j[:, right]).norm(dim=-1)}
    left, right = roles.pair("ankle")
    figures["ankle_separation_m"] = (j[:, left] - j[:, right]).norm(dim=-1)
    for side in _SIDES:
        h, k, a = (roles.index(role, side) for role in ("hip", "knee", "ankle"))
        cos = (_unit(j[:, k] - j[:, h]) * _unit(j[:, a] - j[:, k])).sum(-1)
        figures[f"knee_deg_{side}"] = cos.clamp(-1, 1).acos().rad2deg()
        soles = v[:, getattr(body.regions, f"{side}_sole")]
        frame = sole_frames(soles, j[:, a])
        figures[f"sole_tilt_deg_{side}"] = frame[:, 2, 2].clamp(-1, 1).acos().rad2deg()
        toe = frame[:, :, 0]
        sin = torch.linalg.cross(forward, toe)[:, 2]  # + turns towards the body's left
        angle = torch.atan2(sin, (forward * toe).sum(-1)).rad2deg()
        figures[f"toe_out_deg_{side}"] = angle if side == "left" else -angle
        figures[f"sole_height_m_{side}"] = soles[..., 2].min(dim=1).values
    return figures

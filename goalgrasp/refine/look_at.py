"""Head look-at (our addition to the paper): the neck and head turn toward the object.

The networks place the head loosely: the goal grasp's head direction is GNet's prediction, and
MNet's head looks ahead more than at the object on the way there (the head error of the
motions was 21-22° over their last second). People walking up to an object to take it look at
it, so after the refinements and foot planting this pass turns the neck and head of every
frame toward the object's centre, in closed form:

1. **Error.** Per frame, the head direction (front minus back head vertex, DESIGN §6) and the
   direction from the head's midpoint to the target, each as azimuth (about +z) and
   elevation.
2. **Turn.** The head is turned by ``weight(t)`` times the azimuth and elevation differences,
   each clamped (``max_yaw``, ``max_pitch``: a body facing away turns its head only so far);
   the weight rises from 0 at the first frame (the start pose is kept) to 1 after
   ``onset_s`` (smoothstep). Yaw about +z and pitch about the horizontal axis across the look
   direction leave the head's roll as it was. The azimuth of a target nearly straight below
   (or above) the head is ill-defined and swings as the head passes over it, so the yaw fades
   out as the target's elevation goes from ``steep_deg`` to ``vertical_deg``. The turn is
   smoothed over time (a Gaussian of ``smooth_frames``), so that a head that lurches past the
   object (it happens at a few refined goal frames) is not whipped round with it.
3. **Joints.** The turn ``D`` (a world rotation) is shared equally by the neck joints and the
   head: each of the ``m`` joints takes ``D^(1/m)``, applied in the world frame at its own
   pivot (``R_j <- F_p^T D^(1/m) F_p R_j``, ``F_p`` the chained rotation of its parent), so
   the head's direction turns by exactly ``D``. Turning about the neck moves the head's
   midpoint a little, so the error is measured again and the turn repeated ``passes`` times.

Nothing else moves: the hands, the feet and the trunk depend on no neck joint. Conventions
(DESIGN §2): world frame, meters, +z up, radians inside, degrees in the config.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from goalgrasp._checks import check_shape
from goalgrasp.body import BodyModel
from goalgrasp.features import repeat_rest
from goalgrasp.refine.smoothing import gaussian_smooth, smoothstep
from goalgrasp.rotation_maps import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = ["LookAtConfig", "look_at"]


@dataclass
class LookAtConfig:
    """Settings of the head look-at pass."""

    onset_s: float = 0.5
    """Seconds over which the turn rises from none (the first frame) to the whole."""
    share: float = 0.8
    """Share of the (clamped) error turned away once the onset is over (1: the head points
    right at the target; below 1 the eyes would do the rest, as people's do)."""
    max_yaw_deg: float = 60.0
    """Largest turn about +z, degrees (the rest of a larger error stays)."""
    max_pitch_deg: float = 45.0
    """Largest turn up or down, degrees."""
    steep_deg: float = 65.0
    """Target elevation (up or down, degrees) beyond which the yaw starts to fade ..."""
    vertical_deg: float = 85.0
    """... and beyond which there is none (the head only pitches)."""
    smooth_frames: float = 2.0
    """Standard deviation of the Gaussian that smooths the turn over time, frames (0: off)."""
    passes: int = 3
    """Measure-and-turn repeats (the neck pivots move the head's midpoint)."""
    fps: float = 30.0
    """Frame rate of the motions."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def look_at(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    target: torch.Tensor,
    config: LookAtConfig | None = None,
) -> torch.Tensor:
    """Turn the neck and head of B motions toward their targets (module docstring).

    Args:
        body: the body model (its ``neck`` and ``head`` roles and ``regions.head_pair``).
        rotations: (B, T, J, 3, 3) local joint rotations; translation: (B, T, 3) meters.
        shape: (B, S) body shapes.
        target: (B, 3) world points to look at (the objects' centres), meters.
        config: settings.
    Returns:
        (B, T, J, 3, 3) rotations; only the neck and head joints differ from ``rotations``.
    """
    cfg = config or LookAtConfig()
    batch, frames = rotations.shape[:2]
    joints = body.num_joints
    check_shape("rotations", rotations, (batch, frames, joints, 3, 3))
    check_shape("translation", translation, (batch, frames, 3))
    check_shape("shape", shape, (batch, body.shape_dim))
    check_shape("target", target, (batch, 3))
    if frames == 0:
        return rotations
    dev, dtype = body.device, body.dtype
    chain = torch.cat([body.roles.ids("neck"), body.roles.ids("head")]).tolist()
    parents = body.parents
    rot = rotations.to(dev, dtype).clone()
    trans = translation.to(dev, dtype).flatten(0, 1)
    goal = target.to(dev, dtype)[:, None].expand(batch, frames, 3).flatten(0, 1)
    rest = repeat_rest(body.rest(shape.to(dev, dtype), body.regions.head_pair.to(dev)), frames)
    t = torch.arange(frames, device=dev, dtype=dtype)
    x = (t / max(cfg.onset_s * cfg.fps, 1e-6)).clamp(max=1.0)
    weight = (cfg.share * smoothstep(x)).repeat(batch)  # (B*T,)
    max_yaw, max_pitch = math.radians(cfg.max_yaw_deg), math.radians(cfg.max_pitch_deg)
    steep, vertical = math.radians(cfg.steep_deg), math.radians(cfg.vertical_deg)
    flat = rot.flatten(0, 1)
    start_az = start_el = None
    for _ in range(max(1, cfg.passes)):
        out = body.pose(rest, flat, trans)
        head = out.vertices  # (N, 2, 3): back, front
        az, el = _angles(head[:, 1] - head[:, 0])
        want_az, want_el = _angles(goal - head.mean(1))
        if start_az is None:
            start_az, start_el = az, el
        # Where the head should point: the input's direction, turned by the weighted and
        # clamped error (measured from the head's current midpoint).
        level = ((vertical - want_el.abs()) / max(vertical - steep, 1e-6)).clamp(0.0, 1.0)
        yaw_weight = weight * smoothstep(level)  # no yaw toward a target right below
        yaw = yaw_weight * _wrap(want_az - start_az).clamp(-max_yaw, max_yaw)
        pitch = weight * (want_el - start_el).clamp(-max_pitch, max_pitch)
        aim_az = start_az + _smooth(yaw.reshape(batch, frames), cfg.smooth_frames).flatten()
        aim_el = start_el + _smooth(pitch.reshape(batch, frames), cfg.smooth_frames).flatten()
        turn = _turn(az, el, aim_az, aim_el)  # (N, 3, 3) world rotation
        # Each joint's share minus the identity: a frame that does not turn stays exact.
        part = rotvec_to_rotmat(rotmat_to_rotvec(turn) / len(chain)) - torch.eye(
            3, dtype=dtype, device=dev)
        chained = out.global_rotations  # F A; F itself is what the local rotations chain
        if rest.orientations is not None:
            chained = chained @ rest.orientations.transpose(-1, -2)
        for j in chain:
            f_p = chained[:, parents[j]]
            flat[:, j] = flat[:, j] + f_p.transpose(-1, -2) @ part @ f_p @ flat[:, j]
    return flat.reshape(rot.shape)


def _angles(direction: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Azimuth about +z and elevation of (N, 3) directions, radians."""
    horizontal = direction[:, :2].norm(dim=-1)
    return (torch.atan2(direction[:, 1], direction[:, 0]),
            torch.atan2(direction[:, 2], horizontal))


def _smooth(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """(B, T) series smoothed along T; the first frame stays as it is (the start pose)."""
    return torch.cat([x[:, :1], gaussian_smooth(x, sigma)[:, 1:]], 1)


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    """Angles into [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def _unit(az: torch.Tensor, el: torch.Tensor) -> torch.Tensor:
    return torch.stack([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()], -1)


def _turn(az: torch.Tensor, el: torch.Tensor, aim_az: torch.Tensor, aim_el: torch.Tensor
          ) -> torch.Tensor:
    """(N, 3, 3) world rotation taking direction (az, el) to (aim_az, aim_el): a yaw about +z,
    then a pitch about the horizontal axis across the yawed direction (no roll)."""
    yaw_vec = torch.zeros(az.shape + (3,), dtype=az.dtype, device=az.device)
    yaw_vec[:, 2] = _wrap(aim_az - az)
    yaw = rotvec_to_rotmat(yaw_vec)
    across = torch.stack([-aim_az.sin(), aim_az.cos(), torch.zeros_like(aim_az)], -1)
    # Rotating the yawed direction about `across` by -(aim_el - el) raises it by aim_el - el
    # (`across` points left of the look direction; +z is up).
    pitch = rotvec_to_rotmat(across * -(aim_el - el)[:, None])
    return pitch @ yaw

"""Foot planting for retargeted motion capture: stance from the clip, planted feet, leg IK.

Used by :mod:`goalgrasp.synth.mocap_retarget`; everything is per frame at the output rate,
world frame, **+z up, meters**, torch float32 unless said otherwise. A *foot pose* is the
foot's world rotation (its chained rotation ``F`` of the body model) and the ankle's position.

- **Stance** (:func:`clip_contacts`): a foot of the (scaled) clip is in contact when the slower
  of its ankle and toe moves horizontally slower than ``speed`` (the faster slower than
  ``pivot_speed``) and the lower of them is within ``height`` of its local floor (the running
  minimum of its height over ``floor_window`` seconds); gaps shorter than ``min_swing`` are
  filled, then runs shorter than ``min_contact`` dropped. Taking the slower point keeps the
  heel strike (the ankle is nearly still while the toe comes down) and the push-off (the toe is
  still while the heel rises). Each hand-over from one foot to the other gets one frame of
  double support (:func:`close_flight`), in which the leaving foot stands a millimetre up
  (:func:`unloading`).
- **Foot orientation** (:func:`foot_rotation`): from the clip's ankle -> toe yaw and pitch; the
  pitch is measured from the clip's own flat stance (its median over the still stance frames),
  so a skeleton whose toe point sits lower or higher than the ankle does not tilt the foot.
- **Planted foot** (:func:`stance_ankles`): over a contact run the foot keeps one yaw (the
  clip's median) and lies flat with its lowest sole point on z = 0 except while it pitches;
  then it rolls without slipping: about its heel point while the toes are up (heel strike),
  about its toe point while the heel is up (push-off), and the ankle follows. The run is placed
  where the mean of its ankle positions is the clip's (a clip's stance feet may skate a few cm;
  this keeps its stance width and step length on average).
- **Between contacts** (:func:`fill_offsets`): the difference between the planted values and
  the clip's own (ankle position, yaw, pitch) is carried over the swing by a smoothstep from one
  contact's last frame to the next one's first, so the swing keeps the clip's path and lands
  exactly where the next contact is planted; the horizontal offset passes through 0 mid-swing
  (a clip's feet that skate at push-off and heel strike leave offsets that would otherwise
  shift the whole swing).
- **Leg IK** (:func:`two_bone_ik`): hip, knee, ankle with fixed thigh and shin lengths, the knee
  in the plane of the hip, the ankle target and a pole (where the knee points).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import minimum_filter1d

from goalgrasp.refine.smoothing import smoothstep

__all__ = [
    "unit",
    "frame",
    "align",
    "contact_runs",
    "clip_contacts",
    "close_flight",
    "unloading",
    "foot_angles",
    "foot_rotation",
    "fill_offsets",
    "stance_ankles",
    "two_bone_ik",
]


# --- small geometry ----------------------------------------------------------------------------
def unit(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit vectors (zero vectors stay near zero)."""
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def frame(primary: torch.Tensor, secondary: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) orthonormal frame with columns: ``primary``, the part of ``secondary``
    orthogonal to it, and their cross product (all (..., 3), broadcast)."""
    a = unit(primary)
    b = unit(secondary - (secondary * a).sum(-1, keepdim=True) * a)
    a, b = torch.broadcast_tensors(a, b)
    return torch.stack([a, b, torch.linalg.cross(a, b)], dim=-1)


def align(d: torch.Tensor, e: torch.Tensor, u: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation taking direction ``u`` to ``d`` and the plane of (``u``, ``w``) to
    that of (``d``, ``e``): ``frame(d, e) frame(u, w)^T``."""
    return frame(d, e) @ frame(u, w).transpose(-1, -2)


# --- stance of the clip --------------------------------------------------------------------------
def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) inclusive frame pairs of the True runs of a (T,) bool array."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _horizontal_speed(p: np.ndarray, fps: float) -> np.ndarray:
    return np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * fps


def clip_contacts(ankle: np.ndarray, toe: np.ndarray, fps: float, speed: float = 0.6,
                  height: float = 0.04, floor_window: float = 1.0, min_contact: float = 0.1,
                  min_swing: float = 0.1, pivot_speed: float = 1.5) -> np.ndarray:
    """(T,) bool contact of one foot of a clip (module docstring, "Stance").

    Args:
        ankle, toe: (T, 3) positions, meters, z up, T >= 2.
        fps: frames per second.
        speed: m/s; height, meters; floor_window, min_contact, min_swing: seconds.
        pivot_speed: m/s the faster of the two points may move (a heel rising about the toe);
            above it the foot turns on one point (a pivot), which is a new placement.
    """
    if ankle.shape != toe.shape or ankle.ndim != 2 or ankle.shape[1] != 3 or len(ankle) < 2:
        raise ValueError(f"ankle and toe must both be (T, 3) with T >= 2, got {ankle.shape} and "
                         f"{toe.shape}.")
    speeds = np.stack([_horizontal_speed(ankle, fps), _horizontal_speed(toe, fps)])
    slow = (speeds.min(axis=0) < speed) & (speeds.max(axis=0) < pivot_speed)
    window = 2 * (max(1, int(round(floor_window * fps))) // 2) + 1
    low = np.minimum(ankle[:, 2] - minimum_filter1d(ankle[:, 2], window, mode="nearest"),
                     toe[:, 2] - minimum_filter1d(toe[:, 2], window, mode="nearest")) < height
    contact = slow & low
    for a, b in contact_runs(~contact):
        if a > 0 and b < len(contact) - 1 and b - a + 1 < max(1, round(min_swing * fps)):
            contact[a:b + 1] = True
    for a, b in contact_runs(contact):
        if b - a + 1 < max(1, round(min_contact * fps)):
            contact[a:b + 1] = False
    return contact


def close_flight(contacts: np.ndarray, max_gap: int) -> np.ndarray:
    """(T, 2) contacts with one frame of double support at every hand-over from one foot to the
    other: a contact of one foot that starts while the other foot has just left (at the frame
    before, or after at most ``max_gap`` frames with neither foot down) is started at the
    other foot's last contact frame. A walk has no flight phase: such gaps come from a clip
    whose landing foot still slides, and without the shared frame the body's lowest point would
    ride on the lifting foot for a frame."""
    c = np.asarray(contacts, dtype=bool)
    out = c.copy()
    for k in range(c.shape[1]):
        other = 1 - k
        for a, _ in contact_runs(c[:, k]):
            if a == 0 or c[a, other]:
                continue
            t = a - 1
            while t >= 0 and not c[t].any() and a - 1 - t < max_gap:
                t -= 1
            if t >= 0 and c[t, other] and not c[t, k]:
                out[t:a, k] = True
    return out


def unloading(contacts: np.ndarray, height: float) -> np.ndarray:
    """(T, 2) ground heights of the planted feet: ``height`` for the foot about to leave in
    double support (the foot whose contact run ends first), 0 otherwise. So the body's lowest
    point is the landing foot's from the moment it is down, and the leaving foot's last planted
    frame is never the lowest point when it lifts (the paper's sliding metric)."""
    c = np.asarray(contacts, dtype=bool)
    ends = np.full(c.shape, -1)
    for k in range(c.shape[1]):
        for a, b in contact_runs(c[:, k]):
            ends[a:b + 1, k] = b
    out = np.zeros(c.shape)
    both = c.all(axis=1)
    out[both & (ends[:, 0] < ends[:, 1]), 0] = height
    out[both & (ends[:, 1] < ends[:, 0]), 1] = height
    return out


# --- foot orientation ----------------------------------------------------------------------------
def foot_angles(ankle: torch.Tensor, toe: torch.Tensor, facing: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Yaw (about +z from +x) and pitch (up from horizontal) of ankle -> toe, radians, each (T,);
    the yaw is unwrapped over time. Where the foot points steeply down or up (more than 60 deg)
    its horizontal direction blends into ``facing`` (T, 3), the body's horizontal forward
    (fully at 90 deg), so the yaw never flips on a vertical foot."""
    d = toe - ankle
    flat = d[:, :2].norm(dim=-1)
    w = (1.0 - flat / (0.5 * d.norm(dim=-1)).clamp_min(1e-9)).clamp(0.0, 1.0)[:, None]
    h = (1.0 - w) * d[:, :2] / flat.clamp_min(1e-9)[:, None] + w * facing[:, :2]
    yaw = np.unwrap(torch.atan2(h[:, 1], h[:, 0]).double().numpy())
    pitch = torch.atan2(d[:, 2], flat)
    return torch.from_numpy(yaw).to(ankle.dtype), pitch


def foot_rotation(yaw: torch.Tensor, pitch: torch.Tensor, rest_forward: torch.Tensor
                  ) -> torch.Tensor:
    """(T, 3, 3) world rotation of a foot whose rest forward (horizontal, (3,)) is turned to
    ``yaw`` and raised by ``pitch`` (radians, (T,)), without roll."""
    forward = torch.stack([torch.cos(pitch) * torch.cos(yaw), torch.cos(pitch) * torch.sin(yaw),
                           torch.sin(pitch)], dim=-1)
    up = forward.new_tensor([0.0, 0.0, 1.0]).expand_as(forward)
    return align(forward, up, rest_forward.expand_as(forward), up)


def fill_offsets(values: torch.Tensor, known: np.ndarray, through_zero: bool = False
                 ) -> torch.Tensor:
    """Fill the frames not ``known`` between known ones by a smoothstep from the last known
    value before each gap to the first after it; constant before the first and after the last
    known frame.

    Args:
        values: (T, ...) values, read only where ``known``.
        known: (T,) bool.
        through_zero: fill a gap by a smoothstep from the value before it to 0 over its first
            half and from 0 to the value after it over its second half instead (an offset that
            vanishes mid-gap).
    Returns:
        (T, ...) filled copy; ``values`` itself where nothing is known.
    """
    out = values.clone()
    idx = np.flatnonzero(known)
    if len(idx) == 0:
        return out
    t_count = len(known)
    out[: idx[0]] = values[idx[0]]
    out[idx[-1] + 1:] = values[idx[-1]]
    for a, b in contact_runs(~np.asarray(known, dtype=bool)):
        if a == 0 or b == t_count - 1:
            continue
        u = torch.arange(1, b - a + 2, dtype=values.dtype) / (b - a + 2)
        if through_zero:
            w_before, w_after = 1.0 - smoothstep(2.0 * u), smoothstep(2.0 * u - 1.0)
        else:
            w_before, w_after = 1.0 - smoothstep(u), smoothstep(u)
        shape = (-1, *([1] * (values.dim() - 1)))
        out[a:b + 1] = values[a - 1] * w_before.reshape(shape) + values[b + 1] * w_after.reshape(
            shape)
    return out


def stance_ankles(yaw: torch.Tensor, pitch: torch.Tensor, clip_ankle: torch.Tensor,
                  still: np.ndarray, runs: list[tuple[int, int]], sole: torch.Tensor,
                  heel: torch.Tensor, toe: torch.Tensor, rest_forward: torch.Tensor,
                  deadband: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Planted foot poses over one foot's contact runs (module docstring, "Planted foot").

    Args:
        yaw, pitch: (T,) the clip foot's yaw and calibrated pitch, radians.
        clip_ankle: (T, 3) the scaled clip's ankle, meters.
        still: (T,) float stillness score of the clip foot (lower = stiller): each run is
            built from its stillest frame, then moved to the clip's mean ankle position.
        runs: contact runs (first, last).
        sole: (n, 3) sole points relative to the ankle in the reference pose, meters.
        heel, toe: (3,) heel and toe pivot points relative to the ankle, reference pose.
        rest_forward: (3,) the foot's horizontal forward in the reference pose.
        deadband: radians of pitch within which a planted foot stays flat.
    Returns:
        ``(ankle, yaw, pitch)`` on every frame, meaningful on the contact frames: (T, 3) ankle
        positions, (T,) yaw and (T,) pitch of the planted foot.
    """
    ankle = clip_ankle.clone()
    yaw_out, pitch_out = yaw.clone(), pitch.clone()
    for a, b in runs:
        span = slice(a, b + 1)
        psi = yaw[span].median()
        phi = torch.sign(pitch[span]) * (pitch[span].abs() - deadband).clamp_min(0.0)
        m = a + int(np.argmin(still[span]))
        flat = foot_rotation(psi[None], pitch.new_zeros(1), rest_forward)[0]
        base = clip_ankle[m].clone()
        base[2] = -(sole @ flat.T)[:, 2].min()
        pivots = {"heel": base + flat @ heel, "toe": base + flat @ toe}
        rot = foot_rotation(psi.expand(b - a + 1), phi, rest_forward)
        lever = torch.where((phi >= 0)[:, None], (rot @ heel).reshape(-1, 3),
                            (rot @ toe).reshape(-1, 3))
        pivot = torch.where((phi >= 0)[:, None], pivots["heel"], pivots["toe"])
        placed = pivot[:, :2] - lever[:, :2]
        ankle[span, :2] = placed + (clip_ankle[span, :2] - placed).mean(0)
        ankle[span, 2] = -torch.einsum("tij,nj->tni", rot, sole)[..., 2].min(dim=1).values
        yaw_out[span], pitch_out[span] = psi, phi
    return ankle, yaw_out, pitch_out


# --- leg IK --------------------------------------------------------------------------------------
def two_bone_ik(hip: torch.Tensor, target: torch.Tensor, pole: torch.Tensor, thigh: float,
                shin: float, reach: float = 0.9999) -> tuple[torch.Tensor, torch.Tensor]:
    """Knee position and hinge axis that put the ankle on ``target`` (or as near as the leg
    reaches, along the hip -> target line).

    Args:
        hip, target: (T, 3) hip joint and ankle target, meters.
        pole: (T, 3) direction the knee points to (only its part across hip -> target counts).
        thigh, shin: hip-knee and knee-ankle lengths, meters.
        reach: largest hip-ankle distance as a share of ``thigh + shin`` (the knee never locks).
    Returns:
        ``(knee, axis)``: (T, 3) knee positions and (T, 3) unit hinge axes ``pole x down-leg``
        (for a knee bending forward under a body facing -y, +x).
    """
    along = target - hip
    dist = along.norm(dim=-1).clamp(abs(thigh - shin) + 1e-4, (thigh + shin) * reach)
    u = unit(along)
    p = unit(pole - (pole * u).sum(-1, keepdim=True) * u)
    cos_a = ((thigh ** 2 + dist ** 2 - shin ** 2) / (2.0 * thigh * dist)).clamp(-1.0, 1.0)
    sin_a = torch.sqrt((1.0 - cos_a ** 2).clamp_min(0.0))
    knee = hip + thigh * (cos_a[:, None] * u + sin_a[:, None] * p)
    return knee, unit(torch.linalg.cross(p, u))

"""Hand grasp search on an arbitrary mesh: palm placement, joint-by-joint finger closing, scoring.

Procedure (batched over all candidates of one object):

1. **Surface analysis.** Area-weighted surface samples with normals; each sample's local
   thickness, marched along the inward normal to where the object is left.
2. **Grasp types from size** (a person's choice): a *wrap* (palm on the surface, fingers
   around) where the local thickness is 1.5 to 9.5 cm (a bottle or mug body, a neck, a tool's
   shaft), or where a deeper part is that wide across the normal, horizontally (a box held by
   its narrow side: fingers round one edge, thumb round the other); a *handle* grasp, a wrap
   around a thin part (< 3 cm) of an object with a loop (genus >= 1, e.g. a mug handle); a
   *pinch* (thumb and index pads on either side of a part at most 6 cm thick, ring and
   little fingers tucked) on small objects (longest side < 8 cm) or thin parts.
3. **Reachable placements.** A sample is a palm site when its normal points where a right hand
   comes from (seen from the body, between 30° left of straight back at the body and 120° to
   its right; a right hand takes a bottle on its right-hand side, palm facing left) or up
   (top grasps, only for objects at most 7.5 cm tall: people take upright objects from the
   side), it lies high enough
   above the support for the fingers to pass, and within 1.2 cm of the object's convex hull
   (not inside a cup). Sites are spread by farthest-point sampling; the
   palm frame is put on each as people hold things: for side grasps the thumb up (as one holds
   a bottle), rolled by up to 30°; from above the fingers along the approach direction, the
   hand turned by up to 60°.
4. **Pre-shape and clearance.** Open hand (wrap, handle), each placement tried with a few thumb
   seeds (the thumb abducted out of the palm, so that it closes round the far side of the
   object), or a pinch pre-shape with ring and little fingers tucked; the hand is backed off
   along the normal until it does not penetrate.
5. **Closing joint by joint** (as GraspIt's auto-grasp): all joints of each finger flex in small
   steps; when a segment would penetrate, it and the joints before it stop, the joints after it
   go on, until every joint stopped or reached its limit.
6. **Scoring.** Fingers in contact (thumb required), thumb opposition (its contact normal
   against the others'), penetration, palm contact for wraps, and a stability proxy (how well
   the contact normals cancel). Only grasps whose thumb opposes a finger (the lowest
   thumb-finger contact-normal cosine, as the corpus gate measures it) are kept; the best few,
   spread apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp.body.regions import FINGERS, farthest_point_sampling
from goalgrasp.objects.mesh import PlacedObject, sample_surface
from goalgrasp.objects.posed import PosedSurfaces
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.rotation_maps import rotvec_to_rotmat
from goalgrasp.rotations import rotation_between
from goalgrasp.synth.hand import RightHand

__all__ = ["HandGrasp", "GraspSearchConfig", "search_hand_grasps", "GraspSearchError"]

KINDS = ("wrap", "handle", "pinch")


class GraspSearchError(ValueError):
    """The object cannot be grasped with one hand from where the body stands."""


@dataclass
class GraspSearchConfig:
    """Settings of the hand grasp search."""

    samples: int = 3000          #: surface samples analysed
    sites: int = 16              #: palm sites per grasp type (farthest-point spread)
    rolls: int = 5               #: palm rolls about the surface normal per site
    step: float = 0.07           #: flexion step, radians
    max_steps: int = 32          #: closing steps
    contact: float = 0.004       #: a segment within this of the surface is in contact, m
    keep: int = 8                #: grasps returned
    min_separation: float = 0.02  #: kept grasps' palm centres at least this far apart, m
    #: a grasp is kept only if its thumb opposes a finger: the lowest cosine between the
    #: thumb's contact normal and a touching finger's at most this (the corpus gate asks for
    #: -0.3, ``synth.gate.OPPOSITION_COS``; a margin for the whole-body solve's small shifts)
    opposition_cos: float = -0.35
    #: thumb seeds tried for wraps and handle grasps: (carpometacarpal flexion, palmar
    #: abduction) added to the reference thumb, radians; the abducted seeds swing the thumb out
    #: of the palm so that it closes round the far side of the object, opposite the fingers
    thumb_seeds: tuple[tuple[float, float], ...] = ((0.1, 0.05), (0.0, 0.5), (0.4, 0.5))


@dataclass
class HandGrasp:
    """One hand grasp of a placed object (world frame, meters).

    Attributes:
        kind: "wrap", "handle" or "pinch".
        rotations: (J, 3, 3) floating-hand rotations (root = hand placement, fingers posed).
        translation: (3,) floating-hand root translation.
        hand_vertices: (K, 3) right-hand vertices (``regions.right_hand`` order).
        palm_centre: (3,) and palm_normal: (3,) pointing from the palm into the object.
        fingers_in_contact: names of the fingers touching the object.
        penetration: deepest hand vertex inside the object, meters (from the SDF grid).
        score: the search's score (higher is better).
    """

    kind: str
    rotations: torch.Tensor
    translation: torch.Tensor
    hand_vertices: torch.Tensor
    palm_centre: torch.Tensor
    palm_normal: torch.Tensor
    fingers_in_contact: tuple[str, ...]
    penetration: float
    score: float


def _site_azimuth(normal: torch.Tensor, approach: torch.Tensor) -> torch.Tensor:
    """(N,) radians: where a surface normal points, seen from the body: 0 back towards the
    body, +90° to the body's right (where a right hand holds things from), 180° away."""
    toward = -approach
    right = torch.stack([approach[1], -approach[0], torch.zeros_like(approach[0])])  # f x z
    return torch.atan2(normal @ right, normal @ toward)


def _thickness(sdf: PosedSurfaces, points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """(N,) distance along the inward normal to where the object is left, meters (<= 0.2)."""
    steps = torch.linspace(0.003, 0.2, 80, dtype=points.dtype)
    probes = points[:, None] - normals[:, None] * steps[None, :, None]
    inside = sdf(probes) < 0
    inside[:, -1] = False
    first_out = (~inside).float().argmax(dim=1)
    return steps[first_out]


def _cross_width(sdf: PosedSurfaces, points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """(N,) the object's width across each normal, horizontally, meters (<= 0.4): from 1.5 cm
    under the surface, the distance to where the object is left on either side along
    ``up x normal``. A side palm site with a small width (the narrow side of a cereal box) is a
    wrap: the fingers curl round one edge, the thumb round the other, onto opposite faces."""
    up = torch.tensor([0.0, 0.0, 1.0], dtype=points.dtype).expand_as(normals)
    across = torch.linalg.cross(up, normals)
    across = across / across.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    start = points - normals * 0.015
    steps = torch.linspace(0.0, 0.2, 80, dtype=points.dtype)
    width = torch.zeros(len(points), dtype=points.dtype)
    for sign in (1.0, -1.0):
        probes = start[:, None] + sign * across[:, None] * steps[None, :, None]
        inside = sdf(probes) < 0
        inside[:, -1] = False
        width = width + steps[(~inside).float().argmax(dim=1)]
    return width


def _natural_frames(normal: torch.Tensor, approach: torch.Tensor, rolls: int) -> torch.Tensor:
    """(N*R, 3, 3) palm frames [d, p, l] with p = -normal, rolled as people hold things.

    Side sites (|n_z| < 0.7): the thumb up (l along +z made orthogonal to p), rolled by up to
    +-30°. Top sites: the fingers pointing along the approach direction, rolled (a yaw of the
    hand) by up to +-60°. ``rolls`` angles are spread evenly over that range.
    """
    n = normal
    p = -n
    up = torch.tensor([0.0, 0.0, 1.0], dtype=n.dtype).expand_as(n)
    side = n[:, 2].abs() < 0.7
    lat_side = up - (up * p).sum(-1, keepdim=True) * p
    ahead = approach.to(n.dtype).expand_as(n)
    d_top = ahead - (ahead * p).sum(-1, keepdim=True) * p
    lat_top = torch.linalg.cross(d_top, p)
    lat = torch.where(side[:, None], lat_side, lat_top)
    lat = lat / lat.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    d = torch.linalg.cross(p, lat)
    span = torch.where(side, torch.tensor(math.radians(30.0)), torch.tensor(math.radians(60.0)))
    steps = torch.linspace(-1.0, 1.0, rolls, dtype=n.dtype) if rolls > 1 else torch.zeros(1)
    angles = span[:, None].to(n.dtype) * steps[None]  # (N, R)
    cos, sin = torch.cos(angles)[..., None], torch.sin(angles)[..., None]
    d_r = cos * d[:, None] + sin * lat[:, None]
    lat_r = cos * lat[:, None] - sin * d[:, None]
    frames = torch.stack([d_r, p[:, None].expand_as(d_r), lat_r], dim=-1)
    return frames.reshape(-1, 3, 3)


def _preshape(kind: str, count: int, dtype, seeds) -> tuple[torch.Tensor, torch.Tensor,
                                                               torch.Tensor]:
    """Pre-shape of ``count`` candidates: flexion (count, 5, 3), thumb opposition (count,) and
    palmar abduction (count,), radians. Wraps and handle grasps: candidate ``i`` takes thumb
    seed ``i % len(seeds)``."""
    flex = torch.zeros((count, 5, 3), dtype=dtype)
    if kind == "pinch":
        flex[:, 1:3] = torch.tensor([0.35, 0.3, 0.15], dtype=dtype)
        flex[:, 3:5] = torch.tensor([1.3, 1.5, 1.0], dtype=dtype)  # ring and little tucked
        return flex, torch.full((count,), 0.6, dtype=dtype), torch.full((count,), 0.3,
                                                                         dtype=dtype)
    seed = torch.tensor(seeds, dtype=dtype)[torch.arange(count) % len(seeds)]
    return flex, seed[:, 0], seed[:, 1]


def _segment_min(sd: torch.Tensor, hand: RightHand) -> torch.Tensor:
    """(C, 5, 3) minimum signed distance of each finger segment's vertices."""
    return torch.stack([
        torch.stack([sd[:, ids].min(dim=1).values for ids in hand.segments[f]], dim=1)
        for f in FINGERS], dim=1)


def _close_fingers(hand, sdf, support, root, trans, flex, thumb, cfg):
    """Flex each finger joint by joint until contact or its joint limit; the new angles."""
    active = torch.ones_like(flex, dtype=torch.bool)
    limit = hand.flex_max.to(flex.dtype)
    # joint k of a finger stops when segment s >= k penetrates: mask[s, k] = k <= s
    stop_mask = torch.tril(torch.ones(3, 3, dtype=torch.bool))
    for _ in range(cfg.max_steps):
        if not bool(active.any()):
            break
        trial = torch.minimum(flex + cfg.step * active, limit)
        rot = hand.finger_rotations(trial, *thumb)
        rot[:, 0] = root
        with torch.no_grad():
            v = hand.hand_vertices(rot, trans)
            sd = torch.minimum(sdf(v), box_signed_distance(v, *support))
        hit = _segment_min(sd, hand) < -0.0005  # (C, 5, 3)
        stop = (hit[..., :, None] & stop_mask).any(dim=-2)  # (C, 5, 3) joints to stop
        flex = torch.where(stop, flex, trial)
        active = active & ~stop & (flex < limit - 1e-6)
    return flex


def _normals_at(sdf: PosedSurfaces, points: torch.Tensor) -> torch.Tensor:
    p = points.detach().clone().requires_grad_(True)
    sdf(p).sum().backward()
    g = p.grad
    return g / g.norm(dim=-1, keepdim=True).clamp(min=1e-9)


def search_hand_grasps(
    hand: RightHand,
    placed: PlacedObject,
    sdf: PosedSurfaces,
    approach: np.ndarray | torch.Tensor,
    support_centre: np.ndarray | torch.Tensor,
    support_size: np.ndarray | torch.Tensor,
    seed: int = 0,
    config: GraspSearchConfig | None = None,
) -> list[HandGrasp]:
    """The best few right-hand grasps of ``placed`` reachable from the body's side.

    Args:
        hand: the body's :class:`RightHand`.
        placed: the object in the world.
        sdf: the object's posed surface (one item, e.g. its
            :class:`~goalgrasp.objects.SDFGrid` through ``placed.pose``), queried with world
            points.
        approach: (3,) horizontal unit vector from the body's side towards the object.
        support_centre, support_size: (3,) the support box (the table) the object rests on.
        seed: surface-sampling seed.
        config: search settings.
    Returns:
        up to ``config.keep`` grasps, best first (may be empty).
    Raises:
        GraspSearchError: the object is too large for one hand everywhere reachable.
    """
    cfg = config or GraspSearchConfig()
    dtype = hand.body.dtype
    as_t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype)  # noqa: E731
    approach, support = as_t(approach), (as_t(support_centre), as_t(support_size))
    top = float(support[0][2] + support[1][2] / 2)
    pts, nrm = (torch.as_tensor(a, dtype=dtype) for a in
                sample_surface(placed, cfg.samples, seed=seed))
    thick = _thickness(sdf, pts, nrm)
    longest = float(np.max(placed.object.extents))

    azimuth = _site_azimuth(nrm, approach)
    side = (nrm[:, 2].abs() < 0.7) & (azimuth > -math.radians(30)) & (
        azimuth < math.radians(120)) & (pts[:, 2] > top + 0.045)
    # People take upright objects from the side; from above only short ones (a ball, a bowl).
    short = float(placed.object.extents[2]) <= 0.075
    upward = (nrm[:, 2] >= 0.7) & (pts[:, 2] > top + 0.025) & short
    # Sites in deep concavities (a mug's inside) are not where people put their palm.
    hull = placed.to_trimesh().convex_hull
    normals = torch.tensor(np.array(hull.face_normals), dtype=dtype)
    offsets = (normals * torch.tensor(np.array(hull.triangles[:, 0]), dtype=dtype)).sum(-1)
    hull_depth = (offsets[None] - pts @ normals.T).min(dim=1).values
    reachable = (side | upward) & (hull_depth < 0.012)
    has_hole = placed.to_trimesh().euler_number < 2  # genus >= 1: a handle loop
    # Deep parts held across their narrow side (a box by its edge face): a side wrap.
    across = (thick > 0.095) & (nrm[:, 2].abs() < 0.7)
    if bool((reachable & across).any()):
        width = torch.full_like(thick, 1.0)
        width[across] = _cross_width(sdf, pts[across], nrm[across])
        across = across & (width >= 0.015) & (width <= 0.085)
    kinds = {
        "wrap": reachable & (((thick >= 0.015) & (thick <= 0.095) & ~(has_hole & (thick < 0.03)))
                             | across),
        "handle": reachable & (thick < 0.03) & has_hole,
        "pinch": reachable & ((thick < 0.03) | (longest < 0.08)) & (thick <= 0.06),
    }
    if not any(bool(k.any()) for k in kinds.values()):
        if bool(reachable.any()) and float(thick[reachable].min()) > 0.095:
            raise GraspSearchError(
                f"object {placed.object.name!r} is too large to grasp with one hand: every "
                f"reachable part is over 9.5 cm thick (thinnest {float(thick[reachable].min()):.3f}"
                " m)")
        return []

    grasps: list[HandGrasp] = []
    for kind in KINDS:
        ids = torch.nonzero(kinds[kind])[:, 0]
        if len(ids) == 0:
            continue
        spread = farthest_point_sampling(pts[ids].double().numpy(), min(cfg.sites, len(ids)), 0)
        site = ids[torch.as_tensor(spread)]
        frames = _natural_frames(nrm[site], approach, cfg.rolls)
        normal = nrm[site].repeat_interleave(cfg.rolls, 0)
        point = pts[site].repeat_interleave(cfg.rolls, 0)
        depth = thick[site].repeat_interleave(cfg.rolls, 0)
        grasps += _search_kind(hand, sdf, support, kind, frames, normal, point, depth,
                               approach, cfg)
    grasps.sort(key=lambda g: -g.score)
    kept: list[HandGrasp] = []
    for g in grasps:
        if all((g.palm_centre - k.palm_centre).norm() > cfg.min_separation for k in kept):
            kept.append(g)
        if len(kept) == cfg.keep:
            break
    return kept


def _pinch_point(hand: RightHand, flex: torch.Tensor, thumb: tuple[torch.Tensor, torch.Tensor]):
    """Pre-shaped thumb and index pads in the reference hand: midpoint (3,), unit axis (3,)."""
    rot = hand.finger_rotations(flex[:1], thumb[0][:1], thumb[1][:1])
    with torch.no_grad():
        v = hand.hand_vertices(rot, torch.zeros(1, 3, dtype=flex.dtype))[0]
    thumb, index = v[hand.tip_ids["thumb"]].mean(0), v[hand.tip_ids["index"]].mean(0)
    axis = index - thumb
    return (thumb + index) / 2, axis / axis.norm()


def _search_kind(hand, sdf, support, kind, frames, normal, point, depth, approach, cfg):
    if kind != "pinch":  # every site with each thumb seed
        seeds = len(cfg.thumb_seeds)
        frames, normal, point, depth = (x.repeat_interleave(seeds, 0)
                                        for x in (frames, normal, point, depth))
    count = len(frames)
    dtype = frames.dtype
    flex, opposition, abduction = _preshape(kind, count, dtype, cfg.thumb_seeds)
    if kind == "pinch":
        # Thumb and index pads on either side of the part: the pad axis along the normal, the
        # pinch point in the middle of the part, the hand rolled about the normal.
        mid, axis = _pinch_point(hand, flex, (opposition, abduction))
        rolls = cfg.rolls
        angles = torch.arange(count, dtype=dtype) % rolls * (2 * math.pi / rolls)
        root = rotvec_to_rotmat(normal * angles[:, None]) @ rotation_between(axis, -normal)
        target = point - normal * (depth[:, None] / 2).clamp(max=0.03)
        centre = target - (root @ (mid - hand.palm_centre)[:, None])[..., 0]
        frames = root @ hand.frame.to(dtype)
    else:
        centre = point + normal * 0.004
    # Natural wrists: the thumb (l) not pointing down, the wrist on the body's side.
    wrist_side = -((centre - point)[:, :2] @ approach[:2]) + 0.02 * (kind != "pinch")
    # The thumb not pointing down; a pinching hand's wrist on the body's side.
    thumb_ok = frames[:, 2, 2] > -0.3
    keep = thumb_ok & (wrist_side > -0.01) if kind == "pinch" else thumb_ok
    frames, normal, centre, flex, opposition, abduction = (
        x[keep] for x in (frames, normal, centre, flex, opposition, abduction))
    thumb = (opposition, abduction)
    count = len(frames)
    if count == 0:
        return []
    # Back off along the normal until the pre-shaped hand is clear of the object.
    for _ in range(8):
        root, trans = hand.placement(frames, centre)
        rot = hand.finger_rotations(flex, *thumb)
        rot[:, 0] = root
        with torch.no_grad():
            v = hand.hand_vertices(rot, trans)
            deep = (-sdf(v)).clamp(min=0).max(dim=1).values
        if float(deep.max()) <= 0.0:
            break
        centre = centre + normal * (deep[:, None] + 0.001 * (deep[:, None] > 0))
    root, trans = hand.placement(frames, centre)
    with torch.no_grad():
        rot = hand.finger_rotations(flex, *thumb)
        rot[:, 0] = root
        v = hand.hand_vertices(rot, trans)
    clear = (box_signed_distance(v, *support).min(dim=1).values > 0.002) & (
        sdf(v).min(dim=1).values > -0.0005)
    flex = _close_fingers(hand, sdf, support, root, trans, flex, thumb, cfg)
    rot = hand.finger_rotations(flex, *thumb)
    rot[:, 0] = root
    with torch.no_grad():
        v = hand.hand_vertices(rot, trans)
        sd = sdf(v)
    seg = _segment_min(sd, hand)
    touching = (seg <= cfg.contact).any(dim=-1)  # (C, 5)
    pen = (-sd).clamp(min=0).max(dim=1).values
    # Contact normals: at each touching finger's closest vertex.
    closest = []
    for f in FINGERS:
        ids = torch.cat(hand.segments[f])
        closest.append(v[torch.arange(count)[:, None], ids[sd[:, ids].argmin(dim=1)][:, None]])
    closest = torch.cat(closest, dim=1)  # (C, 5, 3)
    normals = _normals_at(sdf, closest)
    others = (normals[:, 1:] * touching[:, 1:, None]).sum(1)
    n_others = touching[:, 1:].sum(1)
    opposition_score = -(normals[:, 0] * others).sum(-1) / n_others.clamp(min=1)
    # As the corpus gate judges it: the most opposed thumb-finger pair of contact normals.
    pair_cos = torch.where(touching[:, 1:], (normals[:, :1] * normals[:, 1:]).sum(-1), 1.0)
    opposed = pair_cos.min(dim=1).values
    total = (normals * touching[..., None]).sum(1).norm(dim=-1) / touching.sum(1).clamp(min=1)
    palm = (sd[:, hand.palmar_ids] < 0.01).float().mean(1)
    score = (n_others.clamp(max=4).to(dtype) + 2.0 * touching[:, 0] + 2.0 * opposition_score
             - 2.0 * total - 10.0 * ((pen - 0.002).clamp(min=0) / 0.001))
    if kind != "pinch":
        score = score + 1.5 * palm
    # Side grasps read as more natural, best from the body's right (palm facing left).
    side = normal[:, 2].abs() < 0.7
    prefer = torch.cos(_site_azimuth(normal, approach) - math.radians(75.0))
    score = score + side * (0.5 + prefer)
    ok = clear & touching[:, 0] & (n_others >= 2) & (opposed <= cfg.opposition_cos)
    out = []
    for i in torch.nonzero(ok)[:, 0].tolist():
        out.append(HandGrasp(
            kind=kind, rotations=rot[i].detach(), translation=trans[i].detach(),
            hand_vertices=v[i].detach(), palm_centre=centre[i], palm_normal=-normal[i],
            fingers_in_contact=tuple(f for f, t in zip(FINGERS, touching[i].tolist(),
                                                       strict=True) if t),
            penetration=float(pen[i]), score=float(score[i])))
    return out

"""Per-joint range-of-motion limits for every body backend, as a differentiable penalty.

    limits = joint_limits(body)                     # JointLimits for body.name
    limits.angles(rotations)                        # (B, J, 3) radians
    limits.penalty(rotations)                       # (B,) sum of squared violations, rad^2

Conventions. ``rotations[..., j, :, :]`` is joint j's local rotation relative to its parent in
rest-frame-aligned axes (z-up, the body faces -y, +x is its left; see ``base.py``); identity
gives the backend's reference pose (Anny: an A-pose with bent elbows and curled fingers;
SMPL-X: a T-pose). Angles are radians in code, degrees only in the tables and the report.

**Anatomical frames.** Each joint j has two fixed frames, 3x3 with columns (flexion axis,
abduction axis, twist axis), expressed in its parent's reference-pose axes:

* ``distal[j]`` (``B_j``): moves with the child bone; its twist axis is the reference bone
  direction (joint to child, see the table's ``target``);
* ``proximal[j]`` (``C_j = N_j B_j``): where ``B_j`` sits in the *anatomical neutral* pose, with
  ``N_j`` the local rotation from the reference pose to neutral (``neutral``).

``R_anat = C_j^T R_j B_j`` is the joint's rotation away from neutral in anatomical axes; it is
decomposed as swing then twist, ``R_anat = S T``: ``T`` turns about the bone (twist angle) and
``S`` (no component about the bone) is written as a rotation vector whose two components are
the flexion and abduction angles. Swing-twist is singular only when the bone points straight
back (180 deg of swing), far outside every limit; the code keeps gradients finite there too.
The angles are then multiplied by per-joint signs so that the tables' anatomical signs hold on
both sides (:mod:`goalgrasp.body.limits_tables`).

**Twist axes** (the table's ``target``): the bone from the joint to its child, except where
a rig's child is a short or twist bone: hip -> knee, knee -> ankle, shoulder -> elbow,
elbow -> wrist (Anny), wrist -> middle knuckle (both); leaf bones use Anny's own bone axis
(fingertips, feet, head, eyes) or, for SMPL-X, the parent-to-joint direction (fingertips, head)
or forward (toes, eyes, jaw).

**Neutral pose** (the standard anatomical position: standing straight, arms hanging beside the
body with the thumbs forward, fingers and thumb straight). ``N_j`` per family:
identity (spine, neck, head, legs, feet, clavicles, twist bones, metacarpals, eyes, jaw: the
reference is already neutral there); ``shoulder``: the smallest rotation making the upper arm
hang straight down (removes Anny's ~45 deg A-pose and SMPL-X's 90 deg T-pose abduction);
``elbow``, ``wrist``, ``finger``, ``thumb``: the smallest rotation aligning the bone with the
parent segment (parent joint to this joint), removing Anny's elbow bend (~42 deg) and finger
curl; ``thumb_cmc``: the smallest rotation laying the thumb metacarpal along the wrist-to-index
knuckle line (the clinical zero of the carpometacarpal joint).

**Frame rule** (evaluated in the neutral pose, world axes): twist axis z = bone direction d;
flexion axis x = unit(d x m) where m is the direction the bone's tip moves when the joint flexes;
abduction axis y = z x x. ``m`` per family: trunk, neck, head, hip, shoulder, clavicle
(protraction), pelvis halves: anterior (-y); knee: posterior (+y); ankle: up (dorsiflexion);
toes, eyes, jaw: down; elbow: the direction the reference forearm is bent in, when bent more than
10 deg (Anny), else anterior (SMPL-X); wrist, metacarpals, fingers: the palm normal; thumb:
ulnar, across the palm (AAOS: thumb flexion lies in the plane of the palm). The hand's axes
come from its landmarks: ``h`` = wrist to the mean of the index and little knuckles,
``l`` = little to index knuckle, palm normal ``n = l x h`` on the right hand (``h x l`` on the
left; for Anny's right hand finger flexion is then a positive turn about ``l``), radial ``r`` =
``l`` made orthogonal to ``h``, ulnar = -r. Signs: abduction is positive towards the table's
abduction direction (lateral; radial or ulnar; palmar for the thumb; up for clavicles; left for
the trunk), twist positive for internal rotation / pronation (anterior surface turning medially),
inversion (sole turning medially), turning left (trunk, neck, head).

Frames are computed once from the backend's reference-pose joints of its default shape (Anny's
bone directions do not depend on the shape).
"""

from __future__ import annotations

import copy
import math

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits_tables import ANNY_TABLE, FAMILIES, SMPLX_TABLE
from goalgrasp.rotation_maps import rotmat_to_unitquat, rotvec_to_rotmat, so3_left_jacobian
from goalgrasp.rotations import rotation_between

__all__ = [
    "ANGLE_NAMES",
    "JointLimits",
    "joint_limits",
    "swing_twist_angles",
    "swing_twist_matrix",
]

#: Names of the three angles, in order.
ANGLE_NAMES = ("flexion", "abduction", "twist")

_TABLES = {"anny": ANNY_TABLE, "smplx": SMPLX_TABLE}

# --- swing-twist ---------------------------------------------------------------------------
def swing_twist_angles(rotations: torch.Tensor) -> torch.Tensor:
    """Swing-twist angles of rotations about the z axis, with finite gradients everywhere.

    ``R = S T``: ``T`` turns by ``twist`` about z; ``S`` has no z component and equals
    ``rotvec_to_rotmat((a, b, 0))``.

    Args:
        rotations: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) radians ``(a, b, twist)``: the swing rotation vector's x and y components
        (``|(a, b)|`` in [0, pi]) and the twist in [-pi, pi].
    """
    q = rotmat_to_unitquat(rotations)  # XYZW
    q = torch.where(q[..., 3:] < 0, -q, q)  # w >= 0: twist in [-pi, pi]
    x, y, z, w = q.unbind(-1)
    # Within ~0.001 deg of a 180 deg swing the twist is undefined (z = w = 0): nudging w keeps
    # the swing at ~pi about the quaternion's own axis (rather than collapsing to 0) and the
    # gradients finite.
    w = torch.where(z * z + w * w < 1e-10, w + 1e-5, w)
    n = torch.sqrt(z * z + w * w)  # cos(swing / 2)
    r2 = x * x + y * y  # sin^2(swing / 2)
    small = r2 < 1e-6
    r = torch.sqrt(torch.where(small, torch.ones_like(r2), r2))
    ratio = torch.where(small, 2.0 / n * (1.0 - r2 / (3.0 * n * n)),
                        2.0 * torch.atan2(r, n) / r)  # swing angle / sin(swing / 2)
    scale = ratio / n
    a = scale * (w * x - y * z)
    b = scale * (w * y + x * z)
    twist = 2.0 * torch.atan2(z, w)
    return torch.stack([a, b, twist], dim=-1)


def swing_twist_matrix(angles: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`swing_twist_angles`: (..., 3) radians -> (..., 3, 3) rotations."""
    zero = torch.zeros_like(angles[..., 0])
    swing = rotvec_to_rotmat(torch.stack([angles[..., 0], angles[..., 1], zero], -1))
    twist = rotvec_to_rotmat(torch.stack([zero, zero, angles[..., 2]], -1))
    return swing @ twist


# --- the module ----------------------------------------------------------------------------
class JointLimits(torch.nn.Module):
    """Joint limits of one backend: anatomical frames and (min, max) angles as buffers.

    Build with :func:`joint_limits`. All methods accept any number of leading batch
    dimensions ``(...)``; the examples write ``(B, ...)``.

    Attributes:
        backend: body backend name.
        joint_names: the J joint names, in the body's order.
        distal: (J, 3, 3) buffer ``B_j`` (module docstring).
        proximal: (J, 3, 3) buffer ``C_j = N_j B_j``.
        signs: (J, 3) buffer of +-1 turning frame angles into anatomical ones.
        lower, upper: (J, 3) buffers, radians, anatomical signs (+-inf where unlimited).
    """

    def __init__(self, backend: str, joint_names: list[str], distal: torch.Tensor,
                 proximal: torch.Tensor, signs: torch.Tensor, lower: torch.Tensor,
                 upper: torch.Tensor) -> None:
        super().__init__()
        self.backend = backend
        self.joint_names = list(joint_names)
        self.register_buffer("distal", distal)
        self.register_buffer("proximal", proximal)
        self.register_buffer("signs", signs)
        self.register_buffer("lower", lower)
        self.register_buffer("upper", upper)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def frames(self) -> torch.Tensor:
        """(J, 3, 3) anatomical frames ``B_j`` in reference-pose axes (same as ``distal``)."""
        return self.distal

    @property
    def neutral(self) -> torch.Tensor:
        """(J, 3, 3) local rotations of the anatomical neutral pose (identity = reference)."""
        return self.proximal @ self.distal.transpose(-1, -2)

    def extra_repr(self) -> str:
        return f"backend={self.backend!r}, joints={self.num_joints}"

    def subset(self, joints: torch.Tensor) -> JointLimits:
        """The limits of the joints ``joints`` (L,) only, in that order: their methods then
        take (..., L, 3, 3) rotations and (..., L, 3) angles."""
        idx = joints.to(self.distal.device).long()
        return JointLimits(self.backend, [self.joint_names[int(j)] for j in idx],
                           self.distal[idx], self.proximal[idx], self.signs[idx],
                           self.lower[idx], self.upper[idx])

    def _check(self, name: str, tensor: torch.Tensor, tail: tuple[int, ...],
               batched: bool = True) -> None:
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}.")
        if not tensor.dtype.is_floating_point:
            raise TypeError(f"{name} must be a floating tensor, got {tensor.dtype}.")
        shape = tuple(tensor.shape)
        if len(shape) < len(tail) + int(batched) or shape[len(shape) - len(tail):] != tail:
            want = "(..., " + ", ".join(str(t) for t in tail) + ")"
            raise ValueError(f"{name} must have shape {want} for {self.backend!r}'s "
                             f"{self.num_joints} joints, got {shape}.")

    def _buffers_as(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(t.to(dtype=x.dtype) for t in (self.distal, self.proximal, self.signs,
                                                  self.lower, self.upper))

    def angles(self, rotations: torch.Tensor) -> torch.Tensor:
        """Anatomical joint angles.

        Args:
            rotations: (B, J, 3, 3) local joint rotations.
        Returns:
            (B, J, 3) radians (flexion, abduction, twist) from the anatomical neutral, with the
            tables' anatomical signs.
        """
        self._check("rotations", rotations, (self.num_joints, 3, 3))
        distal, proximal, signs, _, _ = self._buffers_as(rotations)
        anat = proximal.transpose(-1, -2) @ rotations @ distal
        return swing_twist_angles(anat) * signs

    def from_angles(self, angles: torch.Tensor) -> torch.Tensor:
        """Local rotations with the given anatomical angles (inverse of :meth:`angles`).

        Args:
            angles: (B, J, 3) radians (flexion, abduction, twist); zeros give the neutral pose.
        Returns:
            (B, J, 3, 3) local rotations.
        """
        self._check("angles", angles, (self.num_joints, 3))
        distal, proximal, signs, _, _ = self._buffers_as(angles)
        return proximal @ swing_twist_matrix(angles * signs) @ distal.transpose(-1, -2)

    def angle_rates(self, angles: torch.Tensor) -> torch.Tensor:
        """How :meth:`from_angles` turns with each angle: (B, J, 3, 3) whose column k is the
        rotation rate ``xi_k`` (parent-frame axis times rad per rad) with
        ``dR / d angle_k = skew(xi_k) R``.

        Args:
            angles: (B, J, 3) radians (flexion, abduction, twist).
        """
        self._check("angles", angles, (self.num_joints, 3))
        distal, proximal, signs, _, _ = self._buffers_as(angles)
        a = angles * signs
        swing_vec = torch.stack([a[..., 0], a[..., 1], torch.zeros_like(a[..., 0])], -1)
        # R = C S(swing) T(twist) D^T: a swing rate is C J_l(swing) e_k, the twist's C S e_z.
        swing_cols = so3_left_jacobian(swing_vec)[..., :2] * signs[..., None, :2]
        twist_col = rotvec_to_rotmat(swing_vec)[..., 2:] * signs[..., None, 2:]
        return proximal @ torch.cat([swing_cols, twist_col], -1)

    def violation(self, rotations: torch.Tensor) -> torch.Tensor:
        """(B, J, 3) radians beyond the limits (0 inside) for rotations (B, J, 3, 3)."""
        angles = self.angles(rotations)
        _, _, _, lower, upper = self._buffers_as(rotations)
        return torch.relu(lower - angles) + torch.relu(angles - upper)

    def penalty(self, rotations: torch.Tensor, weights: torch.Tensor | None = None
                ) -> torch.Tensor:
        """Smooth penalty: sum over joints and angles of ``weights * violation^2``.

        Args:
            rotations: (B, J, 3, 3) local rotations.
            weights: optional (J,) or (J, 3) non-negative weights (default 1).
        Returns:
            (B,) rad^2; zero inside the limits, continuously differentiable.
        """
        sq = self.violation(rotations).square()
        if weights is not None:
            if not isinstance(weights, torch.Tensor):
                raise TypeError(f"weights must be a torch.Tensor, got {type(weights).__name__}.")
            if tuple(weights.shape) == (self.num_joints,):
                weights = weights[:, None]
            elif tuple(weights.shape) != (self.num_joints, 3):
                raise ValueError(f"weights must have shape ({self.num_joints},) or "
                                 f"({self.num_joints}, 3), got {tuple(weights.shape)}.")
            sq = sq * weights.to(sq)
        return sq.sum(dim=(-1, -2))

    def within(self, rotations: torch.Tensor, tol_deg: float = 2.0) -> torch.Tensor:
        """(B,) bool: every angle is within its limits widened by ``tol_deg`` degrees."""
        return (self.violation(rotations) <= math.radians(tol_deg)).all(dim=-1).all(dim=-1)

    def clamp_report(self, rotations: torch.Tensor, top: int = 10, tol_deg: float = 0.0
                     ) -> list[tuple[str, str, float, float]]:
        """The worst violations, for a quality gate's report.

        Args:
            rotations: (J, 3, 3) one pose or (B, J, 3, 3) a batch (each joint and angle is
                reported once, from its worst sample).
            top: at most this many entries.
            tol_deg: only violations larger than this (degrees).
        Returns:
            ``(joint name, angle name, value deg, crossed limit deg)`` sorted by violation,
            largest first; empty when the pose is within the limits.
        """
        self._check("rotations", rotations, (self.num_joints, 3, 3), batched=False)
        with torch.no_grad():
            rot = rotations.reshape(-1, self.num_joints, 3, 3)
            angles = self.angles(rot)
            _, _, _, lower, upper = self._buffers_as(rot)
            viol = torch.relu(lower - angles) + torch.relu(angles - upper)
            worst, sample = viol.max(dim=0)  # (J, 3)
            order = torch.argsort(worst.flatten(), descending=True)
            report = []
            for flat in order[:top].tolist():
                j, k = divmod(flat, 3)
                if float(worst[j, k]) <= math.radians(tol_deg) or float(worst[j, k]) <= 0.0:
                    break
                value = float(angles[int(sample[j, k]), j, k])
                limit = float(upper[j, k]) if value > float(upper[j, k]) else float(lower[j, k])
                report.append((self.joint_names[j], ANGLE_NAMES[k], math.degrees(value),
                               math.degrees(limit)))
        return report


# --- building the frames -------------------------------------------------------------------
def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def _between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(3, 3) smallest rotation taking direction a to direction b (any lengths > 0)."""
    return rotation_between(_unit(a), _unit(b))


def _hand_landmarks(body: BodyModel) -> dict[str, tuple[int, int, int]]:
    """Per side, the (wrist, index knuckle, little knuckle) joint indices (body.roles)."""
    roles = body.roles
    return {side: (roles.index("wrist", side), int(roles.ids("index", side)[0]),
                   int(roles.ids("pinky", side)[0])) for side in ("left", "right")}


def _reference(body: BodyModel) -> torch.Tensor:
    """(J, 3) float64 reference-pose (identity rotations) joints of the default shape."""
    with torch.no_grad():
        shape = body.default_shape()
        rest = body.rest(shape)
        zero = torch.zeros(1, 3, dtype=body.dtype, device=body.device)
        joints = body.pose(rest, body.identity_pose(), zero).joints[0]
    return joints.detach().to(device="cpu", dtype=torch.float64)


def _bone_directions(body: BodyModel, table: dict, p: torch.Tensor) -> torch.Tensor:
    """(J, 3) unit reference bone direction of every joint (the table's ``target`` rule)."""
    names, parents = body.joint_names, body.parents
    out = torch.zeros_like(p)
    for j, name in enumerate(names):
        target = table[name][1]
        if target == "bone":
            orient = getattr(body, "reference_orientations", None)
            if orient is None:
                raise ValueError(f"target 'bone' of {name!r} needs a backend with reference "
                                 "bone orientations (anny).")
            d = orient[j, :, 1].detach().to(device="cpu", dtype=torch.float64)
        elif target == "child":
            children = [c for c, q in enumerate(parents) if q == j]
            if not children:
                raise ValueError(f"joint {name!r} has no child; give its table row a target.")
            d = p[children[0]] - p[j]
        elif target == "parent":
            d = p[j] - p[parents[j]] if parents[j] >= 0 else p.new_tensor([0.0, 0.0, 1.0])
        elif target == "forward":
            d = p.new_tensor([0.0, -1.0, 0.0])
        else:
            d = p[body.joint_index(target)] - p[j]
        out[j] = _unit(d)
    return out


def _hand_axes(hands: dict, pos: torch.Tensor) -> dict[str, dict]:
    """Palm normal, radial and ulnar directions of each hand (world axes, neutral pose)."""
    axes = {}
    for side, (wrist, index, little) in hands.items():
        w, i, lt = pos[wrist], pos[index], pos[little]
        h = _unit((i + lt) / 2 - w)
        l = i - lt
        n = torch.linalg.cross(l, h) if side == "right" else torch.linalg.cross(h, l)
        r = _unit(l - (l @ h) * h)
        axes[side] = {"palmar": _unit(n), "radial": r, "ulnar": -r}
    return axes


def _neutral(body: BodyModel, table: dict, hands: dict, p: torch.Tensor, d_ref: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Neutral local rotations N (J, 3, 3), their chained world rotations, neutral joints."""
    names, parents = body.joint_names, body.parents
    eye = torch.eye(3, dtype=torch.float64)
    neutral, glob, pos = eye.repeat(len(names), 1, 1), eye.repeat(len(names), 1, 1), p.clone()
    down = p.new_tensor([0.0, 0.0, -1.0])
    for j, name in enumerate(names):
        par = parents[j]
        g_par = glob[par] if par >= 0 else eye
        family = table[name][0]
        rule = "none" if family == "root" else FAMILIES[family][0]
        if rule == "hang":
            neutral[j] = _between(d_ref[j], g_par.T @ down)
        elif rule == "straighten":
            neutral[j] = _between(d_ref[j], p[j] - p[par])
        elif rule == "beside_index":
            wrist, index, _ = hands[body.roles.side_of(j)]
            neutral[j] = _between(d_ref[j], p[index] - p[wrist])
        glob[j] = g_par @ neutral[j]
        if par >= 0:
            pos[j] = pos[par] + g_par @ (p[j] - p[par])
    return neutral, glob, pos


def _frame(body: BodyModel, j: int, family: str, dirs: dict, d: torch.Tensor,
           bend: torch.Tensor | None) -> tuple[torch.Tensor, float, float]:
    """World frame (3, 3) of joint j in the neutral pose and its abduction and twist signs.

    Args:
        d: (3,) neutral bone direction (world).
        bend: (3,) world direction the reference forearm is bent in, or None.
    """
    name = body.joint_names[j]
    _, m_flex, m_abd, t_from, t_to = FAMILIES[family]
    flex_dir = dirs["anterior"] if m_flex == "bend" and bend is None else (
        bend if m_flex == "bend" else dirs[m_flex])
    x = torch.linalg.cross(d, flex_dir)
    if float(x.norm()) < 0.2:
        raise ValueError(f"{body.name}: joint {name!r}: flexion direction {m_flex!r} is nearly "
                         "along the bone; cannot build its frame.")
    x = _unit(x)
    s_abd = float(x @ dirs[m_abd])
    s_tw = float(d @ torch.linalg.cross(dirs[t_from], dirs[t_to]))
    if abs(s_abd) < 0.2 or abs(s_tw) < 0.2:
        raise ValueError(f"{body.name}: joint {name!r}: abduction ({m_abd!r}) or twist "
                         f"({t_from!r} to {t_to!r}) reference is degenerate.")
    frame = torch.stack([x, torch.linalg.cross(d, x), d], dim=1)
    return frame, math.copysign(1.0, s_abd), math.copysign(1.0, s_tw)


def _build(body: BodyModel, table: dict) -> JointLimits:
    names, parents = body.joint_names, body.parents
    p = _reference(body)
    d_ref = _bone_directions(body, table, p)
    hands = _hand_landmarks(body)
    neutral, glob, pos = _neutral(body, table, hands, p, d_ref)
    hand = _hand_axes(hands, pos)
    num = len(names)
    eye = torch.eye(3, dtype=torch.float64)
    distal, proximal = eye.repeat(num, 1, 1), eye.repeat(num, 1, 1)
    signs = torch.ones(num, 3, dtype=torch.float64)
    lower, upper = (torch.empty(num, 3, dtype=torch.float64) for _ in range(2))
    for j, name in enumerate(names):
        family, _target, *ranges = table[name]
        for k, (lo, hi) in enumerate(ranges):
            lower[j, k], upper[j, k] = math.radians(lo), math.radians(hi)
        if family == "root":
            continue
        par = parents[j]
        g_par = glob[par] if par >= 0 else eye
        bend = None
        if FAMILIES[family][1] == "bend":
            upper_dir = _unit(p[j] - p[par])
            off = d_ref[j] - (d_ref[j] @ upper_dir) * upper_dir
            if float(torch.atan2(off.norm(), d_ref[j] @ upper_dir)) > math.radians(10.0):
                bend = g_par @ _unit(off)
        frame, signs[j, 1], signs[j, 2] = _frame(
            body, j, family, _directions(body.roles.side_of(j), hand), glob[j] @ d_ref[j], bend)
        proximal[j] = g_par.T @ frame
        distal[j] = neutral[j].T @ proximal[j]
    limits = JointLimits(body.name, names, distal, proximal, signs, lower, upper)
    return limits.to(device=body.device, dtype=body.dtype)


def _directions(side: str | None, hand: dict) -> dict[str, torch.Tensor]:
    """World reference directions for a joint on ``side`` (None: the centre line): its side's
    lateral, its hand's axes."""
    t = torch.tensor
    f64 = torch.float64
    lateral = t([-1.0 if side == "right" else 1.0, 0.0, 0.0], dtype=f64)
    dirs = {"anterior": t([0.0, -1.0, 0.0], dtype=f64), "posterior": t([0.0, 1.0, 0.0], dtype=f64),
            "up": t([0.0, 0.0, 1.0], dtype=f64), "down": t([0.0, 0.0, -1.0], dtype=f64),
            "left": t([1.0, 0.0, 0.0], dtype=f64), "lateral": lateral, "medial": -lateral}
    if side in hand:
        dirs.update({k: hand[side][k] for k in ("palmar", "radial", "ulnar")})
    return dirs


def joint_limits(body: BodyModel) -> JointLimits:
    """Joint limits for a body model, chosen by ``body.name`` (``"anny"`` or ``"smplx"``).

    Args:
        body: a body backend; its reference pose (default shape) defines the frames.
    Returns:
        a new :class:`JointLimits` on the body's device and dtype. The frames are built once
        per body, dtype and device (the solvers ask on every call) and copied out, so a caller
        moving its copy with ``.to()`` changes no one else's.
    Raises:
        ValueError: unknown backend, or joints that do not match the backend's table (e.g. an
            Anny rig other than ``anny-notoes``).
    """
    name = getattr(body, "name", None)
    if name not in _TABLES:
        raise ValueError(f"No joint limits for body model {name!r}; available: {list(_TABLES)}")
    table = _TABLES[name]
    missing = [n for n in body.joint_names if n not in table]
    if missing or len(body.joint_names) != len(table):
        raise ValueError(f"Joint limits for {name!r} cover its {len(table)} table joints; the "
                         f"body has {len(body.joint_names)} joints ({len(missing)} unknown, "
                         f"e.g. {missing[:3]}).")
    cache = body.__dict__.setdefault("_joint_limits_cache", {})
    key = (body.dtype, body.device)
    if key not in cache:
        cache[key] = _build(body, table)
    return copy.deepcopy(cache[key])

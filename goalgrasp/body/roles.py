"""Joint roles: which joints of a body backend are the hips, knees, wrists, fingers, head, ...

Every backend exposes one :class:`JointRoles` table as ``body.roles``, built from its own joint
names (:func:`goalgrasp.body.anny_body.anny_roles`, :data:`goalgrasp.body.smplx_file.SMPLX_ROLES`),
so that nothing else finds a joint by matching substrings of names::

    roles = body.roles
    roles.index("wrist", "right")        # int: the right wrist's joint index
    roles.pair("knee")                   # (left, right) joint indices
    roles.ids("hand", "right")           # (n,) LongTensor: wrist, palm, fingers
    roles.mask("leg", "pelvis_half")     # (J,) BoolTensor: both legs, both pelvis halves
    roles.side_of("wrist.L")             # "left" ("right", or None on the centre line)
    roles.mirror                         # (J,) LongTensor: left <-> right twin, self on the centre

Sides are the body's own: +x is the body's left in every backend's rest frame (``base.py``).
A role's joints are listed proximal to distal (a finger: knuckle to tip); a sided role has as
many joints on the left as on the right, its i-th left joint the mirror twin of its i-th right
one. Roles of :data:`OPTIONAL_ROLES` may hold no joint (a rig without toes, palm or jaw bones);
the single-joint roles of :data:`SINGLE_ROLES` hold exactly one.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import torch

from goalgrasp.body.regions import FINGERS

__all__ = ["JointRoles", "SIDES", "SIDED_ROLES", "CENTRE_ROLES", "OPTIONAL_ROLES",
           "SINGLE_ROLES", "ROLES"]

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")

#: Roles on each side of the body (a backend lists them, except the composed ones).
SIDED_ROLES: dict[str, str] = {
    "pelvis_half": "the pelvis half (hip bone) where the rig has one",
    "leg": "every joint of the leg, hip to toes (twist bones too)",
    "hip": "the hip joint",
    "knee": "the knee joint",
    "ankle": "the ankle joint (it moves the foot)",
    "toes": "the toe joints (SMPL-X: the ball of the foot; Anny: none without its toe bones)",
    "foot": "ankle and toes (composed)",
    "arm": "every joint of the arm, clavicle to wrist (twist bones too)",
    "clavicle": "the clavicle (collar) joint",
    "shoulder": "the shoulder (glenohumeral) joint",
    "elbow": "the elbow joint",
    "forearm": "the elbow and the forearm's twist bones",
    "wrist": "the wrist joint",
    "palm": "the metacarpals where the rig has them",
    **{finger: f"the {finger}'s three joints, knuckle to tip" for finger in FINGERS},
    "fingers": "the five fingers' joints, thumb to pinky (composed)",
    "hand": "wrist, palm and fingers (composed)",
    "eye": "the eye joint",
}
#: Roles on the centre line.
CENTRE_ROLES: dict[str, str] = {
    "root": "the root joint (index 0: the pelvis; its rotation is the body's orientation)",
    "spine": "the spine joints, bottom to top",
    "neck": "the neck joints, bottom to top",
    "head": "the head joint",
    "jaw": "the jaw joint where the rig has one",
}
#: Every role name.
ROLES: tuple[str, ...] = (*SIDED_ROLES, *CENTRE_ROLES)
#: Roles that may hold no joint.
OPTIONAL_ROLES = frozenset({"pelvis_half", "toes", "palm", "jaw"})
#: Roles that hold exactly one joint (per side).
SINGLE_ROLES = frozenset({"hip", "knee", "ankle", "clavicle", "shoulder", "elbow", "wrist",
                          "eye", "root", "head"})
_COMPOSED = {"foot": ("ankle", "toes"), "fingers": FINGERS, "hand": ("wrist", "palm", "fingers")}


def _frozen(table: Mapping[str, tuple[str, ...]]) -> Mapping[str, tuple[str, ...]]:
    return MappingProxyType({k: tuple(v) for k, v in table.items()})


@dataclass(frozen=True)
class JointRoles:
    """The joint roles of one body backend (module docstring).

    Build with the joint names of the body and, per side and role of :data:`SIDED_ROLES`
    (without the composed ``foot``, ``fingers`` and ``hand``), the role's joint names, and the
    same for :data:`CENTRE_ROLES`; the table checks itself (known names, every joint in some
    role, sides disjoint, twins paired) and raises ValueError otherwise.

    Attributes:
        backend: the body backend's name (``"anny"``, ``"smplx"``).
        joint_names: the J joint names, in the body's order.
        left, right: role -> joint names on that side (composed roles included).
        centre: role -> joint names on the centre line.
    """

    backend: str
    joint_names: tuple[str, ...]
    left: Mapping[str, tuple[str, ...]]
    right: Mapping[str, tuple[str, ...]]
    centre: Mapping[str, tuple[str, ...]]
    _index: Mapping[str, int] = field(init=False, repr=False, compare=False)
    _sides: tuple[Side | None, ...] = field(init=False, repr=False, compare=False)
    _mirror: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        names = tuple(self.joint_names)
        set_(self, "joint_names", names)
        set_(self, "_index", MappingProxyType({n: i for i, n in enumerate(names)}))
        given = {p for p in SIDED_ROLES if p not in _COMPOSED}
        for label, table, expected in (("left", self.left, given), ("right", self.right, given),
                                       ("centre", self.centre, set(CENTRE_ROLES))):
            if set(table) != expected:
                raise ValueError(f"{self.backend} joint roles: the {label} roles must be "
                                 f"{sorted(expected)}, got {sorted(table)}.")
        left, right = dict(self.left), dict(self.right)
        for side in (left, right):
            for role, parts in _COMPOSED.items():
                side[role] = tuple(n for p in parts for n in side[p])
        set_(self, "left", _frozen({r: left[r] for r in SIDED_ROLES}))
        set_(self, "right", _frozen({r: right[r] for r in SIDED_ROLES}))
        set_(self, "centre", _frozen({r: self.centre[r] for r in CENTRE_ROLES}))
        for label, table in (("left", self.left), ("right", self.right),
                             ("centre", self.centre)):
            for role, joints in table.items():
                unknown = [n for n in joints if n not in self._index]
                if unknown:
                    raise ValueError(f"{self.backend} joint roles: {label} {role!r} names "
                                     f"unknown joints {unknown}.")
                if role in SINGLE_ROLES and len(joints) != 1:
                    raise ValueError(f"{self.backend} joint roles: {label} {role!r} must be "
                                     f"one joint, got {list(joints)}.")
                if not joints and role not in OPTIONAL_ROLES:
                    raise ValueError(f"{self.backend} joint roles: {label} {role!r} is empty.")
        sides: list[Side | None] = [None] * len(names)
        mirror = list(range(len(names)))
        for role in SIDED_ROLES:
            lj, rj = self.left[role], self.right[role]
            if len(lj) != len(rj):
                raise ValueError(f"{self.backend} joint roles: {role!r} has {len(lj)} left "
                                 f"joints but {len(rj)} right ones.")
            for a, b in zip(lj, rj, strict=True):
                i, k = self._index[a], self._index[b]
                if (sides[i] == "right" or sides[k] == "left" or mirror[i] not in (i, k)
                        or mirror[k] not in (k, i)):
                    raise ValueError(f"{self.backend} joint roles: {a!r} and {b!r} of "
                                     f"{role!r} contradict the other roles' sides or twins.")
                sides[i], sides[k] = "left", "right"
                mirror[i], mirror[k] = k, i
        centre = {n for joints in self.centre.values() for n in joints}
        sided = [n for n in centre if sides[self._index[n]] is not None]
        if sided:
            raise ValueError(f"{self.backend} joint roles: centre joints {sided} also have a "
                             "side.")
        roleless = [n for i, n in enumerate(names) if sides[i] is None and n not in centre]
        if roleless:
            raise ValueError(f"{self.backend} joint roles: joints {roleless} have no role; "
                             "give each joint of the rig a role.")
        set_(self, "_sides", tuple(sides))
        set_(self, "_mirror", tuple(mirror))

    # --- queries ----------------------------------------------------------------------------
    def names(self, role: str, side: Side | None = None) -> tuple[str, ...]:
        """Joint names of ``role``, proximal to distal.

        Args:
            role: a name of :data:`ROLES`.
            side: ``"left"`` or ``"right"`` for a sided role (None: left then right); None
                for a centre role.
        """
        if role in CENTRE_ROLES:
            if side is not None:
                raise ValueError(f"joint role {role!r} is on the centre line; pass side=None, "
                                 f"not {side!r}.")
            return self.centre[role]
        if role not in SIDED_ROLES:
            raise ValueError(f"Unknown joint role {role!r}; available: {list(ROLES)}")
        if side is None:
            return self.left[role] + self.right[role]
        if side not in SIDES:
            raise ValueError(f"side must be 'left', 'right' or None, got {side!r}.")
        return (self.left if side == "left" else self.right)[role]

    def ids(self, role: str, side: Side | None = None) -> torch.Tensor:
        """(n,) LongTensor (CPU) of the joint indices of :meth:`names`, in that order."""
        return torch.tensor([self._index[n] for n in self.names(role, side)], dtype=torch.long)

    def index(self, role: str, side: Side | None = None) -> int:
        """The joint index of a one-joint role (:data:`SINGLE_ROLES`); sided roles need
        ``side``."""
        if role in SIDED_ROLES and side is None:
            raise ValueError(f"joint role {role!r} has a joint per side; pass side='left' or "
                             "'right'.")
        joints = self.names(role, side)
        if len(joints) != 1:
            raise ValueError(f"joint role {role!r} holds {len(joints)} joints, not one; use "
                             "ids() for it.")
        return self._index[joints[0]]

    def pair(self, role: str) -> tuple[int, int]:
        """(left, right) joint indices of a one-joint sided role (``"knee"``, ``"wrist"``)."""
        if role not in SIDED_ROLES:
            if role in CENTRE_ROLES:
                raise ValueError(f"joint role {role!r} is on the centre line; it has no pair.")
            raise ValueError(f"Unknown joint role {role!r}; available: {list(ROLES)}")
        return self.index(role, "left"), self.index(role, "right")

    def mask(self, *roles: str, side: Side | None = None) -> torch.Tensor:
        """(J,) BoolTensor (CPU): the joints of any of ``roles`` (on ``side``, or both)."""
        out = torch.zeros(len(self.joint_names), dtype=torch.bool)
        for role in roles:
            out[self.ids(role, side)] = True
        return out

    def side_of(self, joint: str | int) -> Side | None:
        """``"left"``, ``"right"`` or None (centre line) for a joint name or index."""
        return self._sides[self._joint(joint)]

    @property
    def sides(self) -> tuple[Side | None, ...]:
        """(J,) the side of every joint (None on the centre line)."""
        return self._sides

    @property
    def mirror(self) -> torch.Tensor:
        """(J,) LongTensor (CPU): each joint's left-right twin, itself on the centre line (an
        involution: ``mirror[mirror]`` is ``arange(J)``)."""
        return torch.tensor(self._mirror, dtype=torch.long)

    def mirror_name(self, joint: str | int) -> str:
        """The name of a joint's left-right twin (itself on the centre line)."""
        return self.joint_names[self._mirror[self._joint(joint)]]

    def region_parts(self) -> dict[str, list[str]]:
        """Joint names per vertex-region part (:func:`goalgrasp.body.regions.compute_regions`):
        both hands, feet and forearms, the head (head, jaw, eyes) and each right finger."""
        head = [*self.centre["head"], *self.centre["jaw"], *self.names("eye")]
        return {
            "right_hand": list(self.right["hand"]), "left_hand": list(self.left["hand"]),
            "right_foot": list(self.right["foot"]), "left_foot": list(self.left["foot"]),
            "head": head,
            "right_forearm": list(self.right["forearm"]),
            "left_forearm": list(self.left["forearm"]),
            **{f"right_{f}": list(self.right[f]) for f in FINGERS},
        }

    def _joint(self, joint: str | int) -> int:
        if isinstance(joint, str):
            if joint not in self._index:
                raise ValueError(f"Unknown joint {joint!r} for body model {self.backend!r}; "
                                 f"available: {list(self.joint_names)}")
            return self._index[joint]
        try:
            index = operator.index(joint)
        except TypeError:
            index = -1
        if isinstance(joint, bool) or not 0 <= index < len(self.joint_names):
            raise ValueError(f"joint must be a name or an index in [0, "
                             f"{len(self.joint_names)}), got {joint!r}.")
        return index

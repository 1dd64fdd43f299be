"""Which Anny joint stands for which SMPL-X joint (the retargeting's skeleton map).

Built from the two backends' joint roles (:mod:`goalgrasp.body.roles`), never from name
matching. For every SMPL-X joint ``j``:

- ``base[j]``: the Anny joint its target is measured from (its counterpart: pelvis -> root,
  hips, knees, ankles, collars -> clavicles, shoulders, elbows, wrists, fingers knuckle to tip
  in order, head, eyes; the spine and neck joints take the Anny spine or neck joint at the
  nearest relative height between pelvis and head; the ball of the foot -> the ankle, the
  jaw -> the head, as Anny's rig has neither);
- ``carrier[j]``: the Anny bone whose rotation carries the rest offset from ``base[j]`` to
  the SMPL-X joint (the bone ending at the base for a true counterpart, the base itself for
  a stand-in);
- ``segment[j]``: the Anny bone whose rotation starts SMPL-X joint ``j``'s rotation (the one
  that ends at the counterpart of ``j``'s only child, else the base);
- ``mapped[j]``: True for a true counterpart (the joint errors use those).

Segment labels (trunk, head, thigh, shin, foot, clavicle, upper arm, forearm, palm and each
finger, per side) restrict the surface correspondences to matching body parts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from goalgrasp.body.base import BodyModel
from goalgrasp.body.regions import FINGERS

__all__ = ["JointMap", "build_joint_map", "joint_labels", "NEUTRAL_ROLES"]

#: SMPL-X joints kept at the identity (neutral) rotation: the jaw and the eyes.
NEUTRAL_ROLES = ("jaw", "eye")
_SINGLE = ("root", "head", "hip", "knee", "ankle", "clavicle", "shoulder", "elbow", "wrist",
           "eye")
_LABEL_ROLES = ("root", "head", "hip", "knee", "ankle", "clavicle", "shoulder", "elbow",
                "wrist", *FINGERS)


@dataclass(frozen=True)
class JointMap:
    """The map from SMPL-X's joints to Anny's (module docstring); arrays of length 55."""

    base: np.ndarray
    carrier: np.ndarray
    segment: np.ndarray
    mapped: np.ndarray
    neutral: np.ndarray  #: (55,) bool: jaw and eyes, kept at the identity
    body: np.ndarray     #: (22,) SMPL-X body joint ids (pelvis to wrists, balls of the feet)
    fingers: np.ndarray  #: (30,) SMPL-X finger joint ids


def _sides(role: str) -> tuple[str | None, ...]:
    return (None,) if role in ("root", "head", "spine", "neck", "jaw") else ("left", "right")


def joint_labels(body: BodyModel) -> np.ndarray:
    """(J,) int segment label of each joint: the nearest joint up its chain (itself included)
    that holds one of the roles root, head, hip, knee, ankle, clavicle, shoulder, elbow,
    wrist or a finger, per side; equal labels mean the same body part in every backend."""
    code: dict[int, int] = {}
    k = 0
    for role in _LABEL_ROLES:
        for side in _sides(role):
            for j in body.roles.ids(role, side).tolist():
                code[int(j)] = k
            k += 1
    labels = np.full(body.num_joints, -1, dtype=np.int64)
    for j in range(body.num_joints):
        walk = j
        while walk not in code and walk > 0:
            walk = body.parents[walk]
        labels[j] = code.get(walk, 0)
    return labels


def _chain(body: BodyModel, roles: tuple[str, ...]) -> list[int]:
    return [int(j) for r in roles for j in body.roles.ids(r).tolist()]


def build_joint_map(smplx: BodyModel, anny: BodyModel, smplx_rest: np.ndarray,
                    anny_rest: np.ndarray) -> JointMap:
    """The map for two backends (module docstring).

    Args:
        smplx, anny: the SMPL-X and Anny backends.
        smplx_rest: (55, 3) SMPL-X rest joints; anny_rest: (J, 3) Anny rest joints, meters
            (used only to pair the spine and neck joints by relative height).
    """
    n = smplx.num_joints
    base = np.full(n, -1, dtype=np.int64)
    mapped = np.zeros(n, dtype=bool)
    sx, an = smplx.roles, anny.roles
    for role in (*_SINGLE, *FINGERS):
        for side in _sides(role):
            a_ids, s_ids = an.ids(role, side).tolist(), sx.ids(role, side).tolist()
            if len(a_ids) == len(s_ids):
                base[s_ids], mapped[s_ids] = a_ids, True

    def height(rest: np.ndarray, body: BodyModel, j: int) -> float:
        lo, hi = rest[body.roles.index("root"), 2], rest[body.roles.index("head"), 2]
        return float((rest[j, 2] - lo) / max(hi - lo, 1e-6))

    anny_chain = _chain(anny, ("spine", "neck"))
    for j in _chain(smplx, ("spine", "neck")):
        h = height(smplx_rest, smplx, j)
        base[j] = min(anny_chain, key=lambda a: abs(height(anny_rest, anny, a) - h))
        mapped[j] = True
    for side in ("left", "right"):  # the ball of the foot: the ankle stands in
        base[sx.ids("toes", side).tolist()] = an.index("ankle", side)
    head = an.index("head")
    for j in range(n):  # the jaw (and anything else unpaired): the nearest mapped ancestor
        walk = j
        while base[j] < 0:
            walk = smplx.parents[walk]
            base[j] = base[walk] if walk >= 0 and base[walk] >= 0 else (head if walk < 0
                                                                       else -1)
    a_par = np.asarray(anny.parents)
    carrier = np.where(mapped, np.maximum(a_par[base], 0), base)
    carrier[0] = base[0]
    children = [[c for c in range(n) if smplx.parents[c] == j] for j in range(n)]
    segment = base.copy()
    for j in range(n):
        if len(children[j]) == 1 and mapped[children[j][0]]:
            segment[j] = max(a_par[base[children[j][0]]], 0)
    neutral = np.zeros(n, dtype=bool)
    for role in NEUTRAL_ROLES:
        for side in _sides(role):
            neutral[sx.ids(role, side).tolist()] = True
    fingers = np.array(sorted(_chain_sided(smplx, FINGERS)), dtype=np.int64)
    rest = set(range(n)) - set(fingers.tolist()) - set(np.flatnonzero(neutral).tolist())
    body_ids = np.array(sorted(rest), dtype=np.int64)
    return JointMap(base=base, carrier=carrier, segment=segment, mapped=mapped,
                    neutral=neutral, body=body_ids, fingers=fingers)


def _chain_sided(body: BodyModel, roles: tuple[str, ...]) -> list[int]:
    return [int(j) for r in roles for s in ("left", "right") for j in body.roles.ids(r, s)]

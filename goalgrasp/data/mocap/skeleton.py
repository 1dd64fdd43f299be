"""Which points of a CMU skeleton play which part, and a clip made ready to measure or retarget.

A :class:`~goalgrasp.data.mocap.clip.MocapClip` holds joint positions only (z-up, meters,
ground at 0). Retargeting (``goalgrasp.synth.mocap_retarget``) and the naturalness figures
(:mod:`goalgrasp.metrics.naturalness`) need to know which point is the left knee, the neck base
and so on; :func:`skeleton_roles` finds them from the joint names of the three CMU skeletons in
``shared/data/mocap`` by the one alias table :data:`~goalgrasp.data.mocap.clip.ROLE_ALIASES`
(its docstring lists which name is which joint in each skeleton).

Units of the Daz-friendly files: every clip uses the same skeleton (hip-to-ankle 82.2 file
units, hip joints 17.6 apart), so the file unit is that of the figure, not of the subject. Read
against the ASF of the same trials (subject 2: leg 0.840 m, walking path 3.36 m in ``02_01``;
subject 3: leg 0.835 m) one unit is 0.0101-0.0105 m: :data:`DAZ_BVH_SCALE` = 0.0102 m (the
figure is then 1.70 m tall by its legs). Each Daz file also starts with a rest (T-pose) frame,
sometimes held for up to 0.4 s, blended into the motion over about 5 frames (40 ms);
:func:`lead_in_frames` finds it and :func:`prepare_clip` drops it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from goalgrasp.data.mocap.bvh import read_bvh
from goalgrasp.data.mocap.clip import ROLE_ALIASES, MocapClip

__all__ = [
    "SKELETON_ROLES",
    "OPTIONAL_ROLES",
    "DAZ_BVH_SCALE",
    "LEAD_IN_SPEED",
    "LEAD_IN_SECONDS",
    "LEAD_IN_GAP",
    "skeleton_roles",
    "is_daz_skeleton",
    "read_cmu_bvh",
    "lead_in_frames",
    "prepare_clip",
    "naturalness_roles",
]

SKELETON_ROLES = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
                  "right_ankle", "left_toe", "right_toe", "neck_base", "head", "left_eye",
                  "right_eye", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                  "left_wrist", "right_wrist")
"""Roles of the points a clip needs for retargeting."""
OPTIONAL_ROLES = ("head", "left_eye", "right_eye")
"""Roles a clip may lack (the head then follows the neck; no head roll is measured)."""

DAZ_BVH_SCALE = 0.0102
"""Meters per file unit of the Daz-friendly CMU BVH files (module docstring)."""
LEAD_IN_SPEED = 3.0
"""Speed (m/s) of a wrist or elbow relative to the pelvis above which a frame near the start
is still the rest-pose blend (arms swing below 1.5 m/s in a walk)."""
LEAD_IN_SECONDS = 1.0
"""Seconds at the start searched for the rest-pose lead-in."""
LEAD_IN_GAP = 0.03
"""Seconds of ordinary motion that end the lead-in (shorter calm runs inside it are kept)."""


def skeleton_roles(joint_names: tuple[str, ...] | list[str],
                   roles: Mapping[str, str] | None = None) -> dict[str, int]:
    """Role -> point index for a skeleton's point names (:data:`ROLE_ALIASES`).

    Args:
        joint_names: (J,) point names of a clip (``MocapClip.joint_names``).
        roles: optional role -> joint name overrides.
    Returns:
        Every role of :data:`SKELETON_ROLES` found; the optional ones may be missing.
    Raises:
        ValueError: a required role is not found (the message lists the names), or an override
            names an unknown role or joint.
    """
    names = list(joint_names)
    lower = [n.lower() for n in names]
    found = {role: lower.index(hit) for role, aliases in ROLE_ALIASES.items()
             if role in SKELETON_ROLES
             and (hit := next((a for a in aliases if a in lower), None)) is not None}
    unknown = sorted(set(roles or {}) - set(SKELETON_ROLES))
    if unknown:
        raise ValueError(f"unknown role {unknown[0]!r}; roles are {SKELETON_ROLES}.")
    absent = {role: name for role, name in (roles or {}).items() if name not in names}
    if absent:
        role, name = next(iter(absent.items()))
        raise ValueError(f"role {role!r} names joint {name!r}, which is not in the clip; joints "
                         f"are {names}.")
    found.update({role: names.index(name) for role, name in (roles or {}).items()})
    missing = [r for r in SKELETON_ROLES if r not in found and r not in OPTIONAL_ROLES]
    if missing:
        raise ValueError(f"no joint found for roles {missing} among {list(joint_names)}; pass "
                         f"roles={{role: joint name}}.")
    return found


def is_daz_skeleton(joint_names: tuple[str, ...] | list[str]) -> bool:
    """True for the Daz-friendly CMU skeleton (it has ``lThigh``, ``lShin`` and ``lShldr``)."""
    lower = {n.lower() for n in joint_names}
    return {"lthigh", "lshin", "lshldr"} <= lower


def read_cmu_bvh(path: str | Path) -> MocapClip:
    """Read a CMU BVH file in meters: the Daz-friendly files at :data:`DAZ_BVH_SCALE`, others
    (the 3ds Max friendly release) at ``read_bvh``'s default unit."""
    clip = read_bvh(path, scale=1.0)
    if is_daz_skeleton(clip.joint_names):
        return read_bvh(path, scale=DAZ_BVH_SCALE)
    return read_bvh(path)


def lead_in_frames(clip: MocapClip, roles: Mapping[str, int] | None = None,
                   speed: float = LEAD_IN_SPEED, seconds: float = LEAD_IN_SECONDS) -> int:
    """Number of frames at the start that belong to a rest-pose lead-in.

    The lead-in is the run of frames from the first one that are either raised (both arms
    within 30 deg of horizontal: a T-pose) or reached fast (a wrist or elbow moving faster than
    ``speed`` relative to the pelvis, in the clip's meters), allowing calm gaps of up to
    :data:`LEAD_IN_GAP`; it ends at the latest after ``seconds``. 0 when frame 0 is neither, or
    when the whole window is (no lead-in, only motion).
    """
    r = dict(roles) if roles is not None else skeleton_roles(clip.joint_names)
    p = clip.positions
    horizon = min(clip.num_frames, max(2, int(round(seconds * clip.fps)) + 1))
    arms = [r[f"{s}_{j}"] for s in ("left", "right") for j in ("wrist", "elbow")]
    rel = p[:horizon, arms] - p[:horizon, r["pelvis"]][:, None]
    fast = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=1) * clip.fps > speed
    raised = np.ones(horizon, dtype=bool)
    for side in ("left", "right"):
        arm = p[:horizon, r[f"{side}_wrist"]] - p[:horizon, r[f"{side}_shoulder"]]
        sin_elevation = arm[:, 2] / np.maximum(np.linalg.norm(arm, axis=-1), 1e-9)
        raised &= sin_elevation > -np.sin(np.radians(30.0))
    # Frame k is bad when raised or reached fast (frame 0: when it leaves fast).
    bad = np.concatenate([fast[:1], fast]) | raised
    if not bad[0]:
        return 0
    gap = max(1, int(round(LEAD_IN_GAP * clip.fps)))
    last = 0
    for k in range(1, horizon):
        if bad[k]:
            last = k
        elif k - last > gap:
            break
    return 0 if last >= horizon - 1 else last + 1


def prepare_clip(clip: MocapClip, fps: float = 30.0,
                 roles: Mapping[str, int] | None = None) -> MocapClip:
    """The clip without its rest-pose lead-in (:func:`lead_in_frames`), at ``fps``, with its
    lowest foot point (ankles and toes over the whole clip) at z = 0."""
    r = dict(roles) if roles is not None else skeleton_roles(clip.joint_names)
    start = lead_in_frames(clip, r)
    if clip.num_frames - start < 2:
        raise ValueError(f"{clip.source or 'the clip'} has {clip.num_frames} frames, {start} of "
                         f"them lead-in; at least 2 more are needed.")
    positions = clip.positions[start:].copy()
    feet = [r[f"{s}_{j}"] for s in ("left", "right") for j in ("ankle", "toe")]
    positions[..., 2] -= positions[:, feet, 2].min()
    trimmed = MocapClip(clip.fps, clip.joint_names, clip.parents.copy(), positions,
                        dict(clip.roles), clip.source)
    return trimmed.resample(fps)


def naturalness_roles(roles: Mapping[str, int]) -> dict[str, int]:
    """The ``goalgrasp.metrics.naturalness`` roles of a clip's :func:`skeleton_roles`."""
    names = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
             "right_ankle", "left_toe", "right_toe", "neck_base", "left_eye", "right_eye",
             "head", "left_wrist", "right_wrist")
    return {n: int(roles[n]) for n in names if n in roles}

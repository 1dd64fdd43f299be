"""Which hand grasps: ``hand="right"|"left"|"auto"`` of :func:`goalgrasp.pipeline.generate`.

The networks grasp with the right hand; a left-hand motion is the right-hand motion of the
mirrored scene, mirrored back (``docs/hands.md``; the mirroring is in
:mod:`goalgrasp.body.mirror`, :mod:`goalgrasp.objects.mirror` and
:mod:`goalgrasp.motion_mirror`). ``"auto"`` chooses per scene (:func:`choose_hand`), in this
order:

1. **Which side of the approach the object lies on**: the object's centre more than
   :data:`LATERAL_MIN_M` left of the line from the start along the start heading (the walking
   direction) -> the left hand; more than that to the right -> the right hand.
2. **Where a handle points** (only for objects with a loop, genus >= 1, e.g. a mug): the handle
   direction is estimated cheaply as the horizontal direction from the object's area-weighted
   surface centroid to its bounding-box centre (a handle widens the box on its side but holds
   little area), in the object's canonical frame (:func:`handle_direction`). Pointing more
   than 30 degrees to the left of the approach (the direction from the start to the object)
   -> the left hand; as far to the right -> the right hand.
3. Otherwise the right hand (the networks' own).

The support is not a criterion: the default table stands beyond the object, on the side away
from the person, so it leaves both hands free; a support beside the person is not modelled.
The choice and why are recorded in each motion's ``meta["hand"]`` and ``meta["hand_choice"]``.

Conventions: world frame, meters, +z up, headings in radians from +x, counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from goalgrasp.objects import ObjectMesh, PlacedObject

__all__ = ["HAND_MODES", "HANDLE_MIN_SIN", "LATERAL_MIN_M", "HandChoice", "check_hand",
           "choose_hand", "handle_direction"]

#: The accepted ``hand`` values.
HAND_MODES = ("right", "left", "auto")
#: The object's centre must be this far beside the walking line to decide, meters.
LATERAL_MIN_M = 0.10
#: A handle decides when the sine of its angle from the approach exceeds this (30 degrees).
HANDLE_MIN_SIN = 0.5
#: A handle offset (centroid to box centre) shorter than this is no handle, meters.
_HANDLE_MIN_OFFSET_M = 0.005


@dataclass(frozen=True)
class HandChoice:
    """The grasping hand of a scene and why.

    Attributes:
        hand: ``"right"`` or ``"left"``.
        mode: what was asked: ``"right"``, ``"left"`` or ``"auto"``.
        reason: ``"given"``, ``"object side"``, ``"handle"`` or ``"default"``.
        lateral_m: the object's centre left (+) or right (-) of the walking line, meters
            (auto only, else None).
        handle_side: sine of the handle's angle left (+) of the approach, or None (no handle,
            or not auto).
    """

    hand: str
    mode: str
    reason: str
    lateral_m: float | None = None
    handle_side: float | None = None

    def meta(self) -> dict[str, Any]:
        """JSON-able record for ``motion.meta["hand_choice"]``."""
        return {k: (round(v, 4) if isinstance(v, float) else v)
                for k, v in asdict(self).items() if v is not None}


def check_hand(hand: str) -> str:
    """``hand`` lower-cased, or a one-line ValueError naming the choices."""
    value = str(hand).strip().lower() if isinstance(hand, str) else hand
    if value not in HAND_MODES:
        raise ValueError(f"hand must be 'right', 'left' or 'auto', got {hand!r}.")
    return value


def handle_direction(obj: ObjectMesh) -> np.ndarray | None:
    """(2,) unit horizontal direction a handle points to in the canonical frame, or None for
    objects without a loop (genus 0) or whose offset is under 5 mm (module docstring)."""
    mesh = obj.to_trimesh()
    if mesh.euler_number >= 2:
        return None
    area = mesh.area_faces
    if float(area.sum()) <= 0:
        return None
    centroid = (mesh.triangles_center[:, :2] * area[:, None]).sum(0) / area.sum()
    lo, hi = obj.vertices[:, :2].min(0), obj.vertices[:, :2].max(0)
    offset = (lo + hi) / 2.0 - centroid
    norm = float(np.linalg.norm(offset))
    return None if norm < _HANDLE_MIN_OFFSET_M else offset / norm


def choose_hand(placed: PlacedObject, start_xy, start_heading: float) -> HandChoice:
    """The ``"auto"`` hand for an object placed in the world and a start (module docstring).

    Args:
        placed: the object in the world.
        start_xy: (2,) the start's ground position, meters.
        start_heading: the start's heading, radians.
    """
    start = np.asarray(start_xy, np.float64).reshape(2)
    rel = np.asarray(placed.centre[:2], np.float64) - start
    left = np.array([-math.sin(start_heading), math.cos(start_heading)])
    lateral = float(rel @ left)
    side = None
    handle = handle_direction(placed.object)
    distance = float(np.linalg.norm(rel))
    if handle is not None and distance > 1e-6:
        world = placed.pose[:2, :2].astype(np.float64) @ handle
        approach = rel / distance
        side = float(approach[0] * world[1] - approach[1] * world[0])
    if abs(lateral) > LATERAL_MIN_M:
        hand, reason = ("left" if lateral > 0 else "right"), "object side"
    elif side is not None and abs(side) > HANDLE_MIN_SIN:
        hand, reason = ("left" if side > 0 else "right"), "handle"
    else:
        hand, reason = "right", "default"
    return HandChoice(hand, "auto", reason, lateral, side)

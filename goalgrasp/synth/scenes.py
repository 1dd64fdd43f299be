"""Scenes of the synthetic corpus: a table, an object on it, a body shape, an approach side.

Conventions (DESIGN §2): right-handed world, +z up, ground z = 0, meters, radians.

What one static-grasp scene is (every number is a module constant):

- **Support**: an axis-aligned box standing on the ground, centred on the world origin in x/y,
  its top :data:`HIGH_TOP_M` (0.60-1.10 m, tables, counters) high, or for a share
  :data:`LOW_SHARE` (15 %) of scenes :data:`LOW_TOP_M` (0.30-0.55 m, coffee tables, low
  shelves), with the widths and depths of :data:`HIGH_TABLE_SIZE_M` / :data:`LOW_TABLE_SIZE_M`
  (grown where a large object would not fit).
- **Approach side**: one of the table's four sides, uniform. The body stands outside that side
  facing the table; :attr:`Scene.approach_direction` is the horizontal unit vector from the
  body's side towards the object (the inward normal of that edge, so one of +-x, +-y; rotate
  the whole scene about z for other headings).
- **Object**: upright on the top (bottom centre at the top's height), yaw uniform in
  [-pi, pi), its bottom centre :data:`EDGE_INSET_M` (6-25 cm) in from the body's edge
  (starting further in when the rotated object would overhang: its whole footprint stays
  :data:`MARGIN_M` inside the top), anywhere along that edge.
- **Body shape**: adult Anny phenotypes (:func:`sample_shapes`).

Object pools come from :mod:`goalgrasp.objects.catalogue` (``list_gso_objects``, the GSO
folder's ``index.json``, and ``builtin_pool``). Splits: :func:`split_of` is a fixed rule on the
name (SHA-1 of the UTF-8 name, first byte mod 10 == 0 -> "validation", about 10 %), so an object
has the same split whatever set is present; built-ins are "train" except
:data:`VALIDATION_BUILTINS`.

Determinism: scene ``i`` of a stream with seed ``s`` is drawn from
``numpy.random.default_rng([s, i])`` alone (:func:`scene_stream`, :func:`scene_at`), so a
resumed run reproduces the same scenes.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalgrasp.data.sequence import SPLITS
from goalgrasp.objects import ObjectMesh
from goalgrasp.objects.catalogue import ObjectEntry, load_pool_object

__all__ = [
    "AGE",
    "EDGE_INSET_M",
    "GENDER",
    "HIGH_TABLE_SIZE_M",
    "HIGH_TOP_M",
    "LOW_SHARE",
    "LOW_TABLE_SIZE_M",
    "LOW_TOP_M",
    "MARGIN_M",
    "MUSCLE",
    "PROPORTIONS",
    "STATURE_M",
    "VALIDATION_BUILTINS",
    "WEIGHT",
    "Scene",
    "object_split",
    "sample_scene",
    "sample_shapes",
    "scene_at",
    "scene_stream",
    "split_of",
]

#: Table top height range (most scenes), meters.
HIGH_TOP_M = (0.60, 1.10)
#: Low surface (coffee table, low shelf) top height range, meters.
LOW_TOP_M = (0.30, 0.55)
#: Share of scenes on a low surface.
LOW_SHARE = 0.15
#: (width along the body's edge, depth away from it) ranges of a table, meters.
HIGH_TABLE_SIZE_M = ((0.80, 1.80), (0.60, 1.00))
#: (width, depth) ranges of a low surface, meters.
LOW_TABLE_SIZE_M = ((0.60, 1.40), (0.45, 0.80))
#: Distance from the body's table edge to the object's bottom centre, meters.
EDGE_INSET_M = (0.06, 0.25)
#: Smallest gap between the object's footprint and the table's edges, meters.
MARGIN_M = 0.01
#: Stature range of the sampled bodies (``body.heights``), meters.
STATURE_M = (1.50, 1.95)
#: Phenotype ranges of the sampled adults (Anny, all in [0, 1]); height is solved for.
GENDER = (0.0, 1.0)
AGE = (0.67, 0.85)
MUSCLE = (0.2, 0.8)
WEIGHT = (0.2, 0.8)
PROPORTIONS = (0.3, 0.7)
#: Built-in objects held back for validation.
VALIDATION_BUILTINS = ("wineglass", "banana")

_PHENOTYPES = ("gender", "age", "muscle", "weight", "height", "proportions")
_HEIGHT = _PHENOTYPES.index("height")
_BISECTION_STEPS = 16  # phenotype resolution 2**-17, well under 0.1 mm of stature
_STATURE_TOL_M = 0.002
_TARGET_MARGIN_M = 0.001  # targets 1 mm inside STATURE_M so solutions stay inside it
_CHUNK = 64
# Inward edge normals (the approach direction) of the four table sides.
_SIDES = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


@dataclass(frozen=True, eq=False)
class Scene:
    """One static-grasp scene (world frame, meters, +z up).

    Attributes:
        object_source: ``"builtin:NAME"``, ``"gso:NAME"`` or a mesh path.
        object_name: short object name.
        object_position: (3,) float32 world position of the object's bottom centre (on the
            support top).
        object_yaw: object rotation about +z, radians in [-pi, pi).
        support_centre: (3,) float32 centre of the support box (z = half its height).
        support_size: (3,) float32 side lengths of the support box along x, y, z.
        approach_direction: (3,) float32 horizontal unit vector from the body's side of the
            table towards the object (inward normal of the body's edge).
        shape: (6,) float32 Anny phenotypes (gender, age, muscle, weight, height, proportions).
        seed: the stream seed the scene was drawn with, or None.
        split: ``"train"`` or ``"validation"``.
        index: the scene's index in its stream, or None.
        stature: the body's standing height (``body.heights``), meters.
    """

    object_source: str
    object_name: str
    object_position: np.ndarray
    object_yaw: float
    support_centre: np.ndarray
    support_size: np.ndarray
    approach_direction: np.ndarray
    shape: np.ndarray
    seed: int | None
    split: str
    index: int | None = None
    stature: float = float("nan")

    @property
    def support_top(self) -> float:
        """Height of the support's top, meters."""
        return float(self.support_centre[2] + self.support_size[2] / 2)

    @property
    def low_surface(self) -> bool:
        """True when the support is a low surface (top under :data:`HIGH_TOP_M`)."""
        return self.support_top < HIGH_TOP_M[0]

    @property
    def object_pose(self) -> np.ndarray:
        """(4, 4) float32 object-to-world transform (yaw about +z, then translation)."""
        c, s = math.cos(self.object_yaw), math.sin(self.object_yaw)
        pose = np.eye(4, dtype=np.float32)
        pose[:2, :2] = [[c, -s], [s, c]]
        pose[:3, 3] = self.object_position
        return pose

    @property
    def edge_point(self) -> np.ndarray:
        """(3,) float32 ground point on the body's table edge straight in front of the object."""
        a = self.approach_direction.astype(np.float64)
        half = float(np.abs(self.support_size[:2] @ a[:2])) / 2
        edge = self.support_centre[:2] @ a[:2] - half  # the edge line's coordinate along a
        point = self.object_position.astype(np.float64)
        point = point - a * (point[:2] @ a[:2] - edge)
        point[2] = 0.0
        return point.astype(np.float32)

    @property
    def support(self) -> dict[str, np.ndarray]:
        """The support box as :attr:`goalgrasp.data.Sequence.support` stores it."""
        return {"centre": self.support_centre.copy(), "size": self.support_size.copy()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of every field (e.g. for a sequence's ``meta``)."""
        out: dict[str, Any] = {}
        for key in self.__dataclass_fields__:
            value = getattr(self, key)
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        return out


# ----------------------------------------------------------------------------- object pools


def split_of(name: str) -> str:
    """The split of an object by name: ``"validation"`` when the first byte of the SHA-1 of its
    UTF-8 name is 0 mod 10 (26 of 256 values, about 10 %), else ``"train"``.

    The rule depends only on the name, so objects missing from a folder get the same split.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}.")
    return "validation" if hashlib.sha1(name.encode("utf-8")).digest()[0] % 10 == 0 else "train"


def object_split(source: str, name: str | None = None) -> str:
    """The split of a pool object: built-ins by :data:`VALIDATION_BUILTINS`, others by
    :func:`split_of` on ``name`` (default: the name in ``"gso:NAME"``, or a path's stem)."""
    if source.startswith("builtin:"):
        return "validation" if source.removeprefix("builtin:") in VALIDATION_BUILTINS else "train"
    if name is None:
        name = source.removeprefix("gso:") if source.startswith("gso:") else Path(source).stem
    return split_of(name)


# ----------------------------------------------------------------------------- body shapes


def _check_anny(body: Any) -> None:
    name = getattr(body, "name", None)
    if name != "anny":
        raise ValueError(
            f"shape sampling supports the Anny body only, got body model {name!r}; SMPL-X shape "
            "sampling is not supported yet (use create_body('anny'))."
        )


def _draw_phenotypes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 6) float64 phenotypes (height still 0.5) and (n,) target statures, meters."""
    shapes = np.full((n, len(_PHENOTYPES)), 0.5)
    for key, bounds in (("gender", GENDER), ("age", AGE), ("muscle", MUSCLE),
                        ("weight", WEIGHT), ("proportions", PROPORTIONS)):
        shapes[:, _PHENOTYPES.index(key)] = rng.uniform(*bounds, size=n)
    targets = rng.uniform(STATURE_M[0] + _TARGET_MARGIN_M, STATURE_M[1] - _TARGET_MARGIN_M,
                          size=n)
    return shapes, targets


def _heights(body: Any, shapes: np.ndarray, fast: bool = False) -> np.ndarray:
    """(n,) statures in meters of phenotypes ``shapes`` (n, 6).

    ``fast``: only the z part of the rest-vertex blend-shape sum of ``AnnyBody.rest`` (no
    joints or bone orientations), about 3x cheaper than ``body.heights`` and equal to it; the
    search uses it and the result is checked with ``body.heights``.
    """
    with torch.no_grad():
        tensor = torch.as_tensor(shapes, dtype=body.dtype, device=body.device)
        if not fast:
            return body.heights(tensor).double().cpu().numpy()
        coeffs = body.blendshape_coefficients(tensor)
        z = body.template_vertices[:, 2] + coeffs @ body.blendshapes[:, :, 2]
        return (z.max(1).values - z.min(1).values).double().cpu().numpy()


def _solve_heights(
    body: Any, shapes: np.ndarray, targets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Set the height phenotype so ``body.heights`` meets ``targets`` (batched bisection).

    A fixed number of halvings of [0, 1] puts every solution on the same dyadic grid, so a
    shape does not depend on the batch it was solved in.

    Returns:
        (n, 6) float32 shapes and (n,) float64 statures in meters.
    """
    if len(shapes) == 0:
        return shapes.astype(np.float32), np.zeros(0)
    lo, hi = np.zeros(len(shapes)), np.ones(len(shapes))
    trial = shapes.copy()
    for _ in range(_BISECTION_STEPS):
        mid = (lo + hi) / 2
        trial[:, _HEIGHT] = mid
        below = _heights(body, trial, fast=True) < targets
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    trial[:, _HEIGHT] = (lo + hi) / 2
    out = trial.astype(np.float32)
    statures = _heights(body, out)
    worst = float(np.abs(statures - targets).max())
    if worst > _STATURE_TOL_M:
        raise RuntimeError(
            f"height phenotype search missed a target stature by {worst * 1000:.1f} mm; the "
            f"phenotype ranges no longer reach {STATURE_M} m with this body model."
        )
    return out, statures


def sample_shapes(body: Any, n: int, rng: np.random.Generator) -> np.ndarray:
    """Adult Anny shapes with statures uniform in :data:`STATURE_M` (1.50-1.95 m).

    Gender uniform in [0, 1] (0 male, 1 female), age in :data:`AGE` (anny's young adult anchor
    to middle age), muscle and weight in [0.2, 0.8], proportions in [0.3, 0.7]; the height
    phenotype is solved (bisection on ``body.heights``, batched) for a stature drawn uniformly.

    Args:
        body: an Anny body model (``create_body("anny")``).
        n: number of shapes.
        rng: numpy random generator.

    Returns:
        (n, 6) float32 phenotypes (gender, age, muscle, weight, height, proportions).

    Raises:
        ValueError: a non-Anny body (SMPL-X shape sampling is not supported yet), or bad ``n``.
    """
    _check_anny(body)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}.")
    shapes, targets = _draw_phenotypes(rng, int(n))
    return _solve_heights(body, shapes, targets)[0]


# ----------------------------------------------------------------------------- scenes


def _draw_layout(obj: ObjectMesh, rng: np.random.Generator) -> dict[str, Any]:
    """Support, approach side and object placement for ``obj`` (see the module docstring)."""
    low = bool(rng.random() < LOW_SHARE)
    top = float(rng.uniform(*(LOW_TOP_M if low else HIGH_TOP_M)))
    width_range, depth_range = LOW_TABLE_SIZE_M if low else HIGH_TABLE_SIZE_M
    width, depth = float(rng.uniform(*width_range)), float(rng.uniform(*depth_range))
    inward = _SIDES[int(rng.integers(len(_SIDES)))]
    along_axis = np.array([-inward[1], inward[0]])
    yaw = float(rng.uniform(-math.pi, math.pi))
    u_inset, u_along = float(rng.random()), float(rng.random())

    c, s = math.cos(yaw), math.sin(yaw)
    footprint = obj.vertices[:, :2].astype(np.float64) @ np.array([[c, s], [-s, c]])
    across, along = footprint @ inward, footprint @ along_axis
    near, far = -float(across.min()), float(across.max())  # towards / away from the body
    width = max(width, float(along.max() - along.min()) + 2 * MARGIN_M)
    inset_lo = max(EDGE_INSET_M[0], near + MARGIN_M)
    depth = max(depth, inset_lo + far + MARGIN_M)
    inset_hi = max(inset_lo, min(EDGE_INSET_M[1], depth - far - MARGIN_M))
    inset = inset_lo + u_inset * (inset_hi - inset_lo)
    along_lo = -width / 2 + MARGIN_M - float(along.min())
    along_hi = width / 2 - MARGIN_M - float(along.max())
    offset = along_lo + u_along * (along_hi - along_lo)

    position_xy = inward * (inset - depth / 2) + along_axis * offset
    size_xy = np.abs(inward) * depth + np.abs(along_axis) * width
    return {
        "object_position": np.array([*position_xy, top], dtype=np.float32),
        "object_yaw": yaw,
        "support_centre": np.array([0.0, 0.0, top / 2], dtype=np.float32),
        "support_size": np.array([*size_xy, top], dtype=np.float32),
        "approach_direction": np.array([*inward, 0.0], dtype=np.float32),
    }


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}.")


def sample_scene(
    obj: ObjectMesh,
    object_source: str,
    rng: np.random.Generator,
    body: Any,
    split: str,
    *,
    seed: int | None = None,
    index: int | None = None,
) -> Scene:
    """Draw one scene for ``obj`` (support, approach side, object placement, body shape).

    Args:
        obj: the object, canonical frame (``goalgrasp.objects``).
        object_source: its reference (``"builtin:NAME"``, ``"gso:NAME"`` or a path).
        rng: numpy random generator (the layout is drawn first, then the shape).
        body: the Anny body model, used to solve the stature.
        split: ``"train"`` or ``"validation"`` (recorded).
        seed, index: recorded in the scene (e.g. the stream seed and scene index).

    Raises:
        ValueError: a non-Anny body or an unknown split.
    """
    _check_anny(body)
    _check_split(split)
    layout = _draw_layout(obj, rng)
    shapes, targets = _draw_phenotypes(rng, 1)
    shapes, statures = _solve_heights(body, shapes, targets)
    return Scene(object_source=object_source, object_name=obj.name, shape=shapes[0],
                 seed=seed, split=split, index=index, stature=float(statures[0]), **layout)


def scene_stream(
    objects: Sequence[ObjectEntry],
    n: int,
    seed: int,
    body: Any,
    *,
    start: int = 0,
) -> Iterator[Scene]:
    """Yield scenes ``start .. start + n - 1`` of the stream ``seed``, deterministically.

    Scene ``i`` depends only on ``(seed, i)`` (and the ``objects`` list): it is drawn from
    ``numpy.random.default_rng([seed, i])``: the object (uniform over ``objects``), then as
    :func:`sample_scene`. Shapes are solved in batches of 64 for speed; the result does not
    depend on the batch. Each object's split is :func:`object_split`.

    Args:
        objects: the pool (:func:`~goalgrasp.objects.catalogue.list_gso_objects`,
            :func:`~goalgrasp.objects.catalogue.builtin_pool`, or both).
        n: number of scenes.
        seed: non-negative stream seed.
        body: the Anny body model.
        start: index of the first scene (to resume a run).

    Raises:
        ValueError: empty pool, bad ``n``/``seed``/``start``, or a non-Anny body.
    """
    _check_anny(body)
    for label, value in (("n", n), ("seed", seed), ("start", start)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"{label} must be a non-negative int, got {value!r}.")
    if len(objects) == 0:
        raise ValueError("objects is empty; pass list_gso_objects(...) and/or builtin_pool().")
    return _stream(list(objects), int(n), int(seed), body, int(start))


def _stream(objects: list[ObjectEntry], n: int, seed: int, body: Any,
            start: int) -> Iterator[Scene]:
    meshes: dict[str, ObjectMesh] = {}
    for first in range(start, start + n, _CHUNK):
        drawn = []
        for i in range(first, min(first + _CHUNK, start + n)):
            rng = np.random.default_rng([seed, i])
            entry = objects[int(rng.integers(len(objects)))]
            if entry.source not in meshes:
                meshes[entry.source] = load_pool_object(entry)
            layout = _draw_layout(meshes[entry.source], rng)
            drawn.append((i, entry, layout, *_draw_phenotypes(rng, 1)))
        shapes, statures = _solve_heights(
            body, np.concatenate([d[3] for d in drawn]), np.concatenate([d[4] for d in drawn])
        )
        for k, (i, entry, layout, _, _) in enumerate(drawn):
            yield Scene(object_source=entry.source, object_name=entry.name, shape=shapes[k],
                        seed=seed, split=object_split(entry.source, entry.name), index=i,
                        stature=float(statures[k]), **layout)


def scene_at(objects: Sequence[ObjectEntry], seed: int, index: int, body: Any) -> Scene:
    """Scene ``index`` of the stream ``seed`` (the same as :func:`scene_stream` yields)."""
    return next(iter(scene_stream(objects, 1, seed, body, start=index)))

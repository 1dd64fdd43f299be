"""What the object rests on: a support (a table, a box, a mesh, or nothing), world frame.

Forms (:func:`make_support` takes each as a string, as ``--support`` does):

- ``"table"`` (the default): a box standing on the ground whose top is the object's bottom,
  sized as the corpus's tables (``goalgrasp.synth.scenes``: tops of 0.60 m or more get
  :data:`TABLE_SIZE_M`, lower tops :data:`LOW_TABLE_SIZE_M`, both the middle of the corpus's
  ranges; grown when the object's footprint would not fit), its edges square to the approach
  (the horizontal direction from the person to the object), the object's bottom centre
  :data:`EDGE_INSET_M` in from the person's edge (further in when its footprint would overhang)
  and centred along that edge: the table stands on the side away from the person, who reaches
  over its free edge. An object on the ground (bottom under :data:`MIN_TOP_M`) gets no table.
- ``"none"``: nothing; the object floats (as before supports).
- ``"box:W,D,H"``: a box W wide (along the person's edge), D deep (away from the person), H
  high, meters, placed as the table (its top at H; the object's bottom should be at H).
- a mesh file path: read with the object checks (:func:`~goalgrasp.objects.load_object`:
  units, up axis, sizes), so in the canonical object frame (z up, bottom centre at the
  origin), then placed like the object: turned by the object's yaw and moved to the object's
  (x, y) on the ground (z = 0). Model the mesh with its top where the object stands.

Distances: :meth:`Support.signed_distance` (negative inside; exact and
differentiable: analytic for boxes, :class:`~goalgrasp.objects.ObjectSurface` for meshes).
Conventions: meters, +z up.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import torch

from goalgrasp.objects.mesh import PlacedObject, load_object
from goalgrasp.objects.surface import ObjectSurface

__all__ = ["EDGE_INSET_M", "LOW_TABLE_SIZE_M", "LOW_TOP_M", "MARGIN_M", "MIN_TOP_M",
           "SUPPORT_FORMS", "Support", "TABLE_SIZE_M", "box_support", "make_support",
           "mesh_support", "support_depth"]

#: (width along the person's edge, depth away from it) of the default table, meters.
TABLE_SIZE_M = (1.30, 0.80)
#: The same for tops under 0.60 m (coffee tables, low shelves), meters.
LOW_TABLE_SIZE_M = (1.00, 0.62)
#: Top height under which a top counts as low, meters (the corpus's ``HIGH_TOP_M[0]``).
LOW_TOP_M = 0.60
#: Object's bottom centre to the person's table edge, meters (middle of the corpus's 6-25 cm).
EDGE_INSET_M = 0.15
#: Gap kept between the object's footprint and the table's edges, meters.
MARGIN_M = 0.01
#: Object bottoms lower than this stand on the ground: the default gives them no table, m.
MIN_TOP_M = 0.02
#: How far a support standing on the ground is taken to go on down into it, meters.
_GROUND_DEPTH_M = 10.0
#: The accepted ``--support`` forms, for messages.
SUPPORT_FORMS = "'table' (default), 'none', 'box:W,D,H' (meters) or a mesh file path"

_BOX_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
                      np.int32)


@dataclass(eq=False)
class Support:
    """A support in the world frame.

    Attributes:
        kind: ``"none"``, ``"table"``, ``"box"`` or ``"mesh"``.
        vertices: (N, 3) float32 world vertices, meters (N = 0 for none).
        faces: (M, 3) int32 triangles (outward winding for boxes).
        box_centre: (3,) box centre, meters (boxes and tables; else None).
        box_size: (3,) side lengths along the box's axes (depth, width, height), meters.
        box_yaw: rotation of the box's first axis from +x about +z, radians.
        source: the mesh path for ``"mesh"``, else the form given.
    """

    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    box_centre: np.ndarray | None = None
    box_size: np.ndarray | None = None
    box_yaw: float = 0.0
    source: str = ""
    _surface: ObjectSurface | None = field(default=None, repr=False)
    _floor: float | None = field(default=None, repr=False)  # a grounded mesh's reading floor
    _box: dict = field(default_factory=dict, repr=False)  # (device, dtype) -> box tensors

    @property
    def empty(self) -> bool:
        """True when there is no support."""
        return len(self.faces) == 0

    @property
    def top(self) -> float:
        """Highest support point, meters (0 for none)."""
        return float(self.vertices[:, 2].max()) if len(self.vertices) else 0.0

    @property
    def bottom(self) -> float:
        """Lowest support point, meters (0 for none)."""
        return float(self.vertices[:, 2].min()) if len(self.vertices) else 0.0

    @property
    def grounded(self) -> bool:
        """True when the support stands on the ground (its bottom within :data:`MIN_TOP_M`
        of z = 0); :meth:`signed_distance` then reads it as going on down into the ground."""
        return not self.empty and self.bottom <= MIN_TOP_M

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (..., P) of world ``points`` (..., P, 3) to the support, meters,
        negative inside (+inf everywhere for none); differentiable.

        A support standing on the ground (its bottom within :data:`MIN_TOP_M` of z = 0) is
        measured as if it went on down into the ground: a point under it below the floor is
        inside, so the refinements move a foot under a table out sideways, not down through
        the table's bottom into the floor."""
        if self.empty:
            return torch.full(points.shape[:-1], math.inf, dtype=points.dtype,
                              device=points.device)
        if self.box_centre is not None:
            axes, centre, size = self._box_tensors(points.device, points.dtype)
            q = ((points - centre) @ axes.T).abs() - size / 2
            return q.clamp(min=0).norm(dim=-1) + q.max(dim=-1).values.clamp(max=0)
        if self._surface is None:
            self._surface = ObjectSurface(self.vertices, self.faces)
            if self.grounded:  # lower points read where the bottom is far: 25 cm up at most
                self._floor = self.bottom + min(0.25, 0.5 * (self.top - self.bottom))
        if self._floor is not None:
            points = torch.cat([points[..., :2], points[..., 2:].clamp(min=self._floor)], -1)
        surface = self._surface.to(points.device)
        return surface.signed_distance(points.to(surface.dtype)).to(points.dtype)

    def _box_tensors(self, device: torch.device, dtype: torch.dtype
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The box's axes (3, 3), centre (3,) and size (3,) on ``device``, made once per
        device and dtype (the refinements read the distance in every iteration); a box on the
        ground with its bottom face taken 10 m down, so a side or the top is nearest."""
        key = (torch.device(device), dtype)
        if key not in self._box:
            c, s = math.cos(self.box_yaw), math.sin(self.box_yaw)
            centre = np.asarray(self.box_centre, np.float64).copy()
            size = np.asarray(self.box_size, np.float64).copy()
            if self.grounded:
                centre[2] -= _GROUND_DEPTH_M / 2
                size[2] += _GROUND_DEPTH_M
            self._box[key] = (
                torch.tensor([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], dtype=dtype,
                             device=device),
                torch.as_tensor(centre, dtype=dtype, device=device),
                torch.as_tensor(size, dtype=dtype, device=device))
        return self._box[key]


def mesh_support(vertices, faces, source: str = "") -> Support:
    """A support from world-frame triangles (e.g. a motion file's ``support_vertices`` and
    ``support_faces``); no triangles give no support."""
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    f = np.asarray(faces, np.int32).reshape(-1, 3)
    return Support(kind="mesh" if len(f) else "none", vertices=v, faces=f, source=source)


def _box_vertices(centre: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    corners = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                        [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], np.float64) * size / 2
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (corners @ rot.T + centre).astype(np.float32)


def box_support(centre, size, yaw: float = 0.0, kind: str = "box", source: str = "") -> Support:
    """A box support: ``centre`` (3,), ``size`` (3,) along (its x, its y, z), turned by ``yaw``
    about +z, meters."""
    centre = np.asarray(centre, np.float64).reshape(3)
    size = np.asarray(size, np.float64).reshape(3)
    return Support(kind=kind, vertices=_box_vertices(centre, size, yaw), faces=_BOX_FACES.copy(),
                   box_centre=centre, box_size=size, box_yaw=float(yaw), source=source)


def _no_support() -> Support:
    return Support(kind="none", vertices=np.zeros((0, 3), np.float32),
                   faces=np.zeros((0, 3), np.int32), source="none")


def _placed_box(placed: PlacedObject, approach: np.ndarray, width: float, depth: float,
                height: float, kind: str, source: str) -> Support:
    """A box under ``placed`` with its near edge square to ``approach`` (unit (2,))."""
    a = np.array([approach[0], approach[1], 0.0])
    side = np.array([-a[1], a[0], 0.0])
    bottom = np.asarray(placed.pose[:3, 3], np.float64)
    rel = placed.vertices.astype(np.float64) - bottom
    near, far = -float((rel @ a).min()), float((rel @ a).max())
    half_side = float(np.abs(rel @ side).max())
    inset = max(EDGE_INSET_M, near + MARGIN_M)
    depth = max(depth, inset + far + MARGIN_M)
    width = max(width, 2 * (half_side + MARGIN_M))
    centre = bottom + a * (depth / 2 - inset)
    centre[2] = height / 2
    return box_support(centre, (depth, width, height), math.atan2(a[1], a[0]), kind, source)


def _approach(placed: PlacedObject, start_xy) -> np.ndarray:
    d = np.asarray(placed.centre[:2], np.float64) - np.asarray(start_xy, np.float64).reshape(2)
    norm = float(np.linalg.norm(d))
    return d / norm if norm > 1e-6 else np.array([1.0, 0.0])


def make_support(spec: str | Support | None, placed: PlacedObject, start_xy) -> Support:
    """The support for ``spec`` (module docstring) under ``placed``, approached from
    ``start_xy`` (2,) meters; a :class:`Support` is returned as given, None means ``"table"``.

    Raises:
        ValueError: an unknown form, bad box sizes or a bad mesh (one line naming the forms).
        FileNotFoundError: a mesh path that does not exist.
    """
    if isinstance(spec, Support):
        return spec
    if spec is None:
        spec = "table"
    if not isinstance(spec, str | os.PathLike):
        raise ValueError(f"support must be {SUPPORT_FORMS}, got {type(spec).__name__}.")
    text = os.fspath(spec).strip()
    approach = _approach(placed, start_xy)
    top = float(placed.pose[2, 3])
    if text.lower() == "none":
        return _no_support()
    if text.lower() == "table":
        if top < MIN_TOP_M:
            return _no_support()
        width, depth = TABLE_SIZE_M if top >= LOW_TOP_M else LOW_TABLE_SIZE_M
        return _placed_box(placed, approach, width, depth, top, "table", "table")
    if text.lower().startswith("box:"):
        try:
            sizes = [float(v) for v in text[4:].split(",")]
        except ValueError:
            sizes = []
        if len(sizes) != 3 or not all(math.isfinite(v) and 0 < v <= 10 for v in sizes):
            raise ValueError(f"support {text!r}: 'box:W,D,H' needs three sizes in meters "
                             f"(0-10 m], e.g. box:1.2,0.8,0.75; accepted: {SUPPORT_FORMS}.")
        width, depth, height = sizes
        box = _placed_box(placed, approach, width, depth, height, "box", text)
        if abs(height - top) > 0.01:
            raise ValueError(f"support {text!r} is {height:.3f} m high but the object's bottom "
                             f"is at {top:.3f} m; pass the object position's z = {height:.3f} "
                             "or a box as high as the object's bottom.")
        return box
    if not os.path.isfile(text):
        if os.path.splitext(text)[1] == "":
            raise ValueError(f"unknown support {text!r}; pass {SUPPORT_FORMS}.")
        raise FileNotFoundError(f"support mesh {text!r} does not exist; pass {SUPPORT_FORMS}.")
    mesh = load_object(text)
    yaw = float(math.atan2(placed.pose[1, 0], placed.pose[0, 0]))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = np.array([placed.pose[0, 3], placed.pose[1, 3], 0.0])
    world = mesh.vertices.astype(np.float64) @ rot.T + shift
    return Support(kind="mesh", vertices=world.astype(np.float32),
                   faces=mesh.faces.astype(np.int32), source=text)


def support_depth(support: Support, vertices: np.ndarray | torch.Tensor) -> np.ndarray:
    """(T,) deepest point of each frame's vertices (T, V, 3) inside the support, meters
    (0 when none is inside, or for no support). Only points inside the support's bounding box
    are queried."""
    v = torch.as_tensor(np.asarray(vertices) if not torch.is_tensor(vertices) else vertices,
                        dtype=torch.float32)
    out = np.zeros(len(v))
    if support.empty:
        return out
    lo = torch.as_tensor(support.vertices.min(0))
    hi = torch.as_tensor(support.vertices.max(0))
    inside_box = ((v >= lo) & (v <= hi)).all(-1)                      # (T, V)
    frame, _ = torch.nonzero(inside_box, as_tuple=True)
    if len(frame) == 0:
        return out
    with torch.no_grad():
        sd = support.signed_distance(v[inside_box][None])[0]
    depth = torch.relu(-sd).double().numpy()
    np.maximum.at(out, frame.numpy(), depth)
    return out

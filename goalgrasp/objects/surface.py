"""Surface queries on an object: nearest point, signed distance, inside test.

Conventions: meters, +z up; the query points and the object must be in the same frame (build
the surface from a :class:`~goalgrasp.objects.mesh.PlacedObject` for world-frame queries, or
from the canonical :class:`~goalgrasp.objects.mesh.ObjectMesh` and bring the points into the
object's frame). Signed distances are **negative inside** the object.

Method (differentiable w.r.t. the query points; the object is fixed):

1. the k nearest *search points* (dense area-weighted surface samples plus every face centroid,
   so that a face without samples is still found) name candidate triangles; those and the
   triangles across their edges are tested with the exact closest-point-on-triangle formulas;
2. the faces around the best triangle's three vertices are tested too (one step of a walk on
   the mesh, which repairs the rare case where the true nearest face was not a candidate);
3. the nearest point is recomputed with autograd on for the chosen triangle only, so the
   backward pass costs almost nothing. The sign comes from the angle-weighted pseudo-normal of
   the closest feature (face, edge or vertex; Baerentzen and Aanaes 2005), exact for a
   watertight mesh.

Measured (float32, 31 objects, 77,500 points from 2 cm outside to deep inside): the distance
equals a brute-force float64 reference up to float32 rounding except at 0.001 % of the points
(worst 0.1 mm); no sign disagrees with trimesh's ray test farther than 0.1 mm from the surface.
The search is a k-d tree on the CPU and a chunked distance matrix on other devices.

``exact_signed_distance`` / ``exact_contains`` use trimesh (closest point via an r-tree, inside
via ray tests) and are for evaluation, not optimisation; they are about 10x slower and, as
measured on the same points, trimesh's closest point misses the nearest face at about 1 % of the
points by up to 0.04 mm. On a mesh that is not watertight the distances are still right, but
"inside" is ill-defined: trimesh's ray parity and the pseudo-normal sign may both be wrong near
the holes. On a mesh made of several overlapping closed parts (some scans put a handle in its
own shell) the pseudo-normal sign follows the nearest surface, while ray parity counts the
overlap as outside.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy.spatial import cKDTree

from goalgrasp._checks import check_finite
from goalgrasp.objects.mesh import ObjectMesh, PlacedObject, is_watertight, surface_samples

if TYPE_CHECKING:  # imported where used (the exact queries): it costs 0.5 s at start-up
    import trimesh

__all__ = ["ObjectSurface", "SurfaceQuery"]

_CHUNK = 1 << 24  # elements per distance-matrix chunk on non-CPU devices


@dataclass
class SurfaceQuery:
    """Nearest-surface result for query points of shape (..., P, 3).

    Attributes:
        points: (..., P, 3) nearest surface points, meters.
        normals: (..., P, 3) unit outward normals there.
        distances: (..., P) unsigned distances, meters.
        signed_distances: (..., P) signed distances, meters, negative inside.
        face_index: (..., P) int64 index of the triangle the nearest point lies on.
    """

    points: torch.Tensor
    normals: torch.Tensor
    distances: torch.Tensor
    signed_distances: torch.Tensor
    face_index: torch.Tensor


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0.0, n, 1.0)


def _pseudo_normals(
    v: np.ndarray, f: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unit face normals (F,3), per-face edge normals (F,3,3) for edges ab, bc, ca,
    angle-weighted vertex normals (V,3), and the face across each edge (F,3) (itself on a
    boundary edge)."""
    tri = v[f]
    face_n = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    edges = np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, inverse = np.unique(edges, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    edge_sum = np.zeros((inverse.max() + 1, 3))
    np.add.at(edge_sum, inverse, np.repeat(face_n, 3, axis=0))
    edge_n = _unit(edge_sum)[inverse].reshape(-1, 3, 3)
    across = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(inverse, kind="stable")
    pair = inverse[order][1:] == inverse[order][:-1]
    first, second = order[:-1][pair], order[1:][pair]
    across[first], across[second] = second // 3, first // 3
    angles = np.zeros((len(f), 3))
    for i in range(3):
        e1 = _unit(tri[:, (i + 1) % 3] - tri[:, i])
        e2 = _unit(tri[:, (i + 2) % 3] - tri[:, i])
        angles[:, i] = np.arccos(np.clip((e1 * e2).sum(-1), -1.0, 1.0))
    vert_sum = np.zeros_like(v)
    np.add.at(vert_sum, f.reshape(-1), (angles[..., None] * face_n[:, None, :]).reshape(-1, 3))
    return face_n, edge_n, _unit(vert_sum), across.reshape(-1, 3)


def _face_gram(ab: np.ndarray, ac: np.ndarray) -> np.ndarray:
    """(F, 7) per-triangle constants: ab.ab, ac.ac, ab.ac and the inverses of ab.ab, ac.ac,
    bc.bc and |ab x ac|^2 (0 for a degenerate triangle)."""
    ab2, ac2, abac = (ab * ab).sum(1), (ac * ac).sum(1), (ab * ac).sum(1)
    bc2 = ab2 + ac2 - 2.0 * abac
    n2 = np.linalg.norm(np.cross(ab, ac), axis=1) ** 2
    scale = np.maximum(ab2, ac2)

    def inv(x: np.ndarray, tiny: np.ndarray) -> np.ndarray:
        return np.where(x > tiny, 1.0 / np.where(x > tiny, x, 1.0), 0.0)

    eps = 1e-12
    return np.stack(
        [ab2, ac2, abac, inv(ab2, 0.0), inv(ac2, 0.0), inv(bc2, 0.0), inv(n2, eps * scale**2)], 1
    )


def _closest_weights(
    ap: torch.Tensor, ab: torch.Tensor, ac: torch.Tensor, gram: torch.Tensor, code: bool = True
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Closest point on triangles (a, b, c) as ``a + v * ab + w * ac``.

    Args:
        ap: (..., 3) p - a; ab, ac: (..., 3) triangle edges b - a and c - a;
        gram: (..., 7) the triangles' :func:`_face_gram` constants.
        code: also return the closest feature.

    Returns:
        v, w (...,) weights and the closest feature (...,) int64 (or None): 0 face interior,
        1/2/3 vertex a/b/c, 4/5/6 edge ab/bc/ca. Region-wise closed forms (Ericson, Real-Time
        Collision Detection 5.1.5), differentiable in ``ap``.
    """
    ab2, ac2, abac, inv_ab2, inv_ac2, inv_bc2, inv_n2 = gram.unbind(-1)
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    d3, d4 = d1 - ab2, d2 - abac  # ab.(p-b), ac.(p-b)
    d5, d6 = d1 - abac, d2 - ac2  # ab.(p-c), ac.(p-c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    v, w = vb * inv_n2, vc * inv_n2
    zero, one = torch.zeros_like(v), torch.ones_like(v)
    e_b, e_c = d4 - d3, d5 - d6
    t_bc = e_b * inv_bc2
    # (mask, v, w, feature) from the lowest to the highest priority.
    cases = [
        ((va <= 0) & (e_b >= 0) & (e_c >= 0), one - t_bc, t_bc, 5),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, d2 * inv_ac2, 6),
        ((d6 >= 0) & (d5 <= d6), zero, one, 3),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), d1 * inv_ab2, zero, 4),
        ((d3 >= 0) & (d4 <= d3), one, zero, 2),
        ((d1 <= 0) & (d2 <= 0), zero, zero, 1),
    ]
    feature = torch.zeros(v.shape, dtype=torch.int64, device=v.device) if code else None
    for mask, cv, cw, value in cases:
        v, w = torch.where(mask, cv, v), torch.where(mask, cw, w)
        if feature is not None:
            feature.masked_fill_(mask, value)
    return v, w, feature


def _knn_dense(queries: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """(N, k) indices of the k nearest ``points`` (M, 3) to ``queries`` (N, 3), by chunked
    distance matrices (any device). Coordinates are centred first to keep float32 exact."""
    centre = points.mean(0)
    s = points - centre
    s2 = (s * s).sum(-1)
    rows = max(1, _CHUNK // len(s))
    return torch.cat(
        [
            torch.addmm(s2, c - centre, s.T, alpha=-2.0).topk(k, 1, largest=False).indices
            for c in queries.split(rows)
        ]
    )


def _padded_stars(ptr: np.ndarray, faces_of: np.ndarray) -> np.ndarray:
    """(V, M) int64 the faces around each vertex (CSR ``ptr`` (V + 1,), ``faces_of``),
    padded to the largest star M with the vertex's first face (face 0 for a lone vertex)."""
    count = np.diff(ptr)
    width = max(1, int(count.max()) if len(count) else 1)
    cols = np.minimum(np.arange(width)[None], np.maximum(count, 1)[:, None] - 1)
    index = np.minimum(ptr[:-1, None] + cols, max(len(faces_of) - 1, 0))
    star = faces_of[index] if len(faces_of) else np.zeros_like(index)
    return np.where(count[:, None] > 0, star, 0).astype(np.int64)


def _norm(x: torch.Tensor) -> torch.Tensor:
    """Euclidean norm over the last axis with a finite gradient at zero."""
    return (x * x).sum(-1).clamp_min(1e-24).sqrt()


class ObjectSurface(torch.nn.Module):
    """Differentiable surface queries on a fixed triangle mesh (buffers move with ``.to()``).

    Args:
        vertices: (V, 3) vertex positions, meters.
        faces: (F, 3) int vertex indices (outward winding for a watertight mesh).
        n_samples: dense area-weighted surface samples (also used by callers, e.g. for the BPS).
        seed: sampling seed (deterministic).
        k: nearest search points (samples and face centroids) per query; their faces and the
            faces across their edges (4k triangles) are the candidates.

    Buffers: ``vertices`` (V,3), ``faces`` (F,3) int64, ``face_origins`` (F,3), ``face_edges``
    (F,2,3), ``face_gram`` (F,7), ``face_normals`` (F,3), ``edge_normals``
    (F,3,3), ``vertex_normals`` (V,3), ``samples`` (S,3), ``sample_normals`` (S,3),
    ``sample_faces`` (S,) int64, ``face_neighbours`` (F,3) int64, ``search_points`` (S+F,3),
    ``search_faces`` (S+F,) int64, ``vertex_face_ptr`` (V+1,) and ``vertex_faces`` (3F,) int64
    (the faces around each vertex, CSR).
    """

    def __init__(
        self,
        vertices: np.ndarray | torch.Tensor,
        faces: np.ndarray | torch.Tensor,
        n_samples: int = 8192,
        seed: int = 0,
        k: int = 16,
    ) -> None:
        super().__init__()
        v = np.asarray(vertices.detach().cpu() if torch.is_tensor(vertices) else vertices, float)
        f = np.asarray(faces.detach().cpu() if torch.is_tensor(faces) else faces, np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ValueError(
                f"vertices and faces must have shapes (V, 3) and (F, 3), F > 0; got {v.shape}, "
                f"{f.shape}."
            )
        if not np.isfinite(v).all() or f.min() < 0 or f.max() >= len(v):
            raise ValueError("vertices must be finite and faces must index them.")
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"k must be a positive int, got {k!r}.")
        face_n, edge_n, vert_n, across = _pseudo_normals(v, f)
        pts, nrm, fid = surface_samples(v, f, n_samples, seed)
        self.k = int(k)
        self.watertight = is_watertight(f)
        as32 = lambda x: torch.as_tensor(np.asarray(x, np.float32))  # noqa: E731
        self.register_buffer("vertices", as32(v))
        self.register_buffer("faces", torch.as_tensor(f))
        tri = v[f]
        ab, ac = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        gram = _face_gram(ab, ac)
        self.register_buffer("face_origins", as32(tri[:, 0]))
        self.register_buffer("face_edges", as32(np.stack([ab, ac], axis=1)))
        self.register_buffer("face_gram", as32(gram))
        self.register_buffer("face_normals", as32(face_n))
        self.register_buffer("edge_normals", as32(edge_n))
        self.register_buffer("vertex_normals", as32(vert_n))
        self.register_buffer("samples", as32(pts))
        self.register_buffer("sample_normals", as32(nrm))
        self.register_buffer("sample_faces", torch.as_tensor(fid))
        self.register_buffer("face_neighbours", torch.as_tensor(across))
        order = np.argsort(f.reshape(-1), kind="stable")
        ptr = np.concatenate([[0], np.cumsum(np.bincount(f.reshape(-1), minlength=len(v)))])
        self.register_buffer("vertex_face_ptr", torch.as_tensor(ptr, dtype=torch.int64))
        self.register_buffer("vertex_faces", torch.as_tensor(order // 3, dtype=torch.int64))
        self.register_buffer("vertex_star", torch.as_tensor(_padded_stars(ptr, order // 3)),
                             persistent=False)
        self.register_buffer("search_points", as32(np.concatenate([pts, v[f].mean(1)])))
        self.register_buffer(
            "search_faces", torch.as_tensor(np.concatenate([fid, np.arange(len(f))]))
        )
        self._tree: tuple[tuple, cKDTree] | None = None
        self._mesh: tuple[tuple, trimesh.Trimesh] | None = None

    #: The nearest-face search: True the fixed-size one (:meth:`_best_faces_dense`, no host
    #: reads), False the de-duplicating one; None (default): fixed-size off the CPU.
    dense_search: bool | None = None

    @classmethod
    def from_object(
        cls, obj: ObjectMesh | PlacedObject, n_samples: int = 8192, seed: int = 0, k: int = 16
    ) -> ObjectSurface:
        """Surface of a canonical :class:`ObjectMesh` or a world-frame :class:`PlacedObject`."""
        if not isinstance(obj, ObjectMesh | PlacedObject):
            raise TypeError(f"obj must be an ObjectMesh or PlacedObject, got {type(obj).__name__}.")
        return cls(obj.vertices, obj.faces, n_samples=n_samples, seed=seed, k=k)

    @property
    def device(self) -> torch.device:
        return self.vertices.device

    @property
    def dtype(self) -> torch.dtype:
        return self.vertices.dtype

    # ----------------------------------------------------------------- helpers
    def _flat(self, points: torch.Tensor) -> torch.Tensor:
        if not isinstance(points, torch.Tensor):
            raise TypeError(f"points must be a torch.Tensor, got {type(points).__name__}.")
        if points.ndim < 2 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., P, 3), got {tuple(points.shape)}.")
        if points.device != self.device:
            raise ValueError(
                f"points are on {points.device} but the surface is on {self.device}; "
                "call surface.to(points.device)."
            )
        if points.device.type == "cpu":  # on a GPU the check would wait for every query
            check_finite("points", points.detach())
        return points.reshape(-1, 3).to(self.dtype)

    def _knn(self, flat: torch.Tensor) -> torch.Tensor:
        """(N, k) int64 indices of the k nearest search points (no gradient)."""
        q = flat.detach()
        points = self.search_points
        k = min(self.k, len(points))
        if self.device.type == "cpu":
            key = (points.data_ptr(), points._version)
            if self._tree is None or self._tree[0] != key:
                self._tree = (key, cKDTree(points.double().numpy()))
            _, idx = self._tree[1].query(q.double().numpy(), k=k, workers=torch.get_num_threads())
            return torch.from_numpy(np.asarray(idx, np.int64).reshape(len(q), k))
        return _knn_dense(q, points, k)

    def _pair_dist2(self, points: torch.Tensor, rows: torch.Tensor, faces: torch.Tensor):
        """(M,) squared distance from points[rows] to triangles ``faces`` (M,)."""
        ap = points[rows] - self.face_origins[faces]
        ab, ac = self.face_edges[faces].unbind(-2)
        v, w, _ = _closest_weights(ap, ab, ac, self.face_gram[faces], code=False)
        r = ap - v[:, None] * ab - w[:, None] * ac
        return (r * r).sum(-1)

    def _nearest_of(self, points: torch.Tensor, rows: torch.Tensor, faces: torch.Tensor):
        """(n,) the nearest of the candidate triangles ``faces`` listed for point ``rows``."""
        d2 = self._pair_dist2(points, rows, faces)
        n = len(points)
        best = torch.full((n,), torch.inf, dtype=d2.dtype, device=d2.device)
        best = best.scatter_reduce(0, rows, d2, "amin")
        hit = d2 <= best[rows]  # ties are the same distance: any of them will do
        return torch.zeros(n, dtype=torch.int64, device=d2.device).scatter(0, rows[hit], faces[hit])

    def _argmin_faces(self, points: torch.Tensor, cand: torch.Tensor) -> torch.Tensor:
        """(n,) the nearest of each point's candidate triangles ``cand`` (n, C), repeats
        allowed: fixed sizes, so nothing waits for the device."""
        n, c = cand.shape
        rows = torch.arange(n, device=cand.device)[:, None].expand(n, c).reshape(-1)
        d2 = self._pair_dist2(points, rows, cand.reshape(-1)).reshape(n, c)
        return cand.gather(1, d2.argmin(1, keepdim=True))[:, 0]

    def _best_faces_dense(self, flat: torch.Tensor) -> torch.Tensor:
        """:meth:`_best_faces` with fixed-size candidate sets (no de-duplication, each
        vertex's faces padded to the largest star): the search on a GPU."""
        out = []
        with torch.no_grad():
            for chunk in flat.detach().split(4096):
                cand = self.search_faces[self._knn(chunk)]  # (n, k)
                cand = torch.cat([cand, self.face_neighbours[cand].flatten(1)], 1)  # (n, 4k)
                best = self._argmin_faces(chunk, cand)
                star = self.vertex_star[self.faces[best]].flatten(1)  # (n, 3 M)
                out.append(self._argmin_faces(chunk, star))
        return torch.cat(out)

    def _best_faces(self, flat: torch.Tensor) -> torch.Tensor:
        """(N,) int64 nearest triangle (no gradient): the candidates named by the k nearest
        search points and their edge neighbours, then the faces around the best one's vertices
        (a step of a walk on the mesh that fixes the rare candidate misses)."""
        dense = self.dense_search if self.dense_search is not None else (
            flat.device.type != "cpu")
        if dense:
            return self._best_faces_dense(flat)
        out = []
        ptr, star = self.vertex_face_ptr, self.vertex_faces
        with torch.no_grad():
            for chunk in flat.detach().split(4096):
                n = len(chunk)
                cand = self.search_faces[self._knn(chunk)]  # (n, k)
                cand = torch.cat([cand, self.face_neighbours[cand].flatten(1)], 1)  # (n, 4k)
                cand = cand.sort(1).values
                fresh = torch.ones_like(cand, dtype=torch.bool)
                fresh[:, 1:] = cand[:, 1:] != cand[:, :-1]
                rows, cols = fresh.nonzero(as_tuple=True)  # each distinct candidate once
                best = self._nearest_of(chunk, rows, cand[rows, cols])
                corners = self.faces[best].flatten()  # (3n,)
                count = ptr[corners + 1] - ptr[corners]
                first = ptr[corners].repeat_interleave(count)
                start = (count.cumsum(0) - count).repeat_interleave(count)
                within = torch.arange(len(first), device=chunk.device) - start
                rows = torch.arange(n, device=chunk.device).repeat_interleave(3)
                best = self._nearest_of(chunk, rows.repeat_interleave(count), star[first + within])
                out.append(best)
        return torch.cat(out)

    def _walked_faces(self, flat: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
        """(N,) the nearest of each point's given face and the faces up to two edges away
        from it (13 candidates, repeats allowed; no gradient). Where the nearest point is a
        corner, every face around it is as near, so edge steps suffice."""
        with torch.no_grad():
            ring = self.face_neighbours[faces]  # (N, 3)
            cand = torch.cat([faces[:, None], ring, self.face_neighbours[ring].flatten(1)], 1)
            return self._argmin_faces(flat.detach(), cand)

    def _query(self, points: torch.Tensor, faces: torch.Tensor | None = None) -> SurfaceQuery:
        flat = self._flat(points)
        lead = points.shape[:-1]
        face = self._best_faces(flat) if faces is None else faces.reshape(-1).to(flat.device)
        a = self.face_origins[face]
        ab, ac = self.face_edges[face].unbind(-2)
        v, w, code = _closest_weights(flat - a, ab, ac, self.face_gram[face])
        near = a + v[:, None] * ab + w[:, None] * ac
        corner = self.vertex_normals[self.faces[face]]  # (N, 3, 3)
        choices = torch.cat([self.face_normals[face][:, None], corner, self.edge_normals[face]], 1)
        n = choices.gather(1, code[:, None, None].expand(-1, 1, 3))[:, 0]
        h = ((flat - near) * n).sum(-1)
        dist = _norm(flat - near)
        signed = torch.where(h < 0, -dist, dist)
        return SurfaceQuery(
            points=near.reshape(*lead, 3),
            normals=n.reshape(*lead, 3),
            distances=dist.reshape(lead),
            signed_distances=signed.reshape(lead),
            face_index=face.reshape(lead),
        )

    # ------------------------------------------------------------- public API
    def nearest(self, points: torch.Tensor) -> SurfaceQuery:
        """Nearest surface points of query points (..., P, 3), meters; see :class:`SurfaceQuery`.

        Differentiable w.r.t. ``points``; computed in the buffers' dtype on their device.
        """
        return self._query(points)

    def signed_distance(self, points: torch.Tensor, faces: torch.Tensor | None = None
                        ) -> torch.Tensor:
        """(..., P) signed distance of points (..., P, 3) to the surface, meters, negative
        inside; differentiable w.r.t. ``points`` (the gradient is the outward normal direction).
        With ``faces`` (..., P) (from :meth:`nearest_faces`), the distance to those triangles
        instead of a search: exact where they are still the nearest, larger otherwise."""
        return self._query(points, faces).signed_distances

    def nearest_faces(self, points: torch.Tensor, near: torch.Tensor | None = None
                      ) -> torch.Tensor:
        """(..., P) int64 the nearest triangle of each point (..., P, 3), no gradient. With
        ``near`` (..., P), each point's triangle of a moment ago: the nearest of the triangles
        within two edges of it instead of a search (a step of a walk on the mesh, several times
        cheaper; exact while a point moves less than about a triangle between calls, except
        where its nearest point jumps, as across a thin wall: search again now and then)."""
        flat = self._flat(points)
        if near is None:
            return self._best_faces(flat).reshape(points.shape[:-1])
        return self._walked_faces(flat, near.reshape(-1).to(flat.device)).reshape(
            points.shape[:-1])

    def contains(self, points: torch.Tensor) -> torch.Tensor:
        """(..., P) bool: points (..., P, 3) strictly inside the object (signed distance < 0)."""
        with torch.no_grad():
            return self._query(points).signed_distances < 0

    def _trimesh(self) -> trimesh.Trimesh:
        import trimesh

        key = (self.vertices.data_ptr(), self.vertices._version, self.faces._version)
        if self._mesh is None or self._mesh[0] != key:
            mesh = trimesh.Trimesh(
                self.vertices.detach().cpu().double().numpy(),
                self.faces.detach().cpu().numpy(),
                process=False,
            )
            self._mesh = (key, mesh)
        return self._mesh[1]

    def _exact_input(self, points: torch.Tensor | np.ndarray) -> tuple[np.ndarray, tuple]:
        p = (
            points.detach().cpu().double().numpy()
            if torch.is_tensor(points)
            else np.asarray(points, np.float64)
        )
        if p.ndim < 2 or p.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., P, 3), got {p.shape}.")
        if not np.isfinite(p).all():
            raise ValueError("points hold NaN or infinite values; pass finite numbers.")
        return p.reshape(-1, 3), p.shape[:-1]

    def exact_signed_distance(self, points: torch.Tensor | np.ndarray) -> torch.Tensor:
        """(..., P) exact signed distance via trimesh (negative inside), not differentiable.

        The magnitude is the exact distance to the mesh; the sign comes from ray tests, exact
        for a watertight mesh. Returned on the surface's device in its dtype.
        """
        flat, lead = self._exact_input(points)
        from trimesh.proximity import signed_distance

        sd = -signed_distance(self._trimesh(), flat)
        return torch.as_tensor(sd, dtype=self.dtype, device=self.device).reshape(lead)

    def exact_contains(self, points: torch.Tensor | np.ndarray) -> torch.Tensor:
        """(..., P) bool inside test via trimesh ray casting (exact for watertight meshes; on an
        open mesh the ray parity is unreliable)."""
        flat, lead = self._exact_input(points)
        inside = self._trimesh().contains(flat)
        return torch.as_tensor(inside, device=self.device).reshape(lead)

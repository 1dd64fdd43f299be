"""SMPL-X body backend: the paper's body model, read from a user's own model file.

Maths (SMPL, Loper et al. 2015; SMPL-X, Pavlakos et al. 2019), written here from the papers:

    v_shaped = T + S beta                          shape blend shapes
    J        = R_J v_shaped                        joint regressor (linear, so precomputed)
    v_posed  = v_shaped + P vec(R_j - I, j>=1)     pose correctives
    v        = sum_j w_j G_j (v_posed - J_j) + p_j linear blend skinning

Frames. SMPL-X is y-up and faces +z; goalgrasp's canonical rest frame is z-up and faces -y
(+x the body's left in both). At load the template, blend shapes and correctives are rotated by
``C = Rx(+90 deg)`` (y -> z, z -> -y), so joints follow through the linear regressor. A local
rotation ``R'`` in goalgrasp's frame is ``C R C^T`` in SMPL-X's; the correctives must see the
SMPL-X-frame rotations ``C^T R' C``, and because ``C`` is a signed permutation that change of
basis is folded, exactly, into the stored correctives (see :func:`_canonical_posedirs`).

Parameters of GRAB / AMASS files (standard SMPL-X parameters in the file's world frame) convert
with :func:`smplx_params_to_pose` and back with :func:`pose_to_smplx_params`. Expression blend
shapes are not modelled (the expression is taken as zero).
"""

from __future__ import annotations

import os

import numpy as np
import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.base import BodyModel, RestState
from goalgrasp.body.regions import VertexRegions, load_or_compute_regions
from goalgrasp.body.smplx_file import (
    SMPLX_JOINT_NAMES,
    SMPLX_ROLES,
    find_smplx_model,
    load_smplx_file,
)
from goalgrasp.rotation_maps import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = [
    "SMPLXBody",
    "SMPLX_TO_CANONICAL",
    "smplx_params_to_pose",
    "pose_to_smplx_params",
]

#: ``C``: rotation from SMPL-X's frame (y-up, facing +z) to goalgrasp's (z-up, facing -y).
SMPLX_TO_CANONICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


# C is a signed permutation: row b of C picks entry _PERM[b] of a vector with sign _SIGN[b].
_PERM = np.argmax(np.abs(SMPLX_TO_CANONICAL), axis=1)
_SIGN = SMPLX_TO_CANONICAL[np.arange(3), _PERM]


def _turn(x: np.ndarray, axis: int) -> np.ndarray:
    """Apply ``C`` to the size-3 ``axis`` of ``x`` (a vector index: ``x'_b = C_ba x_a``)."""
    shape = [1] * x.ndim
    shape[axis] = 3
    return np.take(x, _PERM, axis=axis) * _SIGN.reshape(shape)


def _canonical_posedirs(posedirs: np.ndarray) -> np.ndarray:
    """(V, 3, 486) SMPL-X-frame correctives -> (486, V, 3) ones driven by canonical rotations.

    With ``M' = R' - I`` and ``M = C^T M' C``: ``P vec(M) = P' vec(M')`` where each 3x3 block
    of ``P'`` is ``C P_block C^T``; the offsets themselves turn by ``C``. ``C`` is a signed
    permutation, so this re-indexing is exact.
    """
    v = posedirs.shape[0]
    blocks = posedirs.reshape(v, 3, -1, 3, 3)  # (V, axis, joint, row, col)
    for axis in (1, 3, 4):
        blocks = _turn(blocks, axis)
    return np.ascontiguousarray(blocks.transpose(2, 3, 4, 0, 1).reshape(-1, v, 3))


def _sparse_weights(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense (V, J) weights -> (V, K) weights and joint ids, K = max non-zeros per vertex."""
    k = max(1, int((weights != 0).sum(axis=1).max()))
    order = np.argsort(-weights, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(weights, order, axis=1), order


class SMPLXBody(BodyModel):
    """SMPL-X (55 joints; 10,475 vertices in the official files) from a user's ``.npz`` file.

    Canonical frame as every backend (z-up, facing -y, +x the body's left, meters);
    ``rotations`` (B, 55, 3, 3) are local, ``rotations[:, 0]`` the world orientation, and
    ``translation`` (B, 3) the world position of the pelvis joint (not SMPL-X's ``transl``:
    see :func:`smplx_params_to_pose`). ``shape`` (B, num_betas) are the betas.

    Args:
        model_path: model file or folder (see :func:`find_smplx_model`); None looks in
            ``$GOALGRASP_SMPLX_DIR`` and ``~/.cache/goalgrasp/smplx``.
        num_betas: shape components used (at most 300; 10 for v1.0 files).
        v_template: optional (V, 3) template in SMPL-X's own frame (y-up, meters) replacing the
            file's, e.g. a GRAB subject's personal mesh used with the gendered model.
        dtype: float dtype of the buffers.
        gender: file name looked up when ``model_path`` is a folder or None.
        regions: optional precomputed :class:`VertexRegions` (e.g. from a checkpoint);
            otherwise computed on first use of :attr:`regions` from the file's own template
            (not ``v_template``), so every subject of one model file shares vertex ids.
    """

    name = "smplx"
    #: The joint roles (:data:`~goalgrasp.body.smplx_file.SMPLX_ROLES`).
    roles = SMPLX_ROLES

    def __init__(
        self,
        model_path: str | os.PathLike | None = None,
        num_betas: int = 10,
        v_template: torch.Tensor | np.ndarray | None = None,
        dtype: torch.dtype = torch.float32,
        *,
        gender: str = "neutral",
        regions: VertexRegions | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
            raise TypeError(f"dtype must be a floating torch.dtype, got {dtype!r}.")
        if isinstance(num_betas, bool) or not isinstance(num_betas, int):
            raise TypeError(f"num_betas must be an int, got {type(num_betas).__name__}.")
        self.model_path = find_smplx_model(model_path, gender)
        arrays = load_smplx_file(self.model_path)
        if not 0 <= num_betas <= arrays.num_shape:
            raise ValueError(f"num_betas must be in [0, {arrays.num_shape}] for "
                             f"{self.model_path.name}, got {num_betas}; pass at most "
                             f"{arrays.num_shape} betas.")
        num_v = arrays.v_template.shape[0]
        template = arrays.v_template
        if v_template is not None:
            template = np.asarray(
                v_template.detach().cpu() if isinstance(v_template, torch.Tensor) else v_template,
                dtype=np.float64,
            )
            if template.shape != (num_v, 3):
                raise ValueError(f"v_template must have shape ({num_v}, 3), got "
                                 f"{template.shape}.")
            if not np.isfinite(template).all():
                raise ValueError("v_template holds NaN or infinite values.")
        c = SMPLX_TO_CANONICAL
        shapedirs = arrays.shapedirs[:, :, :num_betas]  # (V, 3, S), SMPL-X frame
        self.joint_names = list(SMPLX_JOINT_NAMES)
        self.parents = list(arrays.parents)
        self._num_betas = num_betas

        def buf(name: str, value: np.ndarray) -> None:
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(value), dtype=dtype))

        buf("v_template", template @ c.T)
        shapedirs = _turn(shapedirs, 1).transpose(2, 0, 1)  # (S, V, 3), canonical
        buf("shapedirs", shapedirs)
        buf("posedirs", _canonical_posedirs(arrays.posedirs))  # (486, V, 3)
        joints = arrays.j_regressor @ template  # (55, 3)
        buf("joint_template", joints @ c.T)
        buf("joint_shapedirs", np.matmul(arrays.j_regressor, shapedirs))  # (S, 55, 3)
        weights, indices = _sparse_weights(arrays.weights)
        buf("skin_weights", weights)
        self.register_buffer("skin_indices", torch.as_tensor(indices, dtype=torch.long))
        self.register_buffer("faces", torch.as_tensor(arrays.faces, dtype=torch.long))
        for side in ("left", "right"):
            buf(f"hands_components_{side}", arrays.hands_components[side])
            buf(f"hands_mean_{side}", arrays.hands_mean[side])
        buf("canonical_from_smplx", c)
        self._init_kinematics()
        if regions is not None:
            largest = max(max(ids, default=-1) for ids in regions.to_dict().values())
            if largest >= num_v:
                raise ValueError(f"regions index vertex {largest}, beyond this model's {num_v} "
                                 "vertices: they belong to another mesh.")
        self._regions = regions
        # Inputs of the regions: the file's own template in the canonical frame (shape 0) and
        # the float64 weights, whatever the dtype, device or v_template of this instance.
        self._regions_inputs = (arrays.v_template @ c.T, arrays.faces, weights, indices)

    def extra_repr(self) -> str:
        return (f"file={self.model_path.name}, vertices={self.num_vertices}, "
                f"num_betas={self.shape_dim}, dtype={self.dtype}")

    # --- BodyModel ---------------------------------------------------------------------------
    @property
    def shape_dim(self) -> int:
        """Number of betas."""
        return self._num_betas

    @property
    def regions(self) -> VertexRegions:
        """Named vertex sets (:mod:`goalgrasp.body.regions`), computed once and cached on disk."""
        if self._regions is None:
            self._regions = load_or_compute_regions(
                "smplx", *self._regions_inputs, self.joint_names, self.roles.region_parts()
            )
        return self._regions

    def default_shape(self, batch_size: int = 1) -> torch.Tensor:
        """(B, num_betas) zeros: SMPL-X's mean shape."""
        return torch.zeros(batch_size, self.shape_dim, dtype=self.dtype, device=self.device)

    def _check_shape_input(self, shape: torch.Tensor) -> None:
        check_shape("shape", shape, ("B", self.shape_dim))
        if shape.dtype != self.dtype:
            raise TypeError(f"shape has dtype {shape.dtype} but the body model is {self.dtype}; "
                            "cast one of them (body.to(dtype)).")

    def rest_joints(self, shape: torch.Tensor) -> torch.Tensor:
        """(B, 55, 3) canonical rest joints for betas ``shape`` (B, num_betas), meters.

        Uses the precomputed regressed template and blend shapes: no vertex is touched.
        """
        self._check_shape_input(shape)
        s = self.shape_dim
        flat = self.joint_shapedirs.reshape(s, self.num_joints * 3)  # s may be 0
        offsets = (shape @ flat).reshape(-1, self.num_joints, 3)
        return self.joint_template + offsets

    def rest(self, shape: torch.Tensor, vertex_ids: torch.Tensor | None = None) -> RestState:
        """Rest body (canonical frame, meters) for betas ``shape`` (B, num_betas).

        Args:
            shape: (B, num_betas) betas.
            vertex_ids: optional (V',) LongTensor: shape blend shapes are applied to these
                vertices only; the joints always come from the full regressor.
        Returns:
            :class:`RestState` with vertices (B, V or V', 3) and joints (B, 55, 3).
        """
        joints = self.rest_joints(shape)
        template, dirs = self.v_template, self.shapedirs
        if vertex_ids is not None:
            if (not isinstance(vertex_ids, torch.Tensor) or vertex_ids.ndim != 1
                    or vertex_ids.dtype != torch.long):
                raise TypeError("vertex_ids must be a 1-D LongTensor of vertex indices, got "
                                f"{getattr(vertex_ids, 'dtype', type(vertex_ids).__name__)} "
                                f"of shape {tuple(getattr(vertex_ids, 'shape', ()))}.")
            vertex_ids = vertex_ids.to(self.device)
            template, dirs = template[vertex_ids], dirs[:, vertex_ids]
        s = self.shape_dim
        flat = dirs.reshape(s, dirs.shape[1] * 3)  # s may be 0 (a personal template)
        vertices = template + (shape @ flat).reshape(shape.shape[0], -1, 3)
        return RestState(vertices=vertices, joints=joints, vertex_ids=vertex_ids)

    def pose_correctives(self, rotations: torch.Tensor, rest: RestState) -> torch.Tensor:
        """(B, V', 3) pose-dependent offsets for the rest's vertices (canonical frame, meters).

        Linear in ``R_j - I`` for joints 1..54 (the root's rotation does not deform the body);
        zero at the rest pose.
        """
        batch = rotations.shape[0]
        eye = torch.eye(3, dtype=rotations.dtype, device=rotations.device)
        feature = (rotations[:, 1:] - eye).reshape(batch, -1)  # (B, 486)
        dirs = self.posedirs if rest.vertex_ids is None else self.posedirs[:, rest.vertex_ids]
        return (feature @ dirs.reshape(feature.shape[1], -1)).reshape(batch, -1, 3)


# --- parameter conversion (GRAB / AMASS files) -------------------------------------------------
def _as_tensor(name: str, value, body: SMPLXBody) -> torch.Tensor:
    if isinstance(value, torch.Tensor):
        return value.to(device=body.device, dtype=body.dtype)
    try:
        return torch.as_tensor(np.asarray(value, dtype=np.float64), dtype=body.dtype,
                               device=body.device)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a tensor or array of numbers, got "
                        f"{type(value).__name__}.") from None


def _betas(body: SMPLXBody, betas, frames: int) -> torch.Tensor:
    betas = _as_tensor("betas", betas, body)
    if betas.ndim == 1:
        betas = betas[None]
    check_shape("betas", betas, (None, body.shape_dim))
    if betas.shape[0] not in (1, frames):
        raise ValueError(f"betas must have 1 or {frames} rows, got {betas.shape[0]}.")
    return betas


def _pelvis_smplx_frame(body: SMPLXBody, betas: torch.Tensor) -> torch.Tensor:
    """(B, 3) rest pelvis of the unrotated body in SMPL-X's frame: C^T j0 (as rows: j0 C)."""
    return body.rest_joints(betas)[:, 0] @ body.canonical_from_smplx


def _hand_pose(body: SMPLXBody, side: str, value, frames: int, hand_pca: bool | int,
               flat_hand_mean: bool) -> torch.Tensor:
    name = f"{side}_hand_pose"
    if value is None:
        pose = torch.zeros(frames, 45, dtype=body.dtype, device=body.device)
    else:
        pose = _as_tensor(name, value, body)
        if hand_pca is False:
            check_shape(name, pose, (frames, 45))
        else:
            n = pose.shape[-1] if hand_pca is True else int(hand_pca)
            if not 1 <= n <= 45:
                raise ValueError(f"hand_pca must be False, True or 1..45 components, got {n}.")
            check_shape(name, pose, (frames, n))
            pose = pose @ getattr(body, f"hands_components_{side}")[:n]
    if not flat_hand_mean:
        pose = pose + getattr(body, f"hands_mean_{side}")
    return pose


def smplx_params_to_pose(
    body: SMPLXBody,
    global_orient,
    body_pose,
    transl,
    betas,
    jaw_pose=None,
    leye_pose=None,
    reye_pose=None,
    left_hand_pose=None,
    right_hand_pose=None,
    hand_pca: bool | int = False,
    flat_hand_mean: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Standard SMPL-X parameters (e.g. GRAB's, AMASS's) -> this backend's pose.

    ``body(rotations, translation, betas).vertices`` then equals the standard SMPL-X forward
    of the parameters, in the parameters' own world frame (z-up for GRAB; no frame change is
    applied to the output). Tensors or arrays; axis-angle in radians, meters.

    Args:
        body: the backend (its file, template and ``num_betas`` must be those of the data).
        global_orient: (T, 3) root orientation, axis-angle.
        body_pose: (T, 63) joints 1..21, axis-angle.
        transl: (T, 3) SMPL-X ``transl``, meters.
        betas: (num_betas,), (1, num_betas) or (T, num_betas).
        jaw_pose, leye_pose, reye_pose: (T, 3) axis-angle, or None for zeros.
        left_hand_pose, right_hand_pose: (T, 45) axis-angle, or (T, n) PCA coefficients when
            ``hand_pca`` is n (or True: n = the width given); None for the flat hand.
        hand_pca: False (axis-angle hands), True, or the number of PCA components n.
        flat_hand_mean: if False the file's mean hand pose is added to each hand's axis-angle
            pose (whether it came as PCA coefficients or not), as in the standard model.
    Returns:
        rotations (T, 55, 3, 3) and translation (T, 3) (the pelvis' world position: ``transl``
        plus the rest pelvis of ``betas`` in SMPL-X's frame).
    """
    global_orient = _as_tensor("global_orient", global_orient, body)
    frames = global_orient.shape[0] if global_orient.ndim == 2 else -1
    check_shape("global_orient", global_orient, ("T", 3))
    body_pose = _as_tensor("body_pose", body_pose, body)
    check_shape("body_pose", body_pose, (frames, 63))
    transl = _as_tensor("transl", transl, body)
    check_shape("transl", transl, (frames, 3))
    betas = _betas(body, betas, frames)
    parts = [global_orient, body_pose]
    for name, value in (("jaw_pose", jaw_pose), ("leye_pose", leye_pose),
                        ("reye_pose", reye_pose)):
        if value is None:
            parts.append(torch.zeros(frames, 3, dtype=body.dtype, device=body.device))
        else:
            parts.append(_as_tensor(name, value, body))
            check_shape(name, parts[-1], (frames, 3))
    for side, value in (("left", left_hand_pose), ("right", right_hand_pose)):
        parts.append(_hand_pose(body, side, value, frames, hand_pca, flat_hand_mean))
    rotvecs = torch.cat(parts, dim=-1).reshape(frames, body.num_joints, 3)
    smplx_r = rotvec_to_rotmat(rotvecs)  # (T, 55, 3, 3) in SMPL-X's frame
    c = body.canonical_from_smplx
    rotations = torch.cat([smplx_r[:, :1] @ c.T, c @ smplx_r[:, 1:] @ c.T], dim=1)
    translation = transl + _pelvis_smplx_frame(body, betas)
    return rotations, translation


def pose_to_smplx_params(
    body: SMPLXBody,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    betas,
    flat_hand_mean: bool = True,
) -> dict[str, torch.Tensor]:
    """This backend's pose -> standard SMPL-X parameters, AMASS-style (inverse of
    :func:`smplx_params_to_pose` with axis-angle hands).

    Args:
        body: the backend.
        rotations: (T, 55, 3, 3) local rotations (canonical frame).
        translation: (T, 3) pelvis world positions, meters.
        betas: (num_betas,), (1, num_betas) or (T, num_betas).
        flat_hand_mean: False writes hand poses relative to the file's mean hand (for readers
            that add it back).
    Returns:
        dict with ``poses`` (T, 165) axis-angle (global, body, jaw, eyes, left hand, right
        hand), ``trans`` (T, 3) SMPL-X ``transl`` in meters, and ``betas`` as given (tensor).
    """
    frames = rotations.shape[0]
    check_shape("rotations", rotations, ("T", body.num_joints, 3, 3))
    check_shape("translation", translation, (frames, 3))
    given = _as_tensor("betas", betas, body)
    betas2 = _betas(body, given, frames)
    c = body.canonical_from_smplx
    smplx_r = torch.cat([rotations[:, :1] @ c, c.T @ rotations[:, 1:] @ c], dim=1)
    rotvecs = rotmat_to_rotvec(smplx_r)  # (T, 55, 3)
    if not flat_hand_mean:
        mean = torch.stack([body.hands_mean_left, body.hands_mean_right]).reshape(30, 3)
        rotvecs = torch.cat([rotvecs[:, :25], rotvecs[:, 25:] - mean], dim=1)
    trans = translation - _pelvis_smplx_frame(body, betas2)
    return {"poses": rotvecs.reshape(frames, -1), "trans": trans, "betas": given}

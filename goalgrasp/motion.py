"""The Motion object: a generated whole-body grasping motion, and its ``motion.npz`` file.

Conventions (DESIGN §2): right-handed world, **+z up**, ground z = 0, meters, 30 fps. Rotations
are 3x3 matrices in the body-model interface's convention (``goalgrasp.body.base``): joint
``j``'s rotation relative to its parent in rest-frame-aligned axes, ``rotations[:, 0]`` the
root's world orientation, ``translation`` the root joint's world position.

File layout (the interface other tools read; every key is always present; a zip of ``.npy``
members, ``numpy.load(path)`` reads it without pickles):

=========================  =======================  =============================================
key                        dtype, shape             meaning
=========================  =======================  =============================================
``fps``                    float64 ()               frames per second (30)
``vertices``               float32 (T, V, 3)        body mesh per frame, world frame, meters
``faces``                  int64 (F, 3)             body triangles
``joints``                 float32 (T, J, 3)        joint positions per frame, world, meters
``joint_names``            str (J,)                 joint names of the body model
``parents``                int64 (J,)               parent joint index (root: -1)
``rotations``              float32 (T, J, 3, 3)     model parameters (see above)
``translation``            float32 (T, 3)           root joint world position, meters
``shape``                  float32 (S,)             body shape (Anny phenotypes, SMPL-X betas)
``body_model``             str ()                   ``"anny"`` or ``"smplx"``
``object_vertices``        float32 (N, 3)           the object as placed, world frame, meters
``object_faces``           int64 (M, 3)             object triangles
``object_pose``            float32 (4, 4)           object-to-world transform
``right_hand_vertex_ids``  int64 (K,)               all right-hand vertices (palm and fingers)
``head_vertex_ids``        int64 (2,)               back and front of the head;
                                                    direction = v[front] - v[back]
``grasp_frame``            int64 ()                 frame at which the grasp is reached
``support_vertices``       float32 (N, 3)           what the object rests on (a table), world
                                                    frame, meters; (0, 3) for none
``support_faces``          int32 (M, 3)             support triangles; (0, 3) for none
``hand``                   str ()                   the grasping hand, ``"right"`` or ``"left"``
``hand_vertex_ids``        int64 (K,)               all vertices of the grasping hand
=========================  =======================  =============================================

The two support keys and the two hand keys are optional on reading (files written before
supports read as no support; files written before left-hand grasps, docs/hands.md, read as
right-hand grasps, ``hand_vertex_ids`` then being ``right_hand_vertex_ids``).

Two keys beyond that table are written too: ``schema_version`` (int64 (),
:data:`SCHEMA_VERSION`) and ``meta`` (str (), a JSON object: object name and source, seeds,
metrics...). :func:`load_motion` accepts files without them (version 1, empty meta), so a tool
writing only the table's keys is read. Writes are atomic (temporary file, then ``os.replace``)
and byte-for-byte deterministic for equal content.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from goalgrasp._npz import canonical_json, write_npz_atomic
from goalgrasp.rotations import heading_angle

if TYPE_CHECKING:
    from goalgrasp.body.base import BodyModel
    from goalgrasp.objects import ObjectMesh, PlacedObject

__all__ = ["SCHEMA_VERSION", "MOTION_KEYS", "OPTIONAL_KEYS", "Motion", "save_motion", "load_motion"]

#: Version of the layout :func:`save_motion` writes.
SCHEMA_VERSION = 1
#: The keys of the file table, in the order they are written.
MOTION_KEYS = (
    "fps", "vertices", "faces", "joints", "joint_names", "parents", "rotations", "translation",
    "shape", "body_model", "object_vertices", "object_faces", "object_pose",
    "right_hand_vertex_ids", "head_vertex_ids", "grasp_frame",
)
#: Keys written always but optional on reading (older files lack them).
OPTIONAL_KEYS = ("support_vertices", "support_faces", "hand", "hand_vertex_ids")
_FLOATS = ("vertices", "joints", "rotations", "translation", "shape", "object_vertices",
           "object_pose")
_INTS = ("faces", "parents", "object_faces", "right_hand_vertex_ids", "head_vertex_ids")
#: The grasping hands a motion may have.
HANDS = ("right", "left")
_ROTATION_TOL = 1e-3


def _as_array(value: Any, dtype: type) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    return np.ascontiguousarray(np.asarray(value, dtype=dtype))


@dataclass(eq=False)
class Motion:
    """A body and an object over T frames (world frame, z-up, meters); the file's content.

    Arrays are converted to the dtypes of the module table on construction (numpy arrays,
    CPU tensors or lists); :meth:`validate` checks them.

    Attributes:
        fps: frames per second (30 for everything the project writes).
        vertices: (T, V, 3) float32 body vertices per frame, meters.
        faces: (F, 3) int64 body triangles (counter-clockwise seen from outside).
        joints: (T, J, 3) float32 joint positions per frame, meters.
        joint_names: J joint names.
        parents: (J,) int64 parent of each joint (root first, -1; parents before children).
        rotations: (T, J, 3, 3) float32 local joint rotations (module docstring).
        translation: (T, 3) float32 world position of the root joint, meters.
        shape: (S,) float32 body shape of ``body_model``.
        body_model: body backend name, ``"anny"`` or ``"smplx"``.
        object_vertices: (N, 3) float32 the object as placed, world frame, meters.
        object_faces: (M, 3) int64 object triangles.
        object_pose: (4, 4) float32 object-to-world transform (canonical object frame:
            bottom centre at the origin).
        right_hand_vertex_ids: (K,) int64 all right-hand vertices (palm and fingers).
        head_vertex_ids: (2,) int64 back and front head vertex; direction = front - back.
        grasp_frame: index of the frame at which the grasp is reached.
        meta: JSON-able extras (object name and source, seed, metrics, ...).
        support_vertices: (N, 3) float32 the support (e.g. a table), world frame, meters;
            (0, 3) for none.
        support_faces: (M, 3) int32 its triangles; (0, 3) for none.
        hand: the grasping hand, ``"right"`` (default) or ``"left"``.
        hand_vertex_ids: (K,) int64 all vertices of the grasping hand (default:
            ``right_hand_vertex_ids``); what the hand metrics and hand views use.
    """

    fps: float
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    joint_names: list[str]
    parents: np.ndarray
    rotations: np.ndarray
    translation: np.ndarray
    shape: np.ndarray
    body_model: str
    object_vertices: np.ndarray
    object_faces: np.ndarray
    object_pose: np.ndarray
    right_hand_vertex_ids: np.ndarray
    head_vertex_ids: np.ndarray
    grasp_frame: int
    meta: dict[str, Any] = field(default_factory=dict)
    support_vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    support_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    hand: str = "right"
    hand_vertex_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.fps = float(self.fps)
        self.hand = str(self.hand)
        if self.hand_vertex_ids is None:
            self.hand_vertex_ids = self.right_hand_vertex_ids
        self.hand_vertex_ids = _as_array(self.hand_vertex_ids, np.int64)
        self.support_vertices = _as_array(self.support_vertices, np.float32).reshape(-1, 3)
        self.support_faces = _as_array(self.support_faces, np.int32).reshape(-1, 3)
        for name in _FLOATS:
            setattr(self, name, _as_array(getattr(self, name), np.float32))
        for name in _INTS:
            setattr(self, name, _as_array(getattr(self, name), np.int64))
        self.joint_names = [str(n) for n in self.joint_names]
        if isinstance(self.grasp_frame, np.integer | torch.Tensor):
            self.grasp_frame = int(self.grasp_frame)

    # --- sizes -------------------------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.vertices.shape[0]) if self.vertices.ndim == 3 else 0

    @property
    def num_vertices(self) -> int:
        """Number of body vertices V."""
        return int(self.vertices.shape[1]) if self.vertices.ndim == 3 else 0

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def head_directions(self) -> np.ndarray:
        """(T, 3) float32 unit head direction per frame (front minus back head vertex)."""
        back, front = self.head_vertex_ids
        d = self.vertices[:, front] - self.vertices[:, back]
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)

    def heading(self, frame: int) -> float:
        """Body heading at ``frame``: radians about +z from world +x, counter-clockwise (the
        root's forward, rest-frame -y, projected on the ground; when it points straight up or
        down, the fallback on the body's up direction of
        :func:`goalgrasp.rotations.heading_angle`)."""
        root = torch.from_numpy(self.rotations[frame, 0].astype(np.float64))
        return float(heading_angle(root))

    def validate(self, label: str = "motion") -> None:
        """Check dtypes, shapes, sizes, index ranges, finiteness and rotations.

        Raises:
            ValueError: one line naming ``label``, the bad key and what is wrong.
        """
        problem = _problem(self)
        if problem is not None:
            raise ValueError(f"{label}: {problem}")

    # --- construction ------------------------------------------------------------------------
    @classmethod
    def from_parameters(
        cls,
        body: BodyModel,
        rotations: torch.Tensor | np.ndarray,
        translation: torch.Tensor | np.ndarray,
        shape: torch.Tensor | np.ndarray,
        obj: ObjectMesh | PlacedObject,
        grasp_frame: int,
        *,
        object_pose: np.ndarray | None = None,
        fps: float = 30.0,
        meta: dict[str, Any] | None = None,
        chunk: int = 64,
        support: Any = None,
    ) -> Motion:
        """Build a motion from body-model parameters, skinning the full mesh per frame.

        Args:
            body: the body model the parameters belong to.
            rotations: (T, J, 3, 3) local joint rotations.
            translation: (T, 3) root joint world positions, meters.
            shape: (S,) or (1, S) body shape.
            obj: a :class:`~goalgrasp.objects.PlacedObject` (world frame), or an
                :class:`~goalgrasp.objects.ObjectMesh` (canonical frame) placed by
                ``object_pose``.
            grasp_frame: frame at which the grasp is reached, in [0, T).
            object_pose: (4, 4) object-to-world transform for an ``ObjectMesh`` (default
                identity); must be None for a ``PlacedObject``.
            fps: frames per second.
            meta: extras; ``object_name`` and ``object_source`` are added unless given.
            chunk: frames skinned per body-model call (bounds memory).
            support: a :class:`~goalgrasp.objects.support.Support` (world frame) or None.
        Returns:
            The validated :class:`Motion`.
        """
        from goalgrasp.objects import ObjectMesh, PlacedObject

        if isinstance(obj, PlacedObject):
            if object_pose is not None:
                raise ValueError("object_pose must be None for a PlacedObject (it has its pose); "
                                 "pass the canonical ObjectMesh to place it with object_pose.")
            mesh, pose, world = obj.object, obj.pose.astype(np.float64), obj.vertices
        elif isinstance(obj, ObjectMesh):
            mesh = obj
            pose = np.eye(4) if object_pose is None else _as_array(object_pose, np.float64)
            if pose.shape != (4, 4):
                raise ValueError(f"object_pose must have shape (4, 4), got {pose.shape}.")
            world = obj.vertices.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
        else:
            raise TypeError(f"obj must be an ObjectMesh or a PlacedObject, got "
                            f"{type(obj).__name__}.")
        dtype, device = body.dtype, body.device
        rot = torch.as_tensor(_as_array(rotations, np.float64), dtype=dtype, device=device)
        trans = torch.as_tensor(_as_array(translation, np.float64), dtype=dtype, device=device)
        shp = torch.as_tensor(_as_array(shape, np.float64), dtype=dtype, device=device)
        shp = shp.reshape(1, -1) if shp.ndim == 1 else shp
        if rot.ndim != 4 or rot.shape[0] < 1:
            raise ValueError(f"rotations must have shape (T, J, 3, 3) with T >= 1, got "
                             f"{tuple(rot.shape)}.")
        if tuple(trans.shape) != (rot.shape[0], 3):
            raise ValueError(f"translation must have shape ({rot.shape[0]}, 3), got "
                             f"{tuple(trans.shape)}.")
        if shp.shape[0] != 1:
            raise ValueError(f"shape must be (S,) or (1, S): one body per motion, got "
                             f"{tuple(shp.shape)}.")
        vertices, joints = [], []
        with torch.no_grad():
            rest = body.rest(shp)
            for start in range(0, rot.shape[0], max(1, int(chunk))):
                out = body.pose(rest, rot[start:start + chunk], trans[start:start + chunk])
                vertices.append(out.vertices.float().cpu().numpy())
                joints.append(out.joints.float().cpu().numpy())
        extras = {"object_name": mesh.name, "object_source": mesh.source}
        extras.update(meta or {})
        regions = body.regions
        motion = cls(
            fps=fps, vertices=np.concatenate(vertices), faces=body.faces.cpu().numpy(),
            joints=np.concatenate(joints), joint_names=list(body.joint_names),
            parents=np.asarray(body.parents), rotations=rot.cpu().numpy(),
            translation=trans.cpu().numpy(), shape=shp[0].cpu().numpy(),
            body_model=body.name, object_vertices=world, object_faces=mesh.faces,
            object_pose=pose, right_hand_vertex_ids=regions.right_hand.cpu().numpy(),
            head_vertex_ids=regions.head_pair.cpu().numpy(), grasp_frame=int(grasp_frame),
            meta=extras,
        )
        if support is not None:
            motion.support_vertices = _as_array(support.vertices, np.float32).reshape(-1, 3)
            motion.support_faces = _as_array(support.faces, np.int32).reshape(-1, 3)
        motion.validate("Motion.from_parameters")
        return motion


# --- validation --------------------------------------------------------------------------------
def _shape_problem(name: str, array: np.ndarray, expected: tuple[int | str, ...]) -> str | None:
    readable = "(" + ", ".join(str(e) for e in expected) + ")"
    if array.ndim != len(expected) or any(
        isinstance(e, int) and s != e for s, e in zip(array.shape, expected, strict=True)
    ):
        return f"{name} must have shape {readable}, got {array.shape}"
    return None


def _index_problem(name: str, array: np.ndarray, count: int, what: str) -> str | None:
    if array.size and (array.min() < 0 or array.max() >= count):
        return (f"{name} index {what} {int(array.min())}..{int(array.max())} but there are "
                f"{count}; indices must be in [0, {count})")
    return None


def _problem(m: Motion) -> str | None:
    """The first thing wrong with ``m`` as a one-line message, or None."""
    if not (math.isfinite(m.fps) and m.fps > 0):
        return f"fps must be a positive number, got {m.fps}"
    if not isinstance(m.body_model, str) or not m.body_model:
        return f"body_model must be a non-empty string, got {m.body_model!r}"
    if m.hand not in HANDS:
        return f"hand must be 'right' or 'left', got {m.hand!r}"
    if m.vertices.ndim != 3 or m.vertices.shape[2] != 3 or m.vertices.shape[0] < 1:
        return f"vertices must have shape (T, V, 3) with T >= 1, got {m.vertices.shape}"
    frames, num_v = m.vertices.shape[:2]
    num_j = len(m.joint_names)
    if num_j < 1 or not all(m.joint_names):
        return "joint_names must hold J >= 1 non-empty names"
    checks = [
        ("faces", ("F", 3)), ("joints", (frames, num_j, 3)), ("parents", (num_j,)),
        ("rotations", (frames, num_j, 3, 3)), ("translation", (frames, 3)), ("shape", ("S",)),
        ("object_vertices", ("N", 3)), ("object_faces", ("M", 3)), ("object_pose", (4, 4)),
        ("right_hand_vertex_ids", ("K",)), ("head_vertex_ids", (2,)), ("hand_vertex_ids", ("K",)),
        ("support_vertices", ("N", 3)), ("support_faces", ("M", 3)),
    ]
    for name, expected in checks:
        message = _shape_problem(name, getattr(m, name), expected)
        if message:
            return message
    for name in (*_FLOATS, "support_vertices"):
        bad = int((~np.isfinite(getattr(m, name))).sum())
        if bad:
            return f"{name} holds {bad} NaN or infinite values"
    if len(m.object_vertices) == 0 or len(m.object_faces) == 0:
        return "object_vertices and object_faces must not be empty"
    for name, array, count, what in (
        ("faces", m.faces, num_v, "vertices"),
        ("object_faces", m.object_faces, len(m.object_vertices), "vertices"),
        ("right_hand_vertex_ids", m.right_hand_vertex_ids, num_v, "vertices"),
        ("head_vertex_ids", m.head_vertex_ids, num_v, "vertices"),
        ("hand_vertex_ids", m.hand_vertex_ids, num_v, "vertices"),
        ("support_faces", m.support_faces, len(m.support_vertices), "support vertices"),
    ):
        message = _index_problem(name, array, count, what)
        if message:
            return message
    parents = m.parents
    if parents[0] != -1 or any(not 0 <= int(p) < j for j, p in enumerate(parents[1:], 1)):
        return "parents must have the root at index 0 (-1) and list each parent before its child"
    rot = m.rotations
    error = float(np.abs(rot.swapaxes(-1, -2) @ rot - np.eye(3, dtype=np.float32)).max())
    if error > _ROTATION_TOL or (np.linalg.det(rot) <= 0).any():
        return f"rotations are not rotation matrices (max |R^T R - I| = {error:.3g})"
    pose_r = m.object_pose[:3, :3]
    error = float(np.abs(pose_r.T @ pose_r - np.eye(3)).max())
    bottom = float(np.abs(m.object_pose[3] - np.array([0, 0, 0, 1])).max())
    if error > _ROTATION_TOL or bottom > 1e-6 or np.linalg.det(pose_r) <= 0:
        return ("object_pose must be a rigid transform (rotation and last row 0 0 0 1), max "
                f"errors {error:.3g} and {bottom:.3g}")
    grasp = m.grasp_frame
    if isinstance(grasp, bool) or not isinstance(grasp, int):
        return f"grasp_frame must be an int, got {grasp!r}"
    if not 0 <= grasp < frames:
        return f"grasp_frame {grasp} is outside 0..{frames - 1}"
    if not isinstance(m.meta, dict):
        return f"meta must be a dict, got {type(m.meta).__name__}"
    try:
        canonical_json(m.meta)
    except (TypeError, ValueError) as exc:
        return f"meta is not JSON-able ({exc})"
    return None


# --- file I/O ----------------------------------------------------------------------------------
def _arrays(m: Motion) -> dict[str, np.ndarray]:
    arrays = {name: getattr(m, name) for name in MOTION_KEYS + OPTIONAL_KEYS}
    arrays["fps"] = np.array(m.fps, dtype=np.float64)
    arrays["joint_names"] = np.array(m.joint_names, dtype=np.str_)
    arrays["body_model"] = np.array(m.body_model, dtype=np.str_)
    arrays["hand"] = np.array(m.hand, dtype=np.str_)
    arrays["grasp_frame"] = np.array(m.grasp_frame, dtype=np.int64)
    arrays["schema_version"] = np.array(SCHEMA_VERSION, dtype=np.int64)
    arrays["meta"] = np.array(canonical_json(m.meta), dtype=np.str_)
    return arrays


def save_motion(path: str | os.PathLike[str], motion: Motion, compress: bool = True) -> Path:
    """Validate ``motion`` and write it to ``path`` atomically (the whole file or nothing).

    Args:
        path: destination (conventionally ``motion.npz``); its folder must exist.
        motion: the motion.
        compress: deflate the members (zlib level 6), or store them (float32 vertices deflate
            poorly: 90 Anny frames 13.5 MB in 0.6 s against 16.2 MB in 0.04 s).
    Returns:
        The path written.
    Raises:
        ValueError: the motion is invalid (one line naming the bad key) or the folder is
            missing.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"folder {path.parent} does not exist; create it before saving "
                         f"{path.name}.")
    motion = dataclasses.replace(motion)  # re-applies the dtype conversions
    motion.validate(label=f"motion for {str(path)!r}")
    write_npz_atomic(path, _arrays(motion), compress)
    return path


def _check_kind(key: str, array: np.ndarray, kinds: str, what: str) -> None:
    if array.dtype.kind not in kinds:
        raise ValueError(f"key {key!r} must be {what}, got dtype {array.dtype}")


def load_motion(path: str | os.PathLike[str]) -> Motion:
    """Read and validate a ``motion.npz`` (module table).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not an npz, a missing key, a wrong dtype or shape, an unknown schema
            version, ... (one line naming the file and the key).
    """
    path = Path(path)
    label = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"motion file {label!r} does not exist; check the path.")
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {key: npz[key] for key in npz.files}
    except Exception as exc:  # zipfile, numpy and pickle refusals raise many types
        raise ValueError(f"{label}: not a motion file ({type(exc).__name__}: {exc})") from exc
    missing = [key for key in MOTION_KEYS if key not in data]
    if missing:
        raise ValueError(f"{label}: missing key {missing[0]!r} (missing: {missing}); a motion "
                         f"file holds {list(MOTION_KEYS)}")
    try:
        version = data.get("schema_version", np.array(SCHEMA_VERSION))
        if version.shape != () or version.dtype.kind not in "iu" or int(version) != 1:
            raise ValueError(f"key 'schema_version' is {version.tolist()!r}; this goalgrasp "
                             f"reads version {SCHEMA_VERSION}")
        for key in _FLOATS:
            _check_kind(key, data[key], "fiu", "numeric")
        for key in _INTS:
            _check_kind(key, data[key], "iu", "integer")
        for key in ("fps", "grasp_frame", "body_model", "hand")[:4 if "hand" in data else 3]:
            if data[key].shape != ():
                raise ValueError(f"key {key!r} must be a scalar, got shape {data[key].shape}")
        _check_kind("fps", data["fps"], "fiu", "a number")
        _check_kind("grasp_frame", data["grasp_frame"], "iu", "an integer")
        _check_kind("body_model", data["body_model"], "U", "a string")
        _check_kind("joint_names", data["joint_names"], "U", "strings")
        if data["joint_names"].ndim != 1:
            raise ValueError(f"key 'joint_names' must have shape (J,), got "
                             f"{data['joint_names'].shape}")
        _check_kind("support_vertices", data.get("support_vertices", np.zeros(0)), "fiu",
                    "numeric")
        _check_kind("support_faces", data.get("support_faces", np.zeros(0, np.int32)), "iu",
                    "integer")
        _check_kind("hand_vertex_ids", data.get("hand_vertex_ids", np.zeros(0, int)), "iu",
                    "integer")
        _check_kind("hand", data.get("hand", np.array("right")), "U", "a string")
        meta: dict[str, Any] = {}
        if "meta" in data:
            _check_kind("meta", data["meta"], "U", "a JSON string")
            try:
                meta = json.loads(str(data["meta"][()]))
            except json.JSONDecodeError as exc:
                raise ValueError(f"key 'meta' is not valid JSON ({exc})") from exc
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    motion = Motion(
        fps=float(data["fps"]), body_model=str(data["body_model"][()]),
        joint_names=data["joint_names"].tolist(), grasp_frame=int(data["grasp_frame"]),
        meta=meta, **{key: data[key] for key in _FLOATS + _INTS},
        **{key: data[key] for key in OPTIONAL_KEYS if key in data and key != "hand"},
        hand=str(data.get("hand", np.array("right"))[()]),
    )
    motion.validate(label=label)
    return motion

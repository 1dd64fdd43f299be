"""The sequence file format: one ``.npz`` per sequence, whatever its source.

Synthetic static grasps (T = 1 frame), synthetic motions and GRAB conversions all write this
format, and every training set reads only it (DESIGN §8).

Conventions (DESIGN §2): right-handed world, +z up, ground z = 0, meters, 30 fps; rotations are
3x3 matrices, ``rotations[:, 0]`` the root's world orientation and ``translation`` the root
joint's world position (the body-model interface's convention, ``goalgrasp.body.base``).

File layout (schema version :data:`SCHEMA_VERSION`): a zip of ``.npy`` members, readable with
``numpy.load(path)`` (no pickles):

========================  ===========================  ==========================================
key                       dtype, shape                 meaning
========================  ===========================  ==========================================
``schema_version``        int64 ()                     :data:`SCHEMA_VERSION`
``fps``                   float64 ()                   frames per second (30)
``body_model``            str ()                       ``"anny"`` or ``"smplx"``
``shape``                 float32 (S,)                 body shape (Anny phenotypes, SMPL-X betas)
``rotations``             float32 (T, J, 3, 3)         joint rotations (root: world orientation)
``translation``           float32 (T, 3)               root joint world position, meters
``object_source``         str ()                       ``"builtin:NAME"``, ``"gso:NAME"`` or a path
``object_name``           str ()                       short object name
``object_pose``           float32 (T, 4, 4)            object-to-world transform per frame
``grasp_frame``           int64 ()                     frame where the grasp is reached
``split``                 str ()                       ``"train"``, ``"validation"`` or ``"test"``
``meta``                  str ()                       JSON object of extras (seed, version, ...)
``contact``               bool (T, K)                  optional: right-hand vertex contact
``support_centre``        float32 (3,)                 optional: support box centre, meters
``support_size``          float32 (3,)                 optional: support box side lengths, meters
========================  ===========================  ==========================================

Files are written atomically (a temporary file in the same folder, then ``os.replace``) and
byte-for-byte deterministic: the same content gives the same bytes (fixed member order, fixed
zip timestamps, canonical JSON), so a resumed corpus run can compare files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp._npz import canonical_json, write_npz_atomic
from goalgrasp.objects import ObjectMesh
from goalgrasp.objects.catalogue import load_source

__all__ = [
    "SCHEMA_VERSION",
    "SPLITS",
    "BODY_MODELS",
    "Sequence",
    "save_sequence",
    "load_sequence",
    "resolve_object",
]

#: Version of the file layout this module writes and reads.
SCHEMA_VERSION = 1
#: Accepted values of :attr:`Sequence.split`.
SPLITS = ("train", "validation", "test")
#: Known body backends: accepted joint counts (None: any) and shape size (None: any).
BODY_MODELS: dict[str, tuple[tuple[int, ...] | None, int | None]] = {
    "anny": ((76, 104), 6),  # rigs "anny-notoes" (the project's) and "anny"; 6 phenotypes
    "smplx": ((55,), None),  # any number of betas (0 with a personal template)
}

_REQUIRED = (
    "schema_version", "fps", "body_model", "shape", "rotations", "translation",
    "object_source", "object_name", "object_pose", "grasp_frame", "split", "meta",
)
_ROTATION_TOL = 1e-3


@dataclass(eq=False)
class Sequence:
    """One sequence: a body, an object and their per-frame poses (world frame, meters, z-up).

    Arrays are converted to the dtypes below on construction (numpy arrays or anything
    ``numpy.asarray`` takes, e.g. CPU tensors); call :meth:`validate` to check them.

    Attributes:
        fps: frames per second (30 for everything the project writes).
        body_model: body backend, ``"anny"`` or ``"smplx"``.
        shape: (S,) float32 body shape (Anny: 6 phenotypes in [0, 1]; SMPL-X: betas).
        rotations: (T, J, 3, 3) float32 joint rotations; joint 0's is its world orientation.
        translation: (T, 3) float32 world position of the root joint, meters.
        object_source: ``"builtin:NAME"``, ``"gso:NAME"`` (a mesh in the GSO folder, see
            :func:`resolve_object`) or a mesh file path.
        object_name: short object name.
        object_pose: (T, 4, 4) float32 object-to-world transform per frame (canonical object
            frame: bottom centre at the origin, ``goalgrasp.objects``).
        grasp_frame: index of the frame where the grasp is reached (0 for a static grasp).
        contact: optional (T, K) bool contact per right-hand vertex (the backend's
            ``regions`` order), or None.
        support: optional support box (the table), ``{"centre": (3,), "size": (3,)}`` float32
            meters, axis-aligned, or None.
        split: ``"train"``, ``"validation"`` or ``"test"``.
        meta: JSON-able extras (seed, generator version, metrics); numpy scalars and arrays are
            stored as JSON numbers and lists.
    """

    fps: float
    body_model: str
    shape: np.ndarray
    rotations: np.ndarray
    translation: np.ndarray
    object_source: str
    object_name: str
    object_pose: np.ndarray
    grasp_frame: int = 0
    contact: np.ndarray | None = None
    support: dict[str, np.ndarray] | None = None
    split: str = "train"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.fps = float(self.fps)
        self.shape = _as_array(self.shape, np.float32)
        self.rotations = _as_array(self.rotations, np.float32)
        self.translation = _as_array(self.translation, np.float32)
        self.object_pose = _as_array(self.object_pose, np.float32)
        if self.contact is not None:
            self.contact = _as_array(self.contact, np.bool_)
        if self.support is not None and isinstance(self.support, dict):
            self.support = {k: _as_array(v, np.float32) for k, v in self.support.items()}

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.rotations.shape[0]) if self.rotations.ndim >= 1 else 0

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return int(self.rotations.shape[1]) if self.rotations.ndim >= 2 else 0

    def validate(self, label: str = "sequence") -> None:
        """Check types, shapes, frame counts, finiteness and ranges.

        Args:
            label: what to call the sequence in messages (e.g. its file path).

        Raises:
            ValueError: one line naming ``label`` and the first problem found.
        """
        problem = _problem(self)
        if problem is not None:
            raise ValueError(f"{label}: {problem}")


def _as_array(value: Any, dtype: type) -> np.ndarray:
    if hasattr(value, "detach"):  # a torch tensor
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=dtype, order="C")


def _nonfinite(name: str, array: np.ndarray) -> str | None:
    bad = int((~np.isfinite(array)).sum())
    return f"{name} holds {bad} NaN or infinite values" if bad else None


def _problem(seq: Sequence) -> str | None:
    """The first thing wrong with ``seq`` as a one-line message, or None."""
    if not (math.isfinite(seq.fps) and seq.fps > 0):
        return f"fps must be a positive number, got {seq.fps}"
    if seq.body_model not in BODY_MODELS:
        return f"unknown body_model {seq.body_model!r}; expected one of {list(BODY_MODELS)}"
    for name in ("object_source", "object_name"):
        value = getattr(seq, name)
        if not isinstance(value, str) or not value:
            return f"{name} must be a non-empty string, got {value!r}"
    if seq.split not in SPLITS:
        return f"split must be one of {list(SPLITS)}, got {seq.split!r}"
    rot = seq.rotations
    if rot.ndim != 4 or rot.shape[2:] != (3, 3) or rot.shape[0] < 1:
        return f"rotations must have shape (T, J, 3, 3) with T >= 1, got {rot.shape}"
    frames, joints = rot.shape[:2]
    known_joints, shape_dim = BODY_MODELS[seq.body_model]
    if known_joints is not None and joints not in known_joints:
        return (f"rotations has J = {joints} joints; {seq.body_model} has "
                f"{' or '.join(map(str, known_joints))}")
    if seq.shape.ndim != 1:
        return f"shape must have shape (S,), got {seq.shape.shape}"
    if shape_dim is not None and seq.shape.shape[0] != shape_dim:
        return (f"shape has S = {seq.shape.shape[0]} values; {seq.body_model} has "
                f"{shape_dim}")
    per_frame = [("translation", seq.translation, (3,)), ("object_pose", seq.object_pose, (4, 4))]
    if seq.contact is not None:
        per_frame.append(("contact", seq.contact, (None,)))
    for name, array, tail in per_frame:
        expected = "(T, " + ", ".join("K" if t is None else str(t) for t in tail) + ")"
        if array.ndim != 1 + len(tail) or any(
            t is not None and s != t for s, t in zip(array.shape[1:], tail, strict=True)
        ):
            return f"{name} must have shape {expected}, got {array.shape}"
        if array.shape[0] != frames:
            return f"{name} has {array.shape[0]} frames, rotations has {frames}"
    for name, array in (("shape", seq.shape), ("rotations", rot),
                        ("translation", seq.translation), ("object_pose", seq.object_pose)):
        message = _nonfinite(name, array)
        if message:
            return message
    if seq.contact is not None and seq.contact.dtype != np.bool_:
        return f"contact must be bool, got {seq.contact.dtype}"
    error = np.abs(rot.swapaxes(-1, -2) @ rot - np.eye(3, dtype=np.float32)).max()
    if error > _ROTATION_TOL or (np.linalg.det(rot) <= 0).any():
        return f"rotations are not rotation matrices (max |R^T R - I| = {error:.3g})"
    pose_rot = seq.object_pose[:, :3, :3]
    error = np.abs(pose_rot.swapaxes(-1, -2) @ pose_rot - np.eye(3, dtype=np.float32)).max()
    bottom = np.abs(seq.object_pose[:, 3] - np.array([0, 0, 0, 1], np.float32)).max()
    if error > _ROTATION_TOL or bottom > 1e-6:
        return ("object_pose must be rigid transforms (rotation and last row 0 0 0 1), max "
                f"errors {error:.3g} and {bottom:.3g}")
    grasp = seq.grasp_frame
    if isinstance(grasp, bool) or not isinstance(grasp, int | np.integer):
        return f"grasp_frame must be an int, got {grasp!r}"
    if not 0 <= grasp < frames:
        return f"grasp_frame {int(grasp)} is outside 0..{frames - 1}"
    if seq.support is not None:
        if not isinstance(seq.support, dict) or set(seq.support) != {"centre", "size"}:
            return "support must be None or a dict with keys 'centre' and 'size'"
        for key in ("centre", "size"):
            value = seq.support[key]
            if value.shape != (3,):
                return f"support {key} must have shape (3,), got {value.shape}"
            message = _nonfinite(f"support {key}", value)
            if message:
                return message
        if (seq.support["size"] <= 0).any():
            return f"support size must be positive, got {seq.support['size'].tolist()}"
    if not isinstance(seq.meta, dict):
        return f"meta must be a dict, got {type(seq.meta).__name__}"
    try:
        canonical_json(seq.meta)
    except (TypeError, ValueError) as exc:
        return f"meta is not JSON-able ({exc})"
    return None


def _arrays(seq: Sequence) -> dict[str, np.ndarray]:
    arrays = {
        "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
        "fps": np.array(seq.fps, dtype=np.float64),
        "body_model": np.array(seq.body_model),
        "shape": seq.shape,
        "rotations": seq.rotations,
        "translation": seq.translation,
        "object_source": np.array(seq.object_source),
        "object_name": np.array(seq.object_name),
        "object_pose": seq.object_pose,
        "grasp_frame": np.array(int(seq.grasp_frame), dtype=np.int64),
        "split": np.array(seq.split),
        "meta": np.array(canonical_json(seq.meta)),
    }
    if seq.contact is not None:
        arrays["contact"] = seq.contact
    if seq.support is not None:
        arrays["support_centre"] = seq.support["centre"]
        arrays["support_size"] = seq.support["size"]
    return arrays


def save_sequence(path: str | os.PathLike[str], seq: Sequence) -> Path:
    """Validate ``seq`` and write it to ``path`` atomically (an existing file is replaced whole).

    The bytes depend only on the content (no timestamps), so equal sequences give equal files.

    Args:
        path: destination file (conventionally ``*.npz``); its folder must exist.
        seq: the sequence.

    Returns:
        The path written.

    Raises:
        ValueError: ``seq`` is invalid (see :meth:`Sequence.validate`).
    """
    path = Path(path)
    seq = dataclasses.replace(seq)  # re-applies the dtype conversions of __post_init__
    seq.validate(label=f"sequence for {str(path)!r}")
    write_npz_atomic(path, _arrays(seq))
    return path


def _string(data: Any, key: str) -> str:
    value = data[key]
    if value.ndim != 0 or value.dtype.kind != "U":
        raise TypeError(f"{key} must be a string")
    return str(value[()])


def load_sequence(path: str | os.PathLike[str]) -> Sequence:
    """Read and validate a sequence file written by :func:`save_sequence`.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a sequence file, missing keys, unknown schema version, wrong shapes,
            frame-count mismatch, non-finite values, grasp_frame out of range, ... (one line
            naming the file and the problem).
    """
    path = Path(path)
    label = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"sequence file {label!r} does not exist; check the path.")
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {key: npz[key] for key in npz.files}
    except Exception as exc:  # zipfile, numpy and pickle refusals raise many types
        raise ValueError(
            f"{label}: not a goalgrasp sequence file ({type(exc).__name__}: {exc})"
        ) from exc
    missing = [key for key in _REQUIRED if key not in data]
    if missing:
        raise ValueError(f"{label}: missing keys {missing}")
    version = data["schema_version"]
    if version.shape != () or version.dtype.kind not in "iu" or int(version) != SCHEMA_VERSION:
        raise ValueError(
            f"{label}: unknown schema_version {version.tolist()!r}; this goalgrasp reads "
            f"version {SCHEMA_VERSION}"
        )
    if ("support_centre" in data) != ("support_size" in data):
        raise ValueError(f"{label}: support_centre and support_size must come together")
    try:
        strings = {key: _string(data, key) for key in
                   ("body_model", "object_source", "object_name", "split", "meta")}
        try:
            meta = json.loads(strings.pop("meta"))
        except json.JSONDecodeError as exc:
            raise TypeError(f"meta is not valid JSON ({exc})") from exc
        grasp = data["grasp_frame"]
        if grasp.shape != () or grasp.dtype.kind not in "iu":
            raise TypeError(f"grasp_frame must be an integer scalar, got {grasp.dtype} "
                            f"{grasp.shape}")
        fps = data["fps"]
        if fps.shape != () or fps.dtype.kind not in "fiu":
            raise TypeError(f"fps must be a number, got {fps.dtype} {fps.shape}")
        for key in ("shape", "rotations", "translation", "object_pose", "support_centre",
                    "support_size"):
            if key in data and data[key].dtype.kind not in "fiu":
                raise TypeError(f"{key} must be numeric, got {data[key].dtype}")
        if "contact" in data and data["contact"].dtype != np.bool_:
            raise TypeError(f"contact must be bool, got {data['contact'].dtype}")
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{label}: {exc}") from exc
    support = None
    if "support_centre" in data:
        support = {"centre": data["support_centre"], "size": data["support_size"]}
    seq = Sequence(
        fps=float(fps),
        shape=data["shape"],
        rotations=data["rotations"],
        translation=data["translation"],
        object_pose=data["object_pose"],
        grasp_frame=int(grasp),
        contact=data.get("contact"),
        support=support,
        meta=meta,
        **strings,
    )
    seq.validate(label=label)
    return seq


def resolve_object(
    seq: Sequence, gso_dir: str | os.PathLike[str] | None = None
) -> ObjectMesh:
    """Load the object mesh a sequence refers to, in its canonical frame
    (:func:`goalgrasp.objects.catalogue.load_source` of its ``object_source``).

    Args:
        seq: the sequence (its ``object_source`` and ``object_name`` are used).
        gso_dir: the GSO object folder for ``"gso:NAME"`` sources (the mesh ``NAME.ply`` or
            another mesh suffix there); default ``$GOALGRASP_GSO_DIR``.

    Raises:
        ValueError: a ``gso:`` source with no folder given, or an unknown built-in.
        FileNotFoundError: the GSO folder, its mesh, or the mesh path does not exist.
    """
    return load_source(seq.object_source, name=seq.object_name, gso_dir=gso_dir)

"""Reading GRAB (Taheri et al., ECCV 2020) into goalgrasp sequences (DESIGN §8).

GRAB is licensed (non-commercial, no redistribution): goalgrasp never ships nor downloads it,
nor anything derived from it. Users who have it, and their own SMPL-X model files
(:mod:`goalgrasp.body.smplx_file`), convert it on their machine::

    convert_grab("GRAB", "models/smplx", "out/gnet", kind="gnet")

Layout read (as distributed)::

    GRAB/grab/s1/mug_drink_1.npz ... GRAB/grab/s10/*.npz          120 fps sequences
    GRAB/tools/subject_meshes/{male,female}/s1.ply                 personal SMPL-X templates
    GRAB/tools/object_meshes/contact_meshes/mug.ply                object meshes, meters

Each ``.npz`` holds 0-d scalars (``gender, sbj_id, obj_name, motion_intent, framerate,
n_frames``) and pickled dicts (``np.load(path, allow_pickle=True)["body"].item()``): ``body``
(``params``: ``transl, global_orient, body_pose, jaw_pose, leye_pose, reye_pose``,
``left/right_hand_pose`` as PCA coefficients, ...; ``vtemp``: the subject mesh path, relative to
the GRAB root), ``object`` (``params``: ``transl, global_orient``; ``object_mesh``), ``table``
(``params``; ``table_mesh``) and ``contact`` (``body`` (T, 10475) and ``object`` (T, N) labels:
0 none, else the touching SMPL-X joint's index + 1). Unpickling runs code: read GRAB files from
its official source only.

Conversion (the conventions of GRAB's own loaders):

- body: SMPL-X with the subject's mesh as ``v_template`` and zero betas (10, as GRAB's
  loaders; ``meta["subject_mesh"]`` names the template, :func:`grab_subject_body` rebuilds the
  body: the generic model with these betas is *not* the subject);
  PCA hand poses plus the model's mean hand pose (``flat_hand_mean=False``, the standard
  model's default); expressions are not modelled. ``translation`` is the pelvis joint's world
  position: SMPL-X ``transl`` plus the pelvis of the subject's rest template.
- object: GRAB places vertices as ``v @ R + transl`` with ``R`` the axis-angle
  ``global_orient`` as a matrix, so the object-to-world rotation is ``R^T``; ``object_pose``
  maps the object's canonical frame (bottom centre at the origin, :mod:`goalgrasp.objects`, as
  :func:`goalgrasp.data.resolve_object` loads ``object_source``) to the world.
- table: the support box is the axis-aligned box of the table mesh at frame 0 (None when the
  sequence has no table or its mesh is missing).
- world: GRAB is z-up, meters, ground z = 0, like goalgrasp: kept as is.

Selection (GOAL, Taheri et al. CVPR 2022), on the object's origin (GRAB ``transl``):

- static grasps (GNet): frames where a right non-thumb finger touches the object (a label in
  41..52 in ``contact.object``), no left finger does (26..40), and the object is 5 mm to 15 cm
  above its frame-0 height and within 10 cm of its frame-0 x/y position.
- motion (MNet): from the motion onset to the grasp frame, the first frame the object is more
  than 4 mm above its frame-0 height; kept only if a right non-thumb finger and no left finger
  touches it there. **Onset**: the first frame from which an elbow's local rotation turns
  faster than 0.42 rad/s over 3 consecutive frame steps; frame 0 if none does (the official
  code thresholds the Frobenius norm of the left elbow's dR/dt at 0.6 /s, about 0.42 rad/s,
  and starts after the third frame above it).
  Downsampled 120 -> 30 fps by keeping every 4th frame counted back from the grasp frame, so
  the grasp frame is the last one.

Split: by object (:data:`GRAB_SPLITS`; every other object is ``"train"``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import roma
import torch
import trimesh

from goalgrasp.body.smplx import SMPLXBody, smplx_params_to_pose
from goalgrasp.body.smplx_file import SMPLX_JOINT_NAMES, find_smplx_model
from goalgrasp.data.sequence import Sequence, save_sequence

__all__ = [
    "GRAB_FPS",
    "GRAB_SPLITS",
    "RIGHT_NON_THUMB_LABELS",
    "LEFT_FINGER_LABELS",
    "GrabSequence",
    "grab_split",
    "list_grab_sequences",
    "grab_subject_body",
    "read_grab_sequence",
    "static_grasp_frames",
    "motion_onset",
    "motion_segment",
    "grab_to_sequences",
    "convert_grab",
]

#: GRAB's capture rate, frames per second.
GRAB_FPS = 120.0
#: The official object split (GOAL); objects not listed are "train".
GRAB_SPLITS: dict[str, tuple[str, ...]] = {
    "test": ("mug", "camera", "binoculars", "apple", "toothpaste"),
    "validation": ("fryingpan", "toothbrush", "elephant", "hand"),
}
#: Contact labels (SMPL-X joint index + 1) of the right index, middle, pinky and ring joints.
RIGHT_NON_THUMB_LABELS = tuple(range(41, 53))
#: Contact labels of every left finger joint (thumb included).
LEFT_FINGER_LABELS = tuple(range(26, 41))

_TOP_KEYS = ("gender", "sbj_id", "obj_name", "body", "object", "contact")
_BODY_PARAMS = ("transl", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose")
_LAYOUT = ("pass the GRAB folder as distributed (it holds grab/s1/*.npz and "
           "tools/subject_meshes, tools/object_meshes)")


@dataclass(eq=False)
class GrabSequence:
    """One GRAB sequence, converted for goalgrasp's SMPL-X backend (world z-up, meters).

    Attributes:
        path: the ``.npz`` file read.
        subject: subject id (``"s1"`` .. ``"s10"``); gender: ``"male"`` or ``"female"``.
        object_name: GRAB object name (``"mug"``); intent: ``motion_intent`` (``"drink"``).
        fps: frame rate of the arrays (GRAB: 120).
        rotations: (T, 55, 3, 3) local joint rotations for :attr:`body` (root: world).
        translation: (T, 3) pelvis joint world positions, meters.
        shape: (num_betas,) zero betas (the subject's template carries the shape).
        object_pose: (T, 4, 4) float64 object-to-world transforms of the canonical object.
        object_transl: (T, 3) float64 GRAB object ``transl`` (the mesh origin), meters.
        contact_body: (T, V) int labels per body vertex (0: none).
        contact_object: (T, N) int labels per object vertex (SMPL-X joint + 1; 0: none).
        object_mesh: the object mesh file; subject_mesh: the subject template file.
        support: the table as ``{"centre": (3,), "size": (3,)}`` (meters), or None.
        body: the subject's :class:`SMPLXBody` (personal template, zero betas).
        flat_hand_mean: whether the mean hand pose was left out of the hand poses.
    """

    path: Path
    subject: str
    gender: str
    object_name: str
    intent: str
    fps: float
    rotations: np.ndarray
    translation: np.ndarray
    shape: np.ndarray
    object_pose: np.ndarray
    object_transl: np.ndarray
    contact_body: np.ndarray
    contact_object: np.ndarray
    object_mesh: Path
    subject_mesh: Path
    support: dict[str, np.ndarray] | None
    body: SMPLXBody
    flat_hand_mean: bool = False

    @property
    def name(self) -> str:
        """Sequence name, the file stem (``"mug_drink_1"``)."""
        return self.path.stem

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.rotations.shape[0])

    @property
    def split(self) -> str:
        """Official split of the object (:func:`grab_split`)."""
        return grab_split(self.object_name)


def grab_split(object_name: str) -> str:
    """``"test"``, ``"validation"`` or ``"train"`` for a GRAB object name (:data:`GRAB_SPLITS`)."""
    for split, names in GRAB_SPLITS.items():
        if object_name in names:
            return split
    return "train"


def _check_root(grab_root: str | os.PathLike) -> Path:
    root = Path(grab_root).expanduser()
    missing = [d for d in ("grab", "tools") if not (root / d).is_dir()]
    if missing:
        raise FileNotFoundError(f"GRAB root {str(root)!r} has no "
                                f"{' or '.join(d + '/' for d in missing)} folder; {_LAYOUT}.")
    return root


def list_grab_sequences(grab_root: str | os.PathLike) -> list[Path]:
    """The ``grab/s*/*.npz`` files under a GRAB root, by subject number then name.

    Raises:
        FileNotFoundError: the root lacks ``grab/`` or ``tools/``.
    """
    root = _check_root(grab_root)

    def key(path: Path) -> tuple:
        digits = "".join(c for c in path.parent.name if c.isdigit())
        return (int(digits) if digits else 0, path.parent.name, path.name)

    return sorted((root / "grab").glob("*/*.npz"), key=key)


def _scalar(value: Any) -> Any:
    value = np.asarray(value)
    return value.item() if value.ndim == 0 else value


def _read_npz(path: Path, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The top-level entries of a GRAB file (dicts unpickled), keys and params checked.

    Entries named in ``skip`` are not loaded (their presence is still checked).
    """
    if not path.is_file():
        raise FileNotFoundError(f"GRAB sequence {str(path)!r} does not exist; check the path.")
    try:
        npz = np.load(path, allow_pickle=True)
    except Exception as exc:  # zipfile and pickle raise many types
        raise ValueError(f"{path}: not a readable GRAB .npz ({type(exc).__name__}: {exc}); "
                         "re-extract it from the GRAB archive.") from exc
    with npz:
        missing = [k for k in _TOP_KEYS if k not in npz.files]
        if missing:
            raise ValueError(f"{path}: not a GRAB sequence, missing keys {missing} (has "
                             f"{sorted(npz.files)}); re-extract it from the GRAB archive.")
        data = {k: _scalar(npz[k]) for k in npz.files if k not in skip}
    problems = []
    needed = {"body": ("params", "vtemp"), "object": ("params", "object_mesh"),
              "contact": ("body", "object")}
    for name, needs in needed.items():
        if name in skip:
            continue
        entry = data[name]
        if not isinstance(entry, dict):
            problems.append(f"{name} (not a dict)")
            continue
        problems += [f"{name}.{k}" for k in needs if k not in entry]
    if not problems:
        params, obj = data["body"]["params"], data["object"]["params"]
        problems += [f"body.params.{k}" for k in _BODY_PARAMS if k not in params]
        problems += [f"object.params.{k}" for k in ("transl", "global_orient") if k not in obj]
    if problems:
        raise ValueError(f"{path}: malformed GRAB sequence, missing {problems}; re-extract it "
                         "from the GRAB archive.")
    return data


def _meshes(root: Path, path: Path, data: dict[str, Any]) -> tuple[Path, Path]:
    """(subject mesh, object mesh) of a sequence's entries."""
    subject, gender, name = str(data["sbj_id"]), str(data["gender"]), str(data["obj_name"])
    subject_mesh = _mesh_path(root, data["body"]["vtemp"], f"tools/subject_meshes/{gender}",
                              f"{subject}.ply", f"subject mesh of {subject} ({path.name})")
    object_mesh = _mesh_path(root, data["object"]["object_mesh"],
                             "tools/object_meshes/contact_meshes", f"{name}.ply",
                             f"object mesh of {name!r} ({path.name})")
    return subject_mesh, object_mesh


def _mesh_path(root: Path, given: str, folder: str, fallback: str, what: str) -> Path:
    """Resolve a mesh path stored in a GRAB file (relative to the root, or to ``folder``)."""
    given = str(given).replace("\\", "/")
    candidates = [Path(given)] if os.path.isabs(given) else []
    candidates += [root / given, root / folder / given]
    if "tools/" in given:
        candidates.append(root / given[given.index("tools/"):])
    candidates.append(root / folder / fallback)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{what} not found (the file names {given!r}; looked under {root} "
                            f"and for {root / folder / fallback}); extract GRAB's "
                            f"{folder.split('/')[1]} archive into {root / 'tools'}.")


def _load_mesh(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        raise ValueError(f"cannot read mesh {str(path)!r} ({type(exc).__name__}: {exc}); "
                         "re-extract it from the GRAB archive.") from exc
    if len(getattr(mesh, "faces", ())) == 0:
        raise ValueError(f"mesh {str(path)!r} is empty; re-extract it from the GRAB archive.")
    return mesh


def grab_subject_body(
    model_dir_or_file: str | os.PathLike | None,
    subject_mesh: str | os.PathLike,
    gender: str,
    dtype: torch.dtype = torch.float32,
    num_betas: int = 10,
) -> SMPLXBody:
    """The SMPL-X body of one GRAB subject: the gendered model with the personal template.

    Args:
        model_dir_or_file: a SMPL-X model file, or a folder holding ``SMPLX_<GENDER>.npz``
            (:func:`goalgrasp.body.smplx_file.find_smplx_model`; None: its default places).
        subject_mesh: the subject's template mesh (``tools/subject_meshes/male/s1.ply``),
            SMPL-X's own frame (y-up), meters, the model's vertex order.
        gender: ``"male"``, ``"female"`` or ``"neutral"``.
        dtype: float dtype of the body.
        num_betas: betas of the body (left at zero on the template; GRAB's loaders use 10).
    Raises:
        FileNotFoundError: no model file (the backend's message: where to get and put it).
        ValueError: the mesh's vertex count is not the model's.
    """
    model = find_smplx_model(model_dir_or_file, gender)
    vertices = np.asarray(_load_mesh(Path(subject_mesh)).vertices, dtype=np.float64)
    with np.load(model) as data:
        count = data["v_template"].shape[0] if "v_template" in data.files else None
    if count is not None and vertices.shape[0] != count:
        raise ValueError(f"subject mesh {str(subject_mesh)!r} has {vertices.shape[0]} vertices "
                         f"but the SMPL-X model {model.name} has {count}; use GRAB's subject "
                         "meshes with the official SMPL-X model files.")
    return SMPLXBody(model, num_betas=num_betas, v_template=vertices, dtype=dtype,
                     gender=gender)


def _support(root: Path, table: Any) -> dict[str, np.ndarray] | None:
    if not isinstance(table, dict) or "params" not in table:
        return None
    try:
        path = _mesh_path(root, table.get("table_mesh", "table.ply"),
                          "tools/object_meshes/contact_meshes", "table.ply", "table mesh")
        vertices = np.asarray(_load_mesh(path).vertices, dtype=np.float64)
    except (FileNotFoundError, ValueError):
        return None
    params = table["params"]
    rot = roma.rotvec_to_rotmat(torch.as_tensor(np.asarray(params["global_orient"][0],
                                                           dtype=np.float64))).numpy()
    world = vertices @ rot + np.asarray(params["transl"][0], dtype=np.float64)
    lo, hi = world.min(0), world.max(0)
    return {"centre": (lo + hi) / 2, "size": hi - lo}


def read_grab_sequence(
    npz_path: str | os.PathLike,
    grab_root: str | os.PathLike,
    model_dir_or_file: str | os.PathLike | None,
    *,
    body: SMPLXBody | None = None,
    dtype: torch.dtype = torch.float32,
    flat_hand_mean: bool = False,
) -> GrabSequence:
    """Read one GRAB ``.npz`` and convert its parameters (module docstring for the facts).

    Args:
        npz_path: the sequence file (``GRAB/grab/s1/mug_drink_1.npz``).
        grab_root: the GRAB folder (holding ``grab/`` and ``tools/``).
        model_dir_or_file: SMPL-X model file or folder (see :func:`grab_subject_body`).
        body: the subject's body if already built (:func:`grab_subject_body`), else built.
        dtype: dtype of the body built and of ``rotations`` / ``translation``.
        flat_hand_mean: True leaves the model's mean hand pose out (GRAB's loaders add it).
    Raises:
        FileNotFoundError: root layout, sequence, subject mesh, object mesh or SMPL-X model
            missing (one line saying where to put it).
        ValueError: a malformed file (missing keys or parameters, wrong frame counts).
    """
    root = _check_root(grab_root)
    path = Path(npz_path)
    data = _read_npz(path)
    subject, gender = str(data["sbj_id"]), str(data["gender"])
    object_name = str(data["obj_name"])
    subject_mesh, object_mesh = _meshes(root, path, data)
    if body is None:
        body = grab_subject_body(model_dir_or_file, subject_mesh, gender, dtype)
    params = data["body"]["params"]
    frames = int(np.asarray(params["transl"]).shape[0])
    obj = data["object"]["params"]
    contact = data["contact"]
    sizes = {"object.params.transl": np.shape(obj["transl"]),
             "object.params.global_orient": np.shape(obj["global_orient"]),
             "contact.body": np.shape(contact["body"]),
             "contact.object": np.shape(contact["object"])}
    wrong = [f"{k} {s}" for k, s in sizes.items() if len(s) != 2 or s[0] != frames]
    if wrong:
        raise ValueError(f"{path}: malformed GRAB sequence, {frames} body frames but "
                         f"{', '.join(wrong)}; re-extract it from the GRAB archive.")
    try:
        rotations, translation = smplx_params_to_pose(
            body, params["global_orient"], params["body_pose"], params["transl"],
            np.zeros((1, body.shape_dim)), jaw_pose=params.get("jaw_pose"),
            leye_pose=params.get("leye_pose"), reye_pose=params.get("reye_pose"),
            left_hand_pose=params["left_hand_pose"], right_hand_pose=params["right_hand_pose"],
            hand_pca=True, flat_hand_mean=flat_hand_mean)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: malformed GRAB body parameters ({exc})") from None
    raw = _load_mesh(object_mesh)
    used = np.asarray(raw.vertices, dtype=np.float64)[np.unique(np.asarray(raw.faces))]
    lo, hi = used.min(0), used.max(0)
    bottom = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    rot = roma.rotvec_to_rotmat(torch.as_tensor(np.asarray(obj["global_orient"],
                                                           dtype=np.float64))).numpy()
    to_world = rot.swapaxes(-1, -2)  # GRAB: v_world = v @ R + t
    transl = np.asarray(obj["transl"], dtype=np.float64)
    pose = np.zeros((frames, 4, 4))
    pose[:, :3, :3] = to_world
    pose[:, :3, 3] = transl + to_world @ bottom
    pose[:, 3, 3] = 1.0
    return GrabSequence(
        path=path, subject=subject, gender=gender, object_name=object_name,
        intent=str(data.get("motion_intent", "")), fps=float(data.get("framerate", GRAB_FPS)),
        rotations=rotations.detach().cpu().numpy(),
        translation=translation.detach().cpu().numpy(),
        shape=np.zeros(body.shape_dim), object_pose=pose, object_transl=transl,
        contact_body=np.asarray(contact["body"]), contact_object=np.asarray(contact["object"]),
        object_mesh=object_mesh, subject_mesh=subject_mesh,
        support=_support(root, data.get("table")), body=body, flat_hand_mean=flat_hand_mean)


def _hand_contacts(seq: GrabSequence) -> tuple[np.ndarray, np.ndarray]:
    """(T,) bools: a right non-thumb finger touches the object; no left finger does."""
    labels = seq.contact_object
    right = np.isin(labels, RIGHT_NON_THUMB_LABELS).any(axis=1)
    left = np.isin(labels, LEFT_FINGER_LABELS).any(axis=1)
    return right, ~left


def static_grasp_frames(
    seq: GrabSequence, lift_min: float = 0.005, lift_max: float = 0.15, max_xy: float = 0.10
) -> np.ndarray:
    """Frames holding a static right-hand grasp, GOAL's GNet selection (module docstring).

    Args:
        seq: the sequence.
        lift_min, lift_max: the object's origin must be this far above its frame-0 height
            (strictly between), meters.
        max_xy: and closer than this to its frame-0 x/y position, meters.
    Returns:
        (K,) int64 frame indices, increasing.
    """
    rise = seq.object_transl[:, 2] - seq.object_transl[0, 2]
    drift = np.linalg.norm(seq.object_transl[:, :2] - seq.object_transl[0, :2], axis=1)
    right, no_left = _hand_contacts(seq)
    keep = (rise > lift_min) & (rise < lift_max) & (drift < max_xy) & right & no_left
    return np.flatnonzero(keep).astype(np.int64)


def motion_onset(
    seq: GrabSequence, before: int | None = None,
    joints: tuple[str, ...] = ("left_elbow", "right_elbow"), speed: float = 0.42, steps: int = 3,
) -> int:
    """First frame from which an elbow turns faster than ``speed`` for ``steps`` frame steps.

    Args:
        seq: the sequence.
        before: search frames before this one only (default: all).
        joints: SMPL-X joints whose local rotations are watched (any one suffices). The
            official code watches ``body_pose[17]``, the left elbow; the right one reaches.
        speed: angular speed threshold, rad/s (geodesic angle between consecutive frames
            times the frame rate).
        steps: consecutive frame steps that must all exceed it.
    Returns:
        The onset frame, or 0 when no watched joint moves that fast.
    """
    ids = [SMPLX_JOINT_NAMES.index(j) for j in joints]
    rot = seq.rotations[:, ids].astype(np.float64)  # (T, n, 3, 3)
    cos = (np.einsum("tnij,tnij->tn", rot[:-1], rot[1:]) - 1.0) / 2.0
    fast = (np.arccos(np.clip(cos, -1.0, 1.0)) * seq.fps > speed).any(axis=1)  # step t -> t+1
    limit = len(fast) if before is None else min(len(fast), before)
    for t in range(max(0, limit - steps + 1)):
        if fast[t:t + steps].all():
            return t
    return 0


def motion_segment(seq: GrabSequence, rise: float = 0.004, **onset: Any) -> tuple[int, int] | None:
    """GOAL's MNet segment: (onset, grasp frame), both included, at the sequence's rate.

    The grasp frame is the first frame the object's origin is more than ``rise`` meters above
    its frame-0 height; ``onset`` options go to :func:`motion_onset`.

    Returns:
        (start, end) frame indices, or None when the object never rises, the grasp frame
        lacks a right non-thumb finger contact or has a left finger contact, or start >= end.
    """
    lifted = np.flatnonzero(seq.object_transl[:, 2] - seq.object_transl[0, 2] > rise)
    if lifted.size == 0:
        return None
    end = int(lifted[0])
    right, no_left = _hand_contacts(seq)
    if not (right[end] and no_left[end]):
        return None
    start = motion_onset(seq, before=end, **onset)
    return (start, end) if start < end else None


def _sequence(seq: GrabSequence, frames: np.ndarray, fps: float, kind: str, contact_ids,
              extra: dict[str, Any]) -> Sequence:
    meta = {"source": "grab", "kind": kind, "subject": seq.subject, "gender": seq.gender,
            "intent": seq.intent, "sequence": seq.name, "source_fps": seq.fps,
            "source_frames": frames.tolist(), "subject_mesh": str(seq.subject_mesh),
            "smplx_model": seq.body.model_path.name, "flat_hand_mean": seq.flat_hand_mean,
            "licence": "derived from GRAB (non-commercial): do not redistribute", **extra}
    return Sequence(
        fps=fps, body_model="smplx", shape=seq.shape, rotations=seq.rotations[frames],
        translation=seq.translation[frames], object_source=str(seq.object_mesh),
        object_name=seq.object_name, object_pose=seq.object_pose[frames],
        grasp_frame=len(frames) - 1, contact=seq.contact_body[frames][:, contact_ids] > 0,
        support=seq.support, split=seq.split, meta=meta)


def grab_to_sequences(
    seq: GrabSequence, kind: Literal["gnet", "mnet"] = "gnet", body: SMPLXBody | None = None,
    *, stride: int = 1, fps: float = 30.0,
) -> list[Sequence]:
    """Goalgrasp :class:`~goalgrasp.data.sequence.Sequence` objects from a GRAB sequence.

    Args:
        seq: the sequence (:func:`read_grab_sequence`).
        kind: ``"gnet"``: one T = 1 sequence per :func:`static_grasp_frames` frame (every
            ``stride``-th); ``"mnet"``: the :func:`motion_segment` at ``fps`` (at most one).
        body: the body whose ``regions.right_hand`` orders ``contact`` (default ``seq.body``).
        stride: keep every ``stride``-th selected GNet frame.
        fps: MNet output rate; the source rate must be a multiple of it.
    Returns:
        The sequences (empty when nothing is selected); ``meta["source_frames"]`` holds the
        source frame indices.
    """
    if kind not in ("gnet", "mnet"):
        raise ValueError(f"kind must be 'gnet' or 'mnet', got {kind!r}.")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be a positive int, got {stride!r}.")
    contact_ids = (body or seq.body).regions.right_hand.cpu().numpy()
    if kind == "gnet":
        return [_sequence(seq, np.array([t]), fps, kind, contact_ids, {})
                for t in static_grasp_frames(seq)[::stride]]
    step = seq.fps / fps
    if not (fps > 0 and step >= 1 and math.isclose(step, round(step), abs_tol=1e-6)):
        raise ValueError(f"cannot downsample {seq.fps:g} fps to {fps:g} fps: the source rate "
                         "must be a whole multiple of fps (GRAB: 120 -> 30).")
    segment = motion_segment(seq)
    if segment is None:
        return []
    start, end = segment
    frames = np.arange(end, start - 1, -round(step))[::-1]
    return [_sequence(seq, frames, fps, kind, contact_ids, {"segment": [start, end]})]


def convert_grab(
    grab_root: str | os.PathLike,
    model_path: str | os.PathLike | None,
    out_dir: str | os.PathLike,
    kind: Literal["gnet", "mnet"] = "gnet",
    stride: int = 1,
    progress: bool = True,
    dtype: torch.dtype = torch.float32,
) -> dict[str, Any]:
    """Convert every GRAB sequence to ``out_dir/{split}/{subject}_{name}_{k}.npz`` files.

    ``k`` is the source (120 fps) frame of a GNet grasp, or the first source frame kept in an
    MNet segment. Every file is first checked for keys, meshes and a SMPL-X model (nothing is
    written if one fails); then each GRAB sequence's files are written all or none (every file
    atomically; on an error the files of the sequence being written are removed, those of
    finished sequences stay whole).

    Args:
        grab_root: the GRAB folder; model_path: SMPL-X model file or folder (per gender).
        out_dir: output folder (created); kind, stride: as :func:`grab_to_sequences`.
        progress: show a tqdm bar; dtype: body dtype.
    Returns:
        Summary counts: ``sequences`` read, ``converted`` (with output), ``skipped`` (none
        selected), ``files`` per split, ``frames`` written, and the settings.
    """
    from tqdm import tqdm

    if kind not in ("gnet", "mnet"):
        raise ValueError(f"kind must be 'gnet' or 'mnet', got {kind!r}.")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be a positive int, got {stride!r}.")
    root = _check_root(grab_root)
    paths = list_grab_sequences(root)
    if not paths:
        raise FileNotFoundError(f"no sequences under {root / 'grab'} (expected grab/s1/*.npz); "
                                f"{_LAYOUT}.")
    subjects = {}
    for path in paths:  # fail before writing anything (the contact arrays are not loaded)
        data = _read_npz(path, skip=("contact", "table", "lhand", "rhand"))
        subject_mesh, _ = _meshes(root, path, data)
        find_smplx_model(model_path, str(data["gender"]))
        subjects[path] = (subject_mesh, str(data["gender"]))
    out = Path(out_dir)
    files = {"train": 0, "validation": 0, "test": 0}
    summary: dict[str, Any] = {"sequences": len(paths), "converted": 0, "skipped": 0,
                               "files": files, "frames": 0, "kind": kind, "stride": stride,
                               "out": str(out)}
    bodies: dict[tuple[Path, str], SMPLXBody] = {}
    with tqdm(paths, desc=f"GRAB -> {kind}", unit="seq", disable=not progress) as bar:
        for path in bar:
            key = subjects[path]
            if key not in bodies:
                bodies[key] = grab_subject_body(model_path, *key, dtype=dtype)
            seq = read_grab_sequence(path, root, model_path, body=bodies[key])
            sequences = grab_to_sequences(seq, kind, stride=stride)
            if not sequences:
                summary["skipped"] += 1
                continue
            folder = out / seq.split
            folder.mkdir(parents=True, exist_ok=True)
            written: list[Path] = []
            try:
                for item in sequences:
                    name = f"{seq.subject}_{seq.name}_{item.meta['source_frames'][0]}.npz"
                    written.append(save_sequence(folder / name, item))
            except BaseException:
                for done in written:
                    done.unlink(missing_ok=True)
                raise
            summary["converted"] += 1
            files[seq.split] += len(written)
            summary["frames"] += sum(item.num_frames for item in sequences)
            bar.set_postfix(files=sum(files.values()))
    return summary

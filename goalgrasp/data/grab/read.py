"""Reading GRAB (Taheri et al., ECCV 2020) sequences as SMPL-X poses (DESIGN §8).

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

Split: by object (:data:`GRAB_SPLITS`; every other object is ``"train"``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import trimesh

from goalgrasp.body.smplx import SMPLXBody, smplx_params_to_pose
from goalgrasp.body.smplx_file import find_smplx_model
from goalgrasp.rotation_maps import rotvec_to_rotmat

__all__ = [
    "GRAB_FPS",
    "GRAB_SPLITS",
    "GrabSequence",
    "grab_split",
    "list_grab_sequences",
    "grab_subject_body",
    "read_grab_sequence",
]

#: GRAB's capture rate, frames per second.
GRAB_FPS = 120.0
#: The official object split (GOAL); objects not listed are "train".
GRAB_SPLITS: dict[str, tuple[str, ...]] = {
    "test": ("mug", "camera", "binoculars", "apple", "toothpaste"),
    "validation": ("fryingpan", "toothbrush", "elephant", "hand"),
}

_TOP_KEYS = ("gender", "sbj_id", "obj_name", "body", "object", "contact")
_BODY_PARAMS = ("transl", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose")
LAYOUT_HINT = ("pass the GRAB folder as distributed (it holds grab/s1/*.npz and "
               "tools/subject_meshes, tools/object_meshes)")
"""How a GRAB root must look, for error messages."""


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


def check_root(grab_root: str | os.PathLike) -> Path:
    """The GRAB root as a Path; FileNotFoundError when it lacks ``grab/`` or ``tools/``."""
    root = Path(grab_root).expanduser()
    missing = [d for d in ("grab", "tools") if not (root / d).is_dir()]
    if missing:
        raise FileNotFoundError(f"GRAB root {str(root)!r} has no "
                                f"{' or '.join(d + '/' for d in missing)} folder; {LAYOUT_HINT}.")
    return root


def list_grab_sequences(grab_root: str | os.PathLike) -> list[Path]:
    """The ``grab/s*/*.npz`` files under a GRAB root, by subject number then name.

    Raises:
        FileNotFoundError: the root lacks ``grab/`` or ``tools/``.
    """
    root = check_root(grab_root)

    def key(path: Path) -> tuple:
        digits = "".join(c for c in path.parent.name if c.isdigit())
        return (int(digits) if digits else 0, path.parent.name, path.name)

    return sorted((root / "grab").glob("*/*.npz"), key=key)


def _scalar(value: Any) -> Any:
    value = np.asarray(value)
    return value.item() if value.ndim == 0 else value


def read_npz(path: Path, skip: tuple[str, ...] = ()) -> dict[str, Any]:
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


def sequence_meshes(root: Path, path: Path, data: dict[str, Any]) -> tuple[Path, Path]:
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
    rot = rotvec_to_rotmat(torch.as_tensor(np.asarray(params["global_orient"][0],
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
    root = check_root(grab_root)
    path = Path(npz_path)
    data = read_npz(path)
    subject, gender = str(data["sbj_id"]), str(data["gender"])
    object_name = str(data["obj_name"])
    subject_mesh, object_mesh = sequence_meshes(root, path, data)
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
    rot = rotvec_to_rotmat(torch.as_tensor(np.asarray(obj["global_orient"],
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


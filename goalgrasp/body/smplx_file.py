"""Finding and reading a user's SMPL-X model file (``SMPLX_NEUTRAL.npz`` and its kin).

SMPL-X (Pavlakos et al., CVPR 2019) is licensed for non-commercial use only, so goalgrasp never
ships nor downloads its model files: users register at https://smpl-x.is.tue.mpg.de and bring
their own. This module only locates such a file and checks its arrays; the maths lives in
:mod:`goalgrasp.body.smplx`.

File layout (``numpy.savez``; the SMPL-X frame is y-up, the body faces +z, +x is its left,
meters):

======================  ==============  =================================================
key                     shape           meaning
======================  ==============  =================================================
``v_template``          (V, 3)          rest-pose template vertices
``f``                   (F, 3)          triangles (any integer dtype)
``J_regressor``         (55, V)         joints as linear combinations of the vertices
``weights``             (V, 55)         linear-blend-skinning weights (rows sum to 1)
``kintree_table``       (2, 55)         row 0: parent of each joint (root: -1 or 2**32-1)
``shapedirs``           (V, 3, 400)     300 shape then 100 expression blend shapes
                                        (older v1.0 files: 20 = 10 shape + 10 expression)
``posedirs``            (V, 3, 486)     pose correctives, one per entry of (R_j - I),
                                        joints 1..54, each 3x3 flattened row-major
``hands_componentsl/r`` (45, 45)        PCA components (rows) of each hand's 15x3 pose
``hands_meanl/r``       (45,)           mean hand pose (axis-angle)
======================  ==============  =================================================
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from goalgrasp.body.regions import FINGERS, cache_dir
from goalgrasp.body.roles import JointRoles
from goalgrasp.body.skinning import kinematic_levels

__all__ = [
    "SMPLX_JOINT_NAMES",
    "SMPLX_PARENTS",
    "SMPLX_ROLES",
    "SMPLX_GENDERS",
    "SMPLXArrays",
    "find_smplx_model",
    "load_smplx_file",
]

_FINGER_JOINTS = [f"{f}{i}" for f in ("index", "middle", "pinky", "ring", "thumb")
                  for i in (1, 2, 3)]

#: The 55 SMPL-X joints in the model's order.
SMPLX_JOINT_NAMES: list[str] = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "jaw", "left_eye_smplhf", "right_eye_smplhf",
    *[f"left_{j}" for j in _FINGER_JOINTS],
    *[f"right_{j}" for j in _FINGER_JOINTS],
]

#: Parent of each SMPL-X joint (root: -1); the kinematic tree every SMPL-X file shares.
SMPLX_PARENTS: list[int] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
    20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
]



def _smplx_side(side: str) -> dict[str, tuple[str, ...]]:
    def j(name: str) -> tuple[str, ...]:
        return (f"{side}_{name}",)

    return {
        "pelvis_half": (), "leg": (*j("hip"), *j("knee"), *j("ankle"), *j("foot")),
        "hip": j("hip"), "knee": j("knee"), "ankle": j("ankle"), "toes": j("foot"),
        "arm": (*j("collar"), *j("shoulder"), *j("elbow"), *j("wrist")),
        "clavicle": j("collar"), "shoulder": j("shoulder"), "elbow": j("elbow"),
        "forearm": j("elbow"), "wrist": j("wrist"), "palm": (),
        **{f: tuple(f"{side}_{f}{i}" for i in (1, 2, 3)) for f in FINGERS},
        "eye": j("eye_smplhf"),
    }


#: The joint roles of SMPL-X (``left_`` / ``right_`` joints; ``*_foot`` is the ball of the foot,
#: SMPL-X's one toe joint; no pelvis halves, metacarpals nor twist bones).
SMPLX_ROLES = JointRoles(
    "smplx", tuple(SMPLX_JOINT_NAMES), _smplx_side("left"), _smplx_side("right"),
    {"root": ("pelvis",), "spine": ("spine1", "spine2", "spine3"), "neck": ("neck",),
     "head": ("head",), "jaw": ("jaw",)})

SMPLX_GENDERS = ("neutral", "male", "female")

_NUM_JOINTS = 55
#: shapedirs width -> number of shape (not expression) components.
_SHAPE_LAYOUTS = {400: 300, 20: 10}

_WHERE_TO_GET = (
    "SMPL-X is not shipped with goalgrasp (non-commercial licence): register at "
    "https://smpl-x.is.tue.mpg.de, accept its licence, download the SMPL-X model (.npz), then "
    "pass --smplx-model PATH, or put {name} in $GOALGRASP_SMPLX_DIR or {cache}."
)


def find_smplx_model(path: str | os.PathLike | None = None, gender: str = "neutral") -> Path:
    """Locate a SMPL-X model file.

    Resolution order: ``path`` if given (a file, or a folder holding ``SMPLX_<GENDER>.npz``
    directly or in a ``smplx/`` subfolder); otherwise ``$GOALGRASP_SMPLX_DIR/SMPLX_<GENDER>.npz``,
    then ``<cache>/smplx/SMPLX_<GENDER>.npz`` with ``<cache>`` = ``$GOALGRASP_CACHE_DIR`` or
    ``~/.cache/goalgrasp``.

    Args:
        path: explicit file or folder (e.g. the CLI's ``--smplx-model``), or None.
        gender: "neutral", "male" or "female" (selects the file name in a folder).
    Returns:
        the path of an existing file.
    Raises:
        FileNotFoundError: one line saying where it looked, where to get the model and where
            to put it.
    """
    if gender not in SMPLX_GENDERS:
        raise ValueError(f"gender must be one of {list(SMPLX_GENDERS)}, got {gender!r}.")
    name = f"SMPLX_{gender.upper()}.npz"
    cache = cache_dir() / "smplx"
    if path is not None:
        given = Path(path).expanduser()
        candidates = [given / name, given / "smplx" / name] if given.is_dir() else [given]
    else:
        candidates = []
        env = os.environ.get("GOALGRASP_SMPLX_DIR")
        if env:
            candidates.append(Path(env).expanduser() / name)
        candidates.append(cache / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    looked = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"SMPL-X model file not found (looked for {looked}). "
        + _WHERE_TO_GET.format(name=name, cache=cache)
    )


@dataclass
class SMPLXArrays:
    """The checked arrays of one SMPL-X file, in the file's own (y-up, +z-facing) frame.

    Attributes:
        v_template: (V, 3) float64 template vertices, meters.
        faces: (F, 3) int64 triangles.
        j_regressor: (55, V) float64 joint regressor.
        weights: (V, 55) float64 skinning weights.
        parents: (55,) parent of each joint, root -1.
        shapedirs: (V, 3, num_shape) float64 shape blend shapes (expression ones dropped).
        posedirs: (V, 3, 486) float64 pose correctives.
        hands_components: {"left", "right"} -> (45, 45) float64 PCA components (rows).
        hands_mean: {"left", "right"} -> (45,) float64 mean hand pose (axis-angle).
    """

    v_template: np.ndarray
    faces: np.ndarray
    j_regressor: np.ndarray
    weights: np.ndarray
    parents: list[int]
    shapedirs: np.ndarray
    posedirs: np.ndarray
    hands_components: dict[str, np.ndarray]
    hands_mean: dict[str, np.ndarray]

    @property
    def num_shape(self) -> int:
        """Number of shape components the file holds (300, or 10 for v1.0 files)."""
        return int(self.shapedirs.shape[2])


_REQUIRED = ("v_template", "f", "J_regressor", "weights", "kintree_table", "shapedirs",
             "posedirs", "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".pkl":
        raise ValueError(
            f"{path}: goalgrasp reads the .npz SMPL-X files, not the .pkl ones; download the "
            "npz version from https://smpl-x.is.tue.mpg.de."
        )
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a readable .npz file ({err}); download the SMPL-X "
                         "model (.npz) again from https://smpl-x.is.tue.mpg.de.") from None
    with data:
        missing = [k for k in _REQUIRED if k not in data.files]
        if missing:
            raise ValueError(f"{path} is not a SMPL-X model file: it lacks the keys {missing} "
                             f"(has {sorted(data.files)}); pass an SMPLX_*.npz model file from "
                             "https://smpl-x.is.tue.mpg.de.")
        out = {}
        for key in _REQUIRED:
            try:
                out[key] = np.asarray(data[key])
            except ValueError:
                raise ValueError(f"{path}: key {key!r} holds pickled objects (e.g. a sparse "
                                 "matrix); store it as a dense array.") from None
    return out


def load_smplx_file(path: str | os.PathLike) -> SMPLXArrays:
    """Read and check a SMPL-X ``.npz`` model file (module docstring for the layout).

    Raises:
        ValueError: naming the missing keys, or each array whose shape or values are wrong.
    """
    path = Path(path)
    raw = _read_npz(path)
    rows = raw["J_regressor"].shape[0] if raw["J_regressor"].ndim == 2 else -1
    kind = {24: "an SMPL model", 52: "an SMPL+H model"}.get(rows)
    if kind is not None:
        raise ValueError(f"{path} has {rows} joints ({kind}), SMPL-X has {_NUM_JOINTS}; pass an "
                         "SMPL-X model file (SMPLX_*.npz from https://smpl-x.is.tue.mpg.de).")
    num_v = raw["v_template"].shape[0] if raw["v_template"].ndim == 2 else -1
    num_s = raw["shapedirs"].shape[-1] if raw["shapedirs"].ndim == 3 else -1
    expected = {
        "v_template": (num_v, 3), "f": (None, 3), "J_regressor": (_NUM_JOINTS, num_v),
        "weights": (num_v, _NUM_JOINTS), "kintree_table": (2, _NUM_JOINTS),
        "shapedirs": (num_v, 3, num_s), "posedirs": (num_v, 3, 9 * (_NUM_JOINTS - 1)),
        "hands_componentsl": (45, 45), "hands_componentsr": (45, 45),
        "hands_meanl": (45,), "hands_meanr": (45,),
    }
    wrong = []
    for key, shape in expected.items():
        got = raw[key].shape
        if len(got) != len(shape) or any(
            e is not None and g != e for g, e in zip(got, shape, strict=True)
        ):
            readable = "(" + ", ".join("*" if e is None else str(e) for e in shape) + ")"
            wrong.append(f"{key} {got} (expected {readable})")
    if num_v <= 0:
        wrong.insert(0, f"v_template {raw['v_template'].shape} (expected (V, 3))")
    if wrong:
        raise ValueError(f"{path}: wrong SMPL-X array shapes: {'; '.join(wrong)}; pass an "
                         "SMPL-X model file (SMPLX_*.npz from https://smpl-x.is.tue.mpg.de).")
    if num_s not in _SHAPE_LAYOUTS:
        raise ValueError(f"{path}: shapedirs has {num_s} components; expected one of "
                         f"{sorted(_SHAPE_LAYOUTS)} (shape then expression blend shapes).")
    for key, arr in raw.items():
        if key in ("f", "kintree_table"):
            if not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"{path}: {key} must hold integers, got {arr.dtype}.")
        elif not np.issubdtype(arr.dtype, np.floating) or not np.isfinite(arr).all():
            raise ValueError(f"{path}: {key} must hold finite floats (dtype {arr.dtype}).")
    faces = raw["f"].astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= num_v):
        raise ValueError(f"{path}: f indexes vertices outside [0, {num_v}).")
    sums = raw["weights"].sum(axis=1)
    if np.abs(sums - 1.0).max() > 1e-2:
        raise ValueError(f"{path}: skinning weights must sum to 1 per vertex (found sums from "
                         f"{sums.min():.3g} to {sums.max():.3g}).")
    parents = [int(p) for p in raw["kintree_table"][0].astype(np.int64)]
    if parents[0] < 0 or parents[0] >= _NUM_JOINTS:
        parents[0] = -1  # the root is stored as -1 or as 2**32 - 1 (uint32 -1)
    if parents != SMPLX_PARENTS:
        diff = [j for j in range(_NUM_JOINTS) if parents[j] != SMPLX_PARENTS[j]]
        raise ValueError(f"{path}: kintree_table is not the SMPL-X tree (joints {diff} have "
                         f"parents {[parents[j] for j in diff]}, expected "
                         f"{[SMPLX_PARENTS[j] for j in diff]}).")
    kinematic_levels(parents)
    f64 = lambda key: raw[key].astype(np.float64, copy=False)  # noqa: E731
    return SMPLXArrays(
        v_template=f64("v_template"),
        faces=faces,
        j_regressor=f64("J_regressor"),
        weights=f64("weights"),
        parents=parents,
        shapedirs=f64("shapedirs")[:, :, : _SHAPE_LAYOUTS[num_s]],
        posedirs=f64("posedirs"),
        hands_components={"left": f64("hands_componentsl"), "right": f64("hands_componentsr")},
        hands_mean={"left": f64("hands_meanl"), "right": f64("hands_meanr")},
    )

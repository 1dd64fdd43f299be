"""The Anny body backend (default): PyPI ``anny`` (Apache-2.0 code, CC0 MakeHuman assets).

Rig choice: ``anny-notoes`` (76 bones). The full ``anny`` rig adds 28 toe bones (14 per foot),
27 % of the pose vector, that neither grasping nor the corpus' planted feet use; SMPL-X, the
paper's model, has one toe joint per foot, so neither rig maps one to one anyway. Dropping them
keeps the networks' pose vectors smaller; the toe vertices follow the foot bone. Topology
``anny``: 13,718 vertices, 27,420 triangles, watertight.

We use anny for what it owns (the phenotype blend shapes, bone heads and skinning weights) and
pose with the project's own FK and sparse LBS (``skinning.py``): this equals anny's
``local-ref`` parameterisation (tested), lets training skin only a vertex subset (DESIGN §10),
and never imports NVIDIA warp, which prints on start-up. anny's data is read once into the
project's cache (:mod:`goalgrasp.body.anny_pack`), so generating never imports anny itself
(its import costs 1.3 s, through roma and ``torch._dynamo``).

Shape: the 6 phenotype values ``(gender, age, muscle, weight, height, proportions)`` in [0, 1]
(:data:`PHENOTYPES`); gender 0 is male, 1 female; age 2/3 is anny's "young" adult anchor and
1 its "old" anchor.
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path

import numpy as np
import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.anny_pack import load_pack, phenotype_coefficients
from goalgrasp.body.base import BodyModel, RestState
from goalgrasp.body.regions import FINGERS, VertexRegions, load_or_compute_regions
from goalgrasp.body.roles import JointRoles
from goalgrasp.rotation_maps import special_procrustes

__all__ = ["AnnyBody", "PHENOTYPES", "ANNY_RIG", "ANNY_TOE_BONES", "anny_cache_dir", "anny_roles",
           "load_anny_model"]

logger = logging.getLogger(__name__)

ANNY_RIG = "anny-notoes"
PHENOTYPES = ("gender", "age", "muscle", "weight", "height", "proportions")
#: An average adult (about 1.72 m): gender between male and female, "young" adult age.
DEFAULT_PHENOTYPE = (0.5, 0.72, 0.5, 0.5, 0.5, 0.5)

#: The toe bones of anny's full rig (``rig="anny"``), per side; ``anny-notoes`` has none.
ANNY_TOE_BONES = ("toe1-1", "toe1-2", *(f"toe{t}-{s}" for t in range(2, 6) for s in (1, 2, 3)))


def anny_roles(joint_names: list[str]) -> JointRoles:
    """The :class:`~goalgrasp.body.roles.JointRoles` of an anny rig (``anny-notoes`` or the
    full ``anny`` with its toe bones): ``.L`` / ``.R`` bones are the left / right ones;
    ``finger1`` is the thumb, ``finger2`` to ``finger5`` index to pinky, ``metacarpal1`` to
    ``metacarpal4`` the palm (index to pinky); ``upperleg02``, ``lowerleg02``, ``upperarm02``
    and ``lowerarm02`` are twist bones, ``shoulder01`` the scapula."""
    present = set(joint_names)

    def side(s: str) -> dict[str, tuple[str, ...]]:
        toes = tuple(f"{t}.{s}" for t in ANNY_TOE_BONES if f"{t}.{s}" in present)
        return {
            "pelvis_half": (f"pelvis.{s}",),
            "leg": (f"upperleg01.{s}", f"upperleg02.{s}", f"lowerleg01.{s}",
                    f"lowerleg02.{s}", f"foot.{s}", *toes),
            "hip": (f"upperleg01.{s}",), "knee": (f"lowerleg01.{s}",), "ankle": (f"foot.{s}",),
            "toes": toes,
            "arm": (f"clavicle.{s}", f"shoulder01.{s}", f"upperarm01.{s}", f"upperarm02.{s}",
                    f"lowerarm01.{s}", f"lowerarm02.{s}", f"wrist.{s}"),
            "clavicle": (f"clavicle.{s}",), "shoulder": (f"upperarm01.{s}",),
            "elbow": (f"lowerarm01.{s}",), "forearm": (f"lowerarm01.{s}", f"lowerarm02.{s}"),
            "wrist": (f"wrist.{s}",),
            "palm": tuple(f"metacarpal{i}.{s}" for i in range(1, 5)),
            **{finger: tuple(f"finger{k}-{i}.{s}" for i in (1, 2, 3))
               for k, finger in enumerate(FINGERS, start=1)},
            "eye": (f"eye.{s}",),
        }

    centre = {"root": ("root",),
              "spine": ("spine05", "spine04", "spine03", "spine02", "spine01"),
              "neck": ("neck01", "neck02", "neck03"), "head": ("head",), "jaw": ()}
    return JointRoles("anny", tuple(joint_names), side("L"), side("R"), centre)


_load_lock = threading.Lock()
_loaded: dict[str, object] = {}


def anny_cache_dir() -> Path:
    """Where anny keeps its built model data: ``$ANNY_CACHE_DIR`` or ``~/.cache/anny``."""
    return Path(os.environ.get("ANNY_CACHE_DIR", Path.home() / ".cache" / "anny"))


def load_anny_model(rig: str = ANNY_RIG):
    """The ``anny.Anny`` model (float64, CPU), built once per process.

    The first call on a machine builds anny's cache (about 60 s, 790 MB under
    :func:`anny_cache_dir`); a warning says so while it runs.
    """
    with _load_lock:
        if rig in _loaded:
            return _loaded[rig]
        import anny
        import anny.paths

        cache = anny_cache_dir()
        anny.paths.set_anny_cache_path(cache)
        # The marker lives beside anny's cache, so a new cache folder shows the message again.
        marker = cache / f"goalgrasp-anny-{anny.__version__}-{rig}.ready"
        if not marker.exists():
            logger.warning(
                "Building the Anny body-model cache in %s (first run only: about 60 s and "
                "790 MB on disk; set ANNY_CACHE_DIR to put it elsewhere)...", cache
            )
        # skinning_method="lbs" keeps anny from importing warp (we skin ourselves anyway).
        model = anny.Anny(rig=rig, topology="anny", skinning_method="lbs")
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        _loaded[rig] = model
        return model


class AnnyBody(BodyModel):
    """Anny behind the :class:`~goalgrasp.body.base.BodyModel` interface.

    Args:
        dtype: float32 (default) or float64.
        rig: anny rig name; the project's networks are built for :data:`ANNY_RIG`.

    Attributes:
        roles: the rig's joint roles (:func:`anny_roles`).
    """

    name = "anny"

    def __init__(self, dtype: torch.dtype = torch.float32, rig: str = ANNY_RIG) -> None:
        super().__init__()
        pack = load_pack(rig)
        self.rig = rig
        self.joint_names = list(pack.joint_names)
        self.parents = list(pack.parents)
        self.parents[0] = -1
        self.roles = anny_roles(self.joint_names)
        self._init_kinematics()
        # anny's phenotype -> blend-shape coefficient model (float64, CPU); kept out of the
        # module tree so that .to() never converts it.
        self._pack = (pack,)
        if tuple(pack.phenotype_labels) != PHENOTYPES:
            raise ValueError(f"anny {rig!r} exposes the phenotypes {pack.phenotype_labels}, not "
                             f"{list(PHENOTYPES)}; goalgrasp needs anny==0.6.2 "
                             "(pip install anny==0.6.2).")
        eye = torch.eye(3, dtype=torch.float64)
        if not torch.allclose(pack.reference_orientations[0], eye):
            raise ValueError(
                f"anny {rig!r} has no identity root reference orientation; goalgrasp needs "
                "anny==0.6.2 (pip install anny==0.6.2)."
            )
        weights = pack.skin_weights
        for name, value in (
            ("template_vertices", pack.template_vertices),
            ("blendshapes", pack.blendshapes),
            ("template_joints", pack.template_joints),
            ("joint_blendshapes", pack.joint_blendshapes),
            ("skin_weights", weights / weights.sum(1, keepdim=True)),
            ("skin_indices", pack.skin_indices),
            ("reference_orientations", pack.reference_orientations),
            ("orientation_template", pack.orientation_template),
            ("orientation_blendshapes", pack.orientation_blendshapes),
            ("faces", pack.faces),
        ):
            # One copy out of the shared pack: converted to ``dtype`` (floats) or cloned.
            value = value.to(dtype, copy=True) if value.is_floating_point() else value.clone()
            self.register_buffer(name, value, persistent=False)
        self.to(dtype)
        self.regions: VertexRegions = self._compute_regions()

    @property
    def shape_dim(self) -> int:
        return len(PHENOTYPES)

    def default_shape(self, batch_size: int = 1) -> torch.Tensor:
        shape = torch.tensor(DEFAULT_PHENOTYPE, dtype=self.dtype, device=self.device)
        return shape.expand(batch_size, -1).clone()

    def blendshape_coefficients(self, shape: torch.Tensor) -> torch.Tensor:
        """(B, K) anny's blend-shape coefficients for phenotypes ``shape`` (B, 6) in [0, 1]."""
        check_shape("shape", shape, ("B", self.shape_dim))
        if bool(((shape < 0) | (shape > 1)).any()):
            raise ValueError(
                f"Anny phenotypes {PHENOTYPES} must lie in [0, 1]; got min "
                f"{float(shape.min()):.3f}, max {float(shape.max()):.3f}."
            )
        (pack,) = self._pack
        # anny's mapping (interpolation anchors + compact basis projection), run in float64.
        coeffs = phenotype_coefficients(pack, shape.to(device="cpu", dtype=torch.float64))
        return coeffs.to(device=shape.device, dtype=shape.dtype)

    def rest(self, shape: torch.Tensor, vertex_ids: torch.Tensor | None = None) -> RestState:
        """Rest vertices (only ``vertex_ids`` if given) and joints of phenotypes ``shape``."""
        coeffs = self.blendshape_coefficients(shape)
        template, shapes = self.template_vertices, self.blendshapes
        if vertex_ids is not None:
            template, shapes = template[vertex_ids], shapes[:, vertex_ids]
        vertices = template + torch.einsum("bk,kvi->bvi", coeffs, shapes)
        joints = self.template_joints + torch.einsum("bk,kji->bji", coeffs,
                                                     self.joint_blendshapes)
        # Rest bone orientations (anny's "cached" procrustes), then rest -> reference rotations.
        cross = self.orientation_template + torch.einsum("bk,kjmn->bjmn", coeffs,
                                                         self.orientation_blendshapes)
        rest_orient = special_procrustes(cross)
        orientations = self.reference_orientations @ rest_orient.transpose(-1, -2)
        return RestState(vertices=vertices, joints=joints, vertex_ids=vertex_ids,
                         orientations=orientations)

    def _compute_regions(self) -> VertexRegions:
        with torch.no_grad():
            rest = self.rest(self.default_shape())
        return load_or_compute_regions(
            f"anny-{self.rig}",
            rest.vertices[0].double().cpu().numpy(),
            self.faces.cpu().numpy(),
            self.skin_weights.double().cpu().numpy(),
            self.skin_indices.cpu().numpy(),
            self.joint_names,
            self.roles.region_parts(),
        )

    def heights(self, shape: torch.Tensor) -> torch.Tensor:
        """(B,) standing heights in meters (top of head to soles, rest pose) for ``shape``."""
        z = self.rest(shape).vertices[..., 2]
        return z.max(1).values - z.min(1).values

    def numpy_faces(self) -> np.ndarray:
        return self.faces.cpu().numpy()

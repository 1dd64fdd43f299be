"""Goal grasps for any object: GNet sampling plus refinement, in the world frame.

    model = GoalGraspModel.load()                  # the shipped goalgrasp/weights/gnet_anny.pt
    grasps = model.sample(builtin_object("mug"), object_position=(0.6, 0.0, 0.8),
                          object_yaw=0.0, start_position=(-0.4, 0.0), n=8, seed=0)
    grasps.rotations, grasps.translation           # (8, J, 3, 3), (8, 3): body(...) inputs

Conventions (DESIGN §2): world frame, right-handed, +z up, ground z = 0, meters, radians. GNet
works in the *approach frame* (:func:`goalgrasp.features.approach_frame`): the object centre
at x = y = 0, the direction from the person towards the object along +x. That direction is
what the caller gives: ``start_position`` (where the person starts, the usual case) or
``approach`` (a horizontal direction); with neither, the person comes along world +x (from
the -x side).
Results are mapped back to the world.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from goalgrasp.body import BodyModel
from goalgrasp.features import approach_frame, object_centre_local, points_to_frame
from goalgrasp.models.gnet import GNet, GNetConfig
from goalgrasp.models.loading import load_trained
from goalgrasp.objects import BPSBasis, ObjectMesh, ObjectSurface, place_object, sample_surface
from goalgrasp.objects.sdf_grid import SDFGrid
from goalgrasp.refine.gnet_refine import GNetRefineConfig, refine_grasps
from goalgrasp.refine.hand_contact import FingerSettleConfig, settle_fingers
from goalgrasp.refine.support_term import SupportDistance

__all__ = ["DEFAULT_WEIGHTS", "GoalGrasps", "GoalGraspModel"]

#: The shipped default GNet for the Anny body.
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "gnet_anny.pt"


@dataclass
class GoalGrasps:
    """n goal grasps in the world frame (meters, +z up).

    Attributes:
        rotations: (n, J, 3, 3) joint rotations (refined when ``refined``).
        translation: (n, 3) root joint positions.
        shape: (n, S) body shapes.
        head_direction: (n, 3) GNet's unit head directions.
        hand_offsets: (n, H, 3) GNet's offsets from the right-hand-sample vertices to the object.
        network_rotations, network_translation: GNet's raw output (before refinement).
        object_poses: (n, 4, 4) object-to-world transforms.
        approach_yaw: (n,) angle of the approach direction from world +x, radians.
        refined: whether refinement ran.
        refine_terms: the refinement's terms after it ran (name -> (n,)), empty otherwise.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    shape: torch.Tensor
    head_direction: torch.Tensor
    hand_offsets: torch.Tensor
    network_rotations: torch.Tensor
    network_translation: torch.Tensor
    object_poses: torch.Tensor
    approach_yaw: torch.Tensor
    refined: bool
    refine_terms: dict[str, torch.Tensor] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.rotations.shape[0])


def _mesh_key(obj: ObjectMesh) -> str:
    digest = hashlib.sha1(np.ascontiguousarray(obj.vertices).tobytes())
    digest.update(np.ascontiguousarray(obj.faces).tobytes())
    return digest.hexdigest()


class GoalGraspModel:
    """A trained GNet with its body model, BPS basis and refinement settings.

    Args:
        net: the network (put in eval mode here).
        body: the body backend it was trained for.
        bps: the BPS basis it was trained with.
        bps_surface_samples: object surface samples the BPS is measured to (as in training).
        refine_config: default refinement settings.
        settle: end the refinement with the finger settling (our addition:
            :func:`goalgrasp.refine.hand_contact.settle_fingers`); settle_config: its settings.
        nearest: how refinement finds nearest object points: "exact"
            (:class:`ObjectSurface`, default) or "grid" (an :class:`SDFGrid` per object: about
            3x faster refinement, a few seconds to build per object, slightly less precise).
    """

    def __init__(self, net: GNet, body: BodyModel, bps: BPSBasis, bps_surface_samples: int = 4096,
                 refine_config: GNetRefineConfig | None = None,
                 nearest: Literal["exact", "grid"] = "exact",
                 settle: bool = True, settle_config: FingerSettleConfig | None = None) -> None:
        if nearest not in ("exact", "grid"):
            raise ValueError(f"nearest must be 'exact' or 'grid', got {nearest!r}.")
        self.nearest = nearest
        self._grids: dict[str, SDFGrid] = {}
        self.net = net.eval()
        self.body = body
        self.bps = bps
        self.bps_surface_samples = int(bps_surface_samples)
        self.refine_config = refine_config or GNetRefineConfig()
        self.settle_config = (settle_config or FingerSettleConfig()) if settle else None
        self._objects: dict[str, tuple[ObjectSurface, torch.Tensor, torch.Tensor]] = {}

    @classmethod
    def load(cls, path: str | Path | None = None, body: BodyModel | None = None,
             device: str | torch.device = "cpu",
             nearest: Literal["exact", "grid"] = "exact") -> GoalGraspModel:
        """Load a GNet checkpoint (None: the shipped :data:`DEFAULT_WEIGHTS`).

        Args:
            path: a checkpoint from ``goalgrasp train gnet`` (``checkpoints/best.pt``) or an
                exported weights file.
            body: the body model to use (default: the checkpoint's backend, float32).
            device: where the network and the body run.
            nearest: "exact" or "grid" (see the class).
        Raises:
            FileNotFoundError: no file at ``path`` (the message says how to train one).
            ValueError: corrupt checkpoint, not a GNet, or another body backend.
        """
        ckpt, body, bps = load_trained(path, DEFAULT_WEIGHTS, "gnet", "CORPUS/grasps", body)
        net = GNet(GNetConfig.from_dict(ckpt.model_config))
        net.load_state_dict(ckpt.model_state)
        samples = int(ckpt.extra.get("features", {}).get("bps_surface_samples", 4096))
        return cls(net.to(device), body.to(device), bps.to(device), samples, nearest=nearest)

    @property
    def device(self) -> torch.device:
        return next(self.net.parameters()).device

    def object_data(self, obj: ObjectMesh) -> tuple[ObjectSurface, torch.Tensor, torch.Tensor]:
        """Cached (surface, BPS surface samples (N, 3), centre (3,)) in the canonical frame."""
        key = _mesh_key(obj)
        if key not in self._objects:
            pts = torch.as_tensor(sample_surface(obj, self.bps_surface_samples, seed=0)[0],
                                  device=self.device)
            self._objects[key] = (ObjectSurface.from_object(obj).to(self.device), pts,
                                  torch.as_tensor(object_centre_local(obj), dtype=torch.float32,
                                                  device=self.device))
        return self._objects[key]

    def refine_surface(self, obj: ObjectMesh) -> ObjectSurface | SDFGrid:
        """What refinement queries for ``obj``: its surface, or its SDF grid (``nearest``)."""
        surface = self.object_data(obj)[0]
        if self.nearest == "exact":
            return surface
        key = _mesh_key(obj)
        if key not in self._grids:
            self._grids[key] = SDFGrid.from_object(obj, surface=surface).to(self.device)
        return self._grids[key]

    def sample(
        self,
        object_mesh: ObjectMesh,
        object_position: Sequence[float] | np.ndarray,
        object_yaw: float = 0.0,
        shape: torch.Tensor | None = None,
        approach: Sequence[float] | np.ndarray | None = None,
        start_position: Sequence[float] | np.ndarray | None = None,
        n: int = 1,
        seed: int = 0,
        refine: bool = True,
        refine_config: GNetRefineConfig | None = None,
        support: SupportDistance | None = None,
    ) -> GoalGrasps:
        """``n`` goal grasps of one placed object for one body, world frame.

        Args:
            object_mesh: the object in its canonical frame.
            object_position: (3,) world position of its bottom centre, meters.
            object_yaw: its rotation about +z, radians.
            shape: (S,) body shape (default: the backend's average adult).
            approach: (2,) horizontal direction from the person towards the object.
            start_position: (2,) where the person starts (x, y), meters; used when
                ``approach`` is None.
            n: number of grasps.
            seed: seed of the latent draws (same seed, same grasps).
            refine: run the refinement.
            refine_config: refinement settings (default: the model's).
            support: world-frame signed distance to the support (e.g.
                :meth:`goalgrasp.objects.support.Support.signed_distance`) for the
                refinement's support term, or None.
        """
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}.")
        placed = place_object(object_mesh, object_position, object_yaw)
        centre = np.asarray(placed.centre, dtype=np.float64)
        if approach is None and start_position is not None:
            start = np.asarray(start_position, dtype=np.float64).reshape(-1)
            if start.shape != (2,):
                raise ValueError(f"start_position must have shape (2,), got {start.shape}.")
            approach = centre[:2] - start
        direction = np.asarray(approach if approach is not None else (1.0, 0.0), np.float64)
        if direction.reshape(-1).shape != (2,):
            raise ValueError(f"approach must have shape (2,), got {direction.shape}.")
        dev = self.device
        if shape is None:
            shape = self.body.default_shape()[0]
        shape = torch.as_tensor(shape, dtype=torch.float32, device=dev).reshape(1, -1)
        return self.sample_batch(
            [object_mesh] * n,
            torch.as_tensor(placed.pose, device=dev).expand(n, 4, 4),
            shape.expand(n, -1),
            torch.as_tensor(direction.reshape(1, 2), dtype=torch.float32, device=dev)
            .expand(n, 2),
            seed=seed, refine=refine, refine_config=refine_config, support=support)

    @torch.no_grad()
    def _decode(self, objects, frame_poses, centre_f, shape, generator):
        # One BPS per distinct (object, placement): n samples of one scene share it.
        keys = [(_mesh_key(o), tuple(np.round(p.cpu().numpy(), 6).ravel()))
                for o, p in zip(objects, frame_poses, strict=True)]
        first = {k: i for i, k in reversed(list(enumerate(keys)))}
        rows = sorted(first.values())
        samples = torch.stack([self.object_data(objects[i])[1] for i in rows])
        sel = frame_poses[rows]
        pts = samples @ sel[:, :3, :3].transpose(1, 2) + sel[:, None, :3, 3]
        unique = self.bps.encode_distances(pts, centre_f[rows])
        bps = unique[torch.tensor([rows.index(first[k]) for k in keys], device=unique.device)]
        # Drawn on the CPU generator on every device: a seed gives the same draws everywhere.
        z = torch.randn(len(objects), self.net.config.latent_dim, generator=generator)
        return self.net.decode(z.to(self.device), shape, centre_f, bps)

    def sample_batch(
        self,
        objects: Sequence[ObjectMesh],
        object_poses: torch.Tensor,
        shape: torch.Tensor,
        approach: torch.Tensor,
        seed: int = 0,
        refine: bool = True,
        refine_config: GNetRefineConfig | None = None,
        support: SupportDistance | None = None,
    ) -> GoalGrasps:
        """One grasp per item of a batch whose objects, bodies and approaches may all differ.

        Args:
            objects: B objects in their canonical frames.
            object_poses: (B, 4, 4) object-to-world transforms (rigid).
            shape: (B, S) body shapes.
            approach: (B, 2) horizontal directions from the person towards each object.
            seed: seed of the latent draws.
            refine: run the refinement; refine_config: its settings.
            support: world-frame signed distance to the support (points (..., P, 3) ->
                (..., P)), or None.
        """
        dev = self.device
        poses = object_poses.to(device=dev, dtype=torch.float32)
        shape = shape.to(device=dev, dtype=torch.float32)
        centres_local = torch.stack([self.object_data(o)[2] for o in objects])
        centre = (poses[:, :3, :3] @ centres_local[..., None])[..., 0] + poses[:, :3, 3]
        R, origin, yaw = approach_frame(centre, approach.to(device=dev, dtype=torch.float32))
        frame_poses = poses.clone()
        frame_poses[:, :3, :3] = R.transpose(1, 2) @ poses[:, :3, :3]
        frame_poses[:, :3, 3] = points_to_frame(poses[:, :3, 3], R, origin)
        centre_f = points_to_frame(centre, R, origin)
        out = self._decode(objects, frame_poses, centre_f, shape,
                           torch.Generator().manual_seed(int(seed)))
        rot_f, trans_f = out.rotations, out.translation
        terms: dict[str, torch.Tensor] = {}
        if refine:
            surfaces = [self.refine_surface(o) for o in objects]

            def framed(points: torch.Tensor) -> torch.Tensor:
                # Approach-frame points (B, ..., P, 3) to the world, then the support.
                flat = points.reshape(len(R), -1, 3)
                world = flat @ R.transpose(1, 2).to(flat.dtype) + origin[:, None].to(flat.dtype)
                return support(world.reshape(points.shape))

            res = refine_grasps(self.body, rot_f, trans_f, shape, out.hand_offsets,
                                out.head_direction, surfaces, frame_poses,
                                refine_config or self.refine_config,
                                support=framed if support is not None else None)
            terms = res.after
            rot_ref, trans_ref = res.rotations, res.translation
            if self.settle_config is not None:
                rot_ref = settle_fingers(self.body, rot_ref, trans_ref, shape, surfaces,
                                         frame_poses, self.settle_config,
                                         support=framed if support is not None else None)
        else:
            rot_ref, trans_ref = rot_f, trans_f

        def to_world(rot, trans):
            rot = rot.clone()
            rot[:, 0] = R @ rot[:, 0]
            return rot, (R @ trans[..., None])[..., 0] + origin

        rot_w, trans_w = to_world(rot_ref, trans_ref)
        net_rot, net_trans = to_world(rot_f, trans_f)
        return GoalGrasps(
            rotations=rot_w, translation=trans_w, shape=shape,
            head_direction=(R @ out.head_direction[..., None])[..., 0],
            hand_offsets=out.hand_offsets @ R.transpose(1, 2),
            network_rotations=net_rot, network_translation=net_trans, object_poses=poses,
            approach_yaw=yaw, refined=refine, refine_terms=terms)

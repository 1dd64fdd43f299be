"""``generate()``: whole-body grasping motions for any object, end to end (DESIGN §1).

    from goalgrasp.pipeline import generate
    motions = generate("mug", object_position=(0.8, 0.0, 0.75), object_yaw=0.0, samples=4)
    motions[0].vertices        # (T, V, 3) world frame, meters, 30 fps

Stages, each batched over the samples: GNet goal grasps for the approach from the start to
the object (:class:`~goalgrasp.goal_grasp.GoalGraspModel`), their refinement, the MNet
roll-out from the start pose (:func:`~goalgrasp.rollout.rollout`), its lowest vertex kept on the
floor (:func:`~goalgrasp.refine.grounding.ground_motions`), the MNet refinement onto the goal
grasp (:func:`~goalgrasp.refine.mnet_refine.refine_motions`), foot planting
(:func:`~goalgrasp.refine.foot_contact.plant_feet`), the head turned toward the object
(:func:`~goalgrasp.refine.look_at.look_at`), then one :class:`~goalgrasp.motion.Motion` per
sample: its first frame is the start pose and its
``grasp_frame`` the frame the grasp is reached (the last one).
``hand="left"`` runs all of it on the scene mirrored across the start's sagittal plane and
mirrors the motions back; ``hand="auto"`` picks the hand per scene (:mod:`goalgrasp.hands`).

Defaults: the body of the backend's average adult shape stands 1 m from the object's centre
on its -x side (:data:`START_DISTANCE`), in the relaxed standing pose, facing the object.
Conventions (DESIGN §2): world frame, right-handed, +z up, ground z = 0, meters, radians.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from goalgrasp._device import resolve_device
from goalgrasp.body import BodyModel, create_body, standing_pose
from goalgrasp.body.mirror import Reflection, check_mirror_shape, mirror_pose
from goalgrasp.features import goal_context
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.hands import HandChoice, check_hand, choose_hand
from goalgrasp.model_cache import cached_models
from goalgrasp.motion import Motion
from goalgrasp.motion_mirror import mirror_motion
from goalgrasp.objects import ObjectMesh, place_object
from goalgrasp.objects.catalogue import load_source
from goalgrasp.objects.grasp_limits import hand_span, min_width
from goalgrasp.objects.mirror import mirror_object, mirror_placement, mirror_support
from goalgrasp.objects.support import Support, make_support
from goalgrasp.refine.foot_contact import FootPlantConfig, plant_feet
from goalgrasp.refine.gnet_refine import GNetRefineConfig
from goalgrasp.refine.grounding import ground_motions
from goalgrasp.refine.look_at import LookAtConfig, look_at
from goalgrasp.refine.mnet_refine import MNetRefineConfig, refine_motions
from goalgrasp.rollout import MotionModel, RolloutConfig, rollout
from goalgrasp.rotations import heading_angle

__all__ = ["START_DISTANCE", "check_graspable", "generate", "grasp", "resolve_start"]

#: Default horizontal distance from the start position to the object's centre, meters.
START_DISTANCE = 1.0
#: Accepted start distances (the models learned 0.5-3 m; a little beyond is allowed), meters.
MIN_START_DISTANCE, MAX_START_DISTANCE = 0.3, 6.0
#: Highest object centre a standing adult reaches, meters.
MAX_OBJECT_HEIGHT = 1.8


def _object(obj: ObjectMesh | str) -> ObjectMesh:
    if isinstance(obj, ObjectMesh):
        return obj
    if isinstance(obj, str | Path):
        return load_source(obj)
    raise TypeError(f"object must be an ObjectMesh, a built-in name or a mesh path, got "
                    f"{type(obj).__name__}.")


def check_graspable(obj: ObjectMesh, body: BodyModel, shape: torch.Tensor) -> None:
    """Refuse an object whose narrowest width (:func:`~goalgrasp.objects.grasp_limits.min_width`)
    exceeds the body's hand span (:func:`~goalgrasp.objects.grasp_limits.hand_span`).

    Args:
        obj: the object (canonical frame); shape: (1, S) the body's shape.
    Raises:
        ValueError: one line naming the width and the limit.
    """
    width = min_width(obj.vertices)
    span = float(hand_span(body, shape.to(body.device, body.dtype).reshape(1, -1))[0])
    if width > span:
        raise ValueError(f"object {obj.name!r} is {width:.3f} m across at its narrowest, wider "
                         f"than one hand closes around ({span:.3f} m for this body); pass an "
                         f"object with a part at most {span:.3f} m thick")


def gnet_solver_options(solver: str | None) -> dict[str, GNetRefineConfig]:
    """:func:`generate`'s keywords for a GNet refinement solver named on the command line
    (``--gnet-solver adam|lm``): none for None, so the default settings apply."""
    return {} if solver is None else {"gnet_refine_config": GNetRefineConfig(solver=solver)}


def resolve_start(
    body: BodyModel,
    shape: torch.Tensor,
    centre: np.ndarray,
    start_position: Sequence[float] | None = None,
    start_heading: float | None = None,
    start_pose: tuple[torch.Tensor, torch.Tensor] | None = None,
    legs: str = "apose",
) -> tuple[torch.Tensor, torch.Tensor]:
    """The start pose: ``start_pose`` as given, else the standing pose at ``start_position``
    (default: :data:`START_DISTANCE` from the object centre on its -x side) facing
    ``start_heading`` (radians from +x; default: towards the object), with ``legs`` as
    :func:`~goalgrasp.body.standing.standing_pose` (the MNet's ``start_legs``: the start it
    learned from).

    Args:
        body: the body model; shape: (1, S).
        centre: (3,) world object centre, meters.
        start_position: (2,) ground position (x, y), meters.
        start_heading: radians.
        start_pose: ``(rotations (J, 3, 3), translation (3,))`` world frame.
    Returns:
        rotations (J, 3, 3) and translation (3,), float32, on the body's device.
    """
    if start_pose is not None:
        if start_position is not None or start_heading is not None:
            raise ValueError("pass start_pose or start_position/start_heading, not both (the "
                             "pose already says where the body stands and faces).")
        rot = torch.as_tensor(start_pose[0], dtype=torch.float32, device=body.device)
        trans = torch.as_tensor(start_pose[1], dtype=torch.float32, device=body.device)
        if tuple(rot.shape) != (body.num_joints, 3, 3) or tuple(trans.shape) != (3,):
            raise ValueError(f"start_pose must be (rotations ({body.num_joints}, 3, 3), "
                             f"translation (3,)), got {tuple(rot.shape)} and "
                             f"{tuple(trans.shape)}.")
        return rot, trans
    if start_position is None:
        xy = np.asarray(centre[:2], np.float64) - np.array([START_DISTANCE, 0.0])
    else:
        xy = np.asarray(start_position, np.float64).reshape(-1)
        if xy.shape != (2,):
            raise ValueError(f"start_position must be (x, y), got shape {xy.shape}.")
    if not np.isfinite(xy).all() or (start_heading is not None
                                     and not math.isfinite(float(start_heading))):
        raise ValueError(f"the start position and heading must be finite numbers, got "
                         f"{xy.tolist()} and {start_heading}.")
    to_object = np.asarray(centre[:2], np.float64) - xy
    distance = float(np.linalg.norm(to_object))
    if start_position is not None and not MIN_START_DISTANCE <= distance <= MAX_START_DISTANCE:
        raise ValueError(f"the start is {distance:.2f} m from the object; pass a start "
                         f"position {MIN_START_DISTANCE}-{MAX_START_DISTANCE} m from it (the "
                         "models learned starts of 0.5-3 m)")
    if start_heading is None:
        if np.linalg.norm(to_object) < 1e-6:
            raise ValueError("the start position is under the object's centre; pass a "
                             "start_position away from it.")
        start_heading = math.atan2(to_object[1], to_object[0])
    with torch.no_grad():
        rot, trans = standing_pose(body, shape.to(body.device, body.dtype),
                                   torch.as_tensor(xy[None], dtype=body.dtype, device=body.device),
                                   torch.tensor([float(start_heading)], dtype=body.dtype,
                                                device=body.device), legs=legs)
    return rot[0].float(), trans[0].float()


def _given_device(body, gnet, mnet, device) -> torch.device:
    """The device to run on: ``device`` resolved, else that of the models given as objects
    (else the CPU); models given on another device than ``device`` are refused."""
    given = [(name, m.device) for name, m in (("body", body), ("gnet", gnet), ("mnet", mnet))
             if isinstance(m, BodyModel | GoalGraspModel | MotionModel)]
    dev = resolve_device(device) if device is not None else (
        given[0][1] if given else torch.device("cpu"))
    for name, where in given:
        if where.type != dev.type or (dev.index is not None and where.index != dev.index):
            raise ValueError(f"{name} is on {where}, not on device {dev}; move it there "
                             f"(or load it with device=...) or pass device='{where}'")
    return dev


def _models(body, gnet, mnet, device=None) -> tuple[GoalGraspModel, MotionModel, BodyModel]:
    dev = _given_device(body, gnet, mnet, device)
    if isinstance(body, str) and not isinstance(gnet, GoalGraspModel) and (
            not isinstance(mnet, MotionModel)):
        return cached_models(body, gnet, mnet, device=str(dev))  # loaded once per process
    if isinstance(body, str):
        given = gnet.body if isinstance(gnet, GoalGraspModel) else (
            mnet.body if isinstance(mnet, MotionModel) else None)
        body_model = (given if given is not None and given.name == body
                      else create_body(body).to(dev))
    elif isinstance(body, BodyModel):
        body_model = body
    else:
        raise TypeError(f"body must be a backend name or a BodyModel, got {type(body).__name__}.")
    if not isinstance(gnet, GoalGraspModel):
        gnet = GoalGraspModel.load(gnet, body=body_model, device=dev)
    if not isinstance(mnet, MotionModel):
        mnet = MotionModel.load(mnet, body=body_model, device=dev)
    for name, model in (("gnet", gnet), ("mnet", mnet)):
        if model.body.name != body_model.name:
            raise ValueError(f"{name} was trained for body {model.body.name!r}, not "
                             f"{body_model.name!r}; pass models for the same backend.")
    return gnet, mnet, body_model


def generate(
    object: ObjectMesh | str,
    object_position: Sequence[float],
    object_yaw: float = 0.0,
    shape: torch.Tensor | Sequence[float] | None = None,
    start_position: Sequence[float] | None = None,
    start_heading: float | None = None,
    start_pose: tuple[torch.Tensor, torch.Tensor] | None = None,
    samples: int = 1,
    seed: int = 0,
    body: str | BodyModel = "anny",
    gnet: GoalGraspModel | str | Path | None = None,
    mnet: MotionModel | str | Path | None = None,
    refine: bool = True,
    progress: bool = True,
    *,
    plant: bool = True,
    rollout_config: RolloutConfig | None = None,
    refine_config: MNetRefineConfig | None = None,
    gnet_refine_config: GNetRefineConfig | None = None,
    plant_config: FootPlantConfig | None = None,
    look: bool = True,
    look_config: LookAtConfig | None = None,
    support: Support | str | Path | None = "table",
    hand: str = "right",
    device: str | torch.device | None = None,
) -> list[Motion]:
    """Generate ``samples`` motions of a body walking up to an object and grasping it.

    Args:
        object: an :class:`~goalgrasp.objects.ObjectMesh` (canonical frame), a built-in name
            (``"mug"``) or a mesh file path.
        object_position: (3,) world position of the object's bottom centre, meters.
        object_yaw: its rotation about +z, radians.
        shape: (S,) body shape (default: the backend's average adult).
        start_position: (2,) where the body starts (x, y), meters (module docstring).
        start_heading: the direction it faces, radians from +x (default: the object).
        start_pose: ``(rotations (J, 3, 3), translation (3,))`` instead of the two above.
        samples: motions to generate (different goal grasps, same start).
        seed: seed of the GNet draws (same seed, same motions).
        body: backend name or model (must match the networks'); ``"smplx"`` or an SMPL-X
            model with no networks given generates on Anny and retargets
            (:mod:`goalgrasp.retarget.generate`; ``shape`` then holds the betas).
        gnet: a :class:`GoalGraspModel`, a checkpoint path, or None (shipped weights).
        mnet: a :class:`~goalgrasp.rollout.MotionModel`, a checkpoint path, or None
            (``goalgrasp/weights/mnet_anny.pt``).
        refine: run the GNet and MNet refinements (without them the motion ends where the
            roll-out stopped).
        plant: after the refinements, pin the standing feet by moving the legs only
            (:func:`goalgrasp.refine.foot_contact.plant_feet`; our addition to the paper).
        look: after foot planting, turn the neck and head of every frame toward the object
            (:func:`goalgrasp.refine.look_at.look_at`; our addition; with ``refine`` only).
        progress: show the roll-out's progress bar.
        rollout_config, refine_config, gnet_refine_config, plant_config, look_config: stage
            settings.
        support: what the object rests on (:func:`goalgrasp.objects.support.make_support`):
            ``"table"`` (default: a corpus-sized table under the object, on the side away
            from the start), ``"none"``, ``"box:W,D,H"`` (meters), a mesh file path, or a
            :class:`~goalgrasp.objects.support.Support`. The refinements keep the body out of
            it; the motions carry it.
        hand: the grasping hand: ``"right"`` (default, the networks' own), ``"left"`` (the
            right-hand motion of the scene mirrored across the start's sagittal plane,
            mirrored back: :mod:`goalgrasp.hands`, ``docs/hands.md``) or ``"auto"`` (chosen
            from the scene by :func:`goalgrasp.hands.choose_hand`).
        device: where every stage runs: ``"cpu"``, ``"cuda"``, ``"auto"`` (CUDA when there is
            a GPU; :func:`goalgrasp._device.resolve_device`) or a ``torch.device``; None: the
            device of the models given as objects, else the CPU. The motions hold CPU arrays.
    Returns:
        ``samples`` :class:`~goalgrasp.motion.Motion` objects (30 fps, world frame); each
        ``meta`` holds the seed, the sample index, whether the roll-out reached the grasp
        (and why it stopped), its network steps, the refinement's start frame, the stage
        times (seconds), the grasping ``hand`` and ``hand_choice`` (how it was chosen).
    Raises:
        FileNotFoundError: missing default weights (the message says how to train them).
        ValueError: bad inputs (one line saying what and how to fix it).
    """
    mode = check_hand(hand)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples must be a positive int, got {samples!r}.")
    if device is not None:
        resolve_device(device)  # no GPU for "cuda": the one-line error before any work
    from goalgrasp.retarget.generate import generate_smplx, uses_retargeting

    if uses_retargeting(body, gnet, mnet):  # SMPL-X on the shipped Anny networks (issue 18)
        return generate_smplx(object, object_position, object_yaw, shape, body=body,
                              start_position=start_position, start_heading=start_heading,
                              start_pose=start_pose, samples=samples, seed=seed, refine=refine,
                              progress=progress, plant=plant, rollout_config=rollout_config,
                              refine_config=refine_config, gnet_refine_config=gnet_refine_config,
                              plant_config=plant_config, look=look, look_config=look_config,
                              support=support, hand=hand,
                              device=device)
    options = dict(samples=samples, seed=seed, refine=refine, progress=progress, plant=plant,
                   rollout_config=rollout_config, refine_config=refine_config,
                   gnet_refine_config=gnet_refine_config, plant_config=plant_config,
                   look=look, look_config=look_config)
    gnet, mnet, body_model = _models(body, gnet, mnet, device)
    models = dict(body=body_model, gnet=gnet, mnet=mnet)
    choice = HandChoice(mode, mode, "given")
    if mode == "right":
        motions = _generate(object, object_position, object_yaw, shape, start_position,
                            start_heading, start_pose, support=support, **models, **options)
    else:
        obj = _object(object)
        placed = place_object(obj, object_position, object_yaw)
        shp = _shape(body_model, shape)
        start_r, start_t = resolve_start(body_model, shp.to(body_model.device),
                                         np.asarray(placed.centre, np.float64),
                                         start_position, start_heading, start_pose,
                                         legs=mnet.start_legs)
        # The mirror plane: the given heading as is (an axis-aligned plane mirrors exactly).
        heading = (float(start_heading) if start_heading is not None
                   else float(heading_angle(start_r[0].double())))
        if mode == "auto":
            choice = choose_hand(placed, start_t[:2].cpu().numpy(), heading)
        if choice.hand == "right":
            motions = _generate(obj, object_position, object_yaw, shp[0], None, None,
                                (start_r, start_t), support=support, **models, **options)
        else:
            motions = _generate_left(obj, placed, object_position, object_yaw, shp,
                                     (start_r, start_t), heading, support, models, options)
    for m in motions:
        m.meta.update(hand=choice.hand, hand_choice=choice.meta())
    return motions


def _shape(body: BodyModel, shape) -> torch.Tensor:
    """(1, S) float32 CPU body shape (default: the backend's average adult)."""
    shp = body.default_shape()[0] if shape is None else torch.as_tensor(shape)
    shp = shp.to(torch.float32).reshape(1, -1).cpu()
    if shp.shape[1] != body.shape_dim:
        raise ValueError(f"shape must have {body.shape_dim} values for {body.name!r}, got "
                         f"{shp.shape[1]}.")
    return shp


def _generate_left(obj, placed, object_position, object_yaw, shp, start, heading, support,
                   models, options):
    """Left-hand motions: the right-hand motions of the mirrored scene, mirrored back."""
    body = models["body"]
    check_mirror_shape(body, shp)
    reflection = Reflection.sagittal(start[1][:2].cpu().numpy(), heading)
    sup = make_support(support, placed, start[1][:2].cpu().numpy())
    position, yaw = mirror_placement(reflection, object_position, object_yaw)
    dtype = body.dtype
    rot, trans = mirror_pose(body, start[0][None].to(dtype), start[1][None].to(dtype),
                             reflection, shp)
    motions = _generate(mirror_object(obj), position, yaw, shp[0], None, None,
                        (rot[0].float(), trans[0].float()),
                        support=mirror_support(reflection, sup), **models, **options)
    return [mirror_motion(m, body, reflection) for m in motions]


def _generate(object, object_position, object_yaw, shape, start_position, start_heading,
              start_pose, *, samples, seed, body, gnet, mnet, refine, progress, plant,
              rollout_config, refine_config, gnet_refine_config, plant_config, look,
              look_config, support) -> list[Motion]:
    """Right-hand motions (:func:`generate`'s arguments; the models already loaded)."""
    gnet, mnet, body_model = _models(body, gnet, mnet)
    obj = _object(object)
    placed = place_object(obj, object_position, object_yaw)
    centre = np.asarray(placed.centre, np.float64)
    if centre[2] > MAX_OBJECT_HEIGHT:
        raise ValueError(f"the object's centre is {centre[2]:.2f} m high, out of a standing "
                         f"person's reach; pass an object position up to about "
                         f"{MAX_OBJECT_HEIGHT - (centre[2] - float(object_position[2])):.2f} m "
                         "high (the models learned supports of 0-1.1 m)")
    dev = mnet.device
    shp = _shape(body_model, shape)
    check_graspable(obj, body_model, shp)
    start_r, start_t = resolve_start(body_model, shp.to(body_model.device), centre,
                                     start_position, start_heading, start_pose,
                                     legs=mnet.start_legs)
    sup = make_support(support, placed, start_t[:2].cpu().numpy())
    distance = None if sup.empty else sup.signed_distance
    times: dict[str, float] = {}
    clock = time.perf_counter()
    goals = gnet.sample(obj, object_position, object_yaw, shape=shp[0],
                        start_position=start_t[:2].cpu().numpy(), n=samples, seed=seed,
                        refine=refine, refine_config=gnet_refine_config, support=distance)
    times["gnet_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    shapes = shp.to(dev).expand(samples, -1).contiguous()
    goal_r, goal_t = goals.rotations.to(dev), goals.translation.to(dev)
    goal = goal_context(mnet.body, goal_r, goal_t, shapes,
                        torch.as_tensor(centre, dtype=torch.float32, device=dev)
                        .expand(samples, 3).contiguous(), mnet.bps)
    surface = gnet.object_data(obj)[0].to(dev)
    poses = torch.as_tensor(placed.pose, device=dev).expand(samples, 4, 4)
    res = rollout(mnet, start_r.to(dev).expand(samples, -1, -1, -1),
                  start_t.to(dev).expand(samples, -1), shapes, goal, [surface] * samples,
                  poses, rollout_config, progress=progress)
    times["rollout_s"] = time.perf_counter() - clock
    rot, trans, lengths = res.rotations, res.translation, res.lengths
    start = torch.full_like(lengths, -1)
    if refine:
        clock = time.perf_counter()
        # Our addition: MNet's body may drift up (or sink); walking has no flight phase.
        trans = ground_motions(body_model, rot, trans, shapes, lengths)
        ref = refine_motions(body_model, rot, trans, lengths, shapes, goal_r, goal_t,
                             refine_config, support=distance)
        rot, trans, lengths, start = ref.rotations, ref.translation, ref.lengths, ref.start
        times["mnet_refine_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    if refine and plant:
        # Our addition: pin the standing feet by moving the legs only (hand path kept).
        rot, trans = plant_feet(body_model, rot, trans, shapes, mnet.fps, plant_config,
                                lengths=lengths, support=distance)
    times["foot_planting_s"] = time.perf_counter() - clock
    if refine and look:
        clock = time.perf_counter()
        # Our addition: the neck and head turn toward the object (nothing else moves).
        rot = look_at(body_model, rot, trans, shapes,
                      torch.as_tensor(centre).expand(samples, 3), look_config)
        times["look_at_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    motions = []
    for i in range(samples):
        n = int(lengths[i])
        motions.append(Motion.from_parameters(
            body_model, rot[i, :n].float().cpu(), trans[i, :n].float().cpu(), shp[0], placed,
            grasp_frame=n - 1, fps=mnet.fps, support=sup,
            meta={"support": sup.source, "seed": int(seed), "sample": i,
                  "reached": bool(res.reached[i]),
                  "stop_reason": res.stop_reason[i],
                  "mnet_steps": int(res.steps[i]), "rollout_frames": int(res.lengths[i]),
                  "refined": bool(refine), "refine_start": int(start[i]),
                  "stage_seconds": dict(times)}))
    times["motions_s"] = time.perf_counter() - clock
    for m in motions:
        m.meta["stage_seconds"] = dict(times)
    return motions


def grasp(
    object: ObjectMesh | str,
    object_position: Sequence[float],
    object_yaw: float = 0.0,
    start_position: Sequence[float] | None = None,
    samples: int = 1,
    seed: int = 0,
    refine: bool = True,
    gnet: GoalGraspModel | str | Path | None = None,
    support: Support | str | Path | None = "table",
    hand: str = "right",
    device: str | torch.device | None = None,
    refine_config: GNetRefineConfig | None = None,
) -> list[Motion]:
    """``samples`` GNet goal grasps of a placed object, each a one-frame
    :class:`~goalgrasp.motion.Motion` carrying the support (the ``goalgrasp grasp`` command).

    Args:
        object, object_position, object_yaw, start_position, samples, seed, support: as
            :func:`generate` (the start only sets the approach direction, default -x).
        refine: run the GNet refinement (with the support term).
        gnet: a :class:`GoalGraspModel`, a checkpoint path, or None (shipped weights).
        hand: ``"right"``, ``"left"`` or ``"auto"`` as :func:`generate` (the start faces the
            object, so ``"auto"`` looks at the handle only); the mirror plane is the vertical
            plane through the start and the object's centre.
        device: where GNet and its refinement run (as :func:`generate`; None: ``gnet``'s
            device when it is a model, else the CPU).
        refine_config: the refinement's settings, its ``solver`` included (default: the
            model's ``refine_config``).
    Raises:
        ValueError: an object wider than a hand, a bad support (one line).
    """
    mode = check_hand(hand)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples must be a positive int, got {samples!r}.")
    dev = _given_device(None, gnet, None, device)
    model = gnet if isinstance(gnet, GoalGraspModel) else GoalGraspModel.load(gnet, device=dev)
    obj = _object(object)
    check_graspable(obj, model.body, model.body.default_shape())
    placed = place_object(obj, object_position, object_yaw)
    start = (np.asarray(placed.centre[:2], np.float64) - [START_DISTANCE, 0.0]
             if start_position is None else np.asarray(start_position, np.float64))
    sup = make_support(support, placed, start)
    to_object = np.asarray(placed.centre[:2], np.float64) - start
    heading = math.atan2(to_object[1], to_object[0])
    choice = (choose_hand(placed, start, heading) if mode == "auto"
              else HandChoice(mode, mode, "given"))
    reflection = Reflection.sagittal(start, heading)
    if choice.hand == "left":
        check_mirror_shape(model.body, model.body.default_shape())
        obj, sup = mirror_object(obj), mirror_support(reflection, sup)
        object_position, object_yaw = mirror_placement(reflection, object_position, object_yaw)
        placed = place_object(obj, object_position, object_yaw)
    grasps = model.sample(obj, object_position, object_yaw, start_position=start, n=samples,
                          seed=seed, refine=refine, refine_config=refine_config,
                          support=None if sup.empty else sup.signed_distance)
    motions = [Motion.from_parameters(
        model.body, grasps.rotations[i:i + 1], grasps.translation[i:i + 1], grasps.shape[i],
        placed, 0, support=sup, meta={"source": "GNet", "refined": grasps.refined,
                                      "seed": int(seed), "sample": i, "support": sup.source})
        for i in range(samples)]
    if choice.hand == "left":
        motions = [mirror_motion(m, model.body, reflection) for m in motions]
    for m in motions:
        m.meta.update(hand=choice.hand, hand_choice=choice.meta())
    return motions

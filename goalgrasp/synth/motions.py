"""Walking-approach-and-grasp sequences: a standing start -> the goal grasp, gated.

:func:`synthesize_motion` takes a goal grasp (a one-frame :class:`~goalgrasp.data.Sequence`
from the grasp corpus) and a start (position and heading on the ground), plans the approach
(:mod:`goalgrasp.synth.walk_plan`), solves the whole body over all frames
(:mod:`goalgrasp.synth.motion_solve`; the body keeps out of the table) and checks the result
(:func:`motion_gate`: foot sliding, the ground, vertex speed, no body vertex more than
``max_support_depth`` inside the table in any frame, the final grasp's gate). The sequence ends
exactly at the goal grasp (``grasp_frame`` = the last frame).

Starts (:func:`sample_start`): 0.5 to 3 m from the object (root to object centre, on the
ground), on the side the grasp was made from, facing the object within +-10 deg (as in the
paper) or, for a share of them, within +-45 deg; never inside the support's footprint.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.standing import standing_pose
from goalgrasp.data.sequence import Sequence
from goalgrasp.metrics import foot_sliding, ground_contact, max_vertex_speed
from goalgrasp.objects import ObjectSurface, place_at_pose
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.rotations import heading_angle
from goalgrasp.synth.gate import grasp_gate
from goalgrasp.synth.mocap_walks import WalkLibrary, gait_track, walk_steps
from goalgrasp.synth.motion_solve import MotionSolveConfig, footprints, solve_motion
from goalgrasp.synth.walk_plan import FPS, PlanConfig, plan_motion

__all__ = ["MotionConfig", "Start", "MotionResult", "sample_start", "synthesize_motion",
           "motion_gate", "MOTION_GENERATOR"]

MOTION_GENERATOR = "goalgrasp.synth.motions/1"


@dataclass
class MotionConfig:
    """Settings of the sequence synthesis and its gate."""

    plan: PlanConfig = field(default_factory=PlanConfig)
    solve: MotionSolveConfig = field(default_factory=MotionSolveConfig)
    distance: tuple[float, float] = (0.5, 3.0)   #: start root -> object centre, m
    heading_jitter: float = 10.0                 #: deg, most starts
    wide_share: float = 0.2                      #: share of starts with +-45 deg headings
    wide_jitter: float = 45.0
    side_spread: float = 35.0                    #: deg, start direction around the approach
    max_sliding: float = 2.0                     #: % of frames (paper's definition)
    ground_low: float = -0.01                    #: lowest vertex never below, m
    ground_high: float = 0.02                    #: ... nor above while standing, m
    max_speed: float = 8.0                       #: m/s, no vertex faster (no jumps)
    max_support_depth: float = 0.01              #: m, no body vertex deeper in the table
    mocap_walks: bool = True      #: walk with real CMU steps (goalgrasp.synth.mocap_walks)
    walk_folder: str | None = None               #: the cmu_bvh folder; None: ../shared


@dataclass
class Start:
    """Where the body stands at frame 0: root position (x, y) on the ground and heading (rad,
    0 = facing +x)."""

    position: np.ndarray
    heading: float
    distance: float


@dataclass
class MotionResult:
    """One synthesised sequence, whether it passed the gate, why not, and its figures."""

    sequence: Sequence | None
    passed: bool
    reasons: list[str]
    metrics: dict


def sample_start(goal: Sequence, rng: np.random.Generator, config: MotionConfig | None = None,
                 distance: float | None = None) -> Start:
    """A start for the goal grasp ``goal`` (see the module docstring)."""
    cfg = config or MotionConfig()
    centre = goal.object_pose[goal.grasp_frame, :2, 3]
    root = goal.translation[goal.grasp_frame, :2]
    back = root - centre
    base = math.atan2(back[1], back[0])            # from the object towards the goal stance
    sup = goal.support
    for _ in range(50):
        d = distance if distance is not None else rng.uniform(*cfg.distance)
        angle = base + math.radians(rng.uniform(-cfg.side_spread, cfg.side_spread))
        pos = centre + d * np.array([math.cos(angle), math.sin(angle)])
        if sup is not None:
            half = np.asarray(sup["size"][:2]) / 2 + 0.3
            if np.all(np.abs(pos - np.asarray(sup["centre"][:2])) < half):
                continue                            # inside (or at) the table: try again
        to_obj = centre - pos
        jitter = cfg.wide_jitter if rng.uniform() < cfg.wide_share else cfg.heading_jitter
        heading = math.atan2(to_obj[1], to_obj[0]) + math.radians(rng.uniform(-jitter, jitter))
        return Start(pos, heading, float(d))
    raise ValueError("no start position clear of the support; the scene's table surrounds "
                     "the object")


_LIBRARIES: dict[tuple[int, str | None], WalkLibrary | None] = {}


def _library(body: BodyModel, folder: str | None) -> WalkLibrary | None:
    """The walk library of this process for ``body`` (cached: its clips retarget once per
    shape), or ``None`` (warned once) without the data: the hand-made gait is used then."""
    key = (id(body), folder)
    if key not in _LIBRARIES:
        try:
            _LIBRARIES[key] = WalkLibrary(body, folder)
        except FileNotFoundError as err:
            warnings.warn(f"{err}; the approach walks fall back to the hand-made gait plan",
                          stacklevel=3)
            _LIBRARIES[key] = None
    return _LIBRARIES[key]


def _heights(body: BodyModel, shape: torch.Tensor) -> float:
    from goalgrasp.body.anny_body import AnnyBody

    if isinstance(body, AnnyBody):
        return float(body.heights(shape)[0])
    with torch.no_grad():
        v = body(body.identity_pose(1), torch.zeros(1, 3, dtype=body.dtype), shape).vertices
    return float(v[0, :, 2].max() - v[0, :, 2].min())


def synthesize_motion(
    body: BodyModel,
    goal: Sequence,
    start: Start,
    object_mesh,
    rng: np.random.Generator,
    config: MotionConfig | None = None,
) -> MotionResult:
    """One approach-and-grasp sequence ending at ``goal``'s grasp frame (module docstring).

    Args:
        goal: a goal grasp (its ``grasp_frame`` pose is the last frame).
        start: from :func:`sample_start`.
        object_mesh: the goal's object (canonical :class:`~goalgrasp.objects.ObjectMesh`).
        rng: generator for the plan's gait figures and timing.
    """
    cfg = config or MotionConfig()
    dtype = body.dtype
    g = goal.grasp_frame
    shape = torch.as_tensor(goal.shape, dtype=dtype)[None]
    goal_rot = torch.as_tensor(goal.rotations[g:g + 1], dtype=dtype)
    goal_trans = torch.as_tensor(goal.translation[g:g + 1], dtype=dtype)
    start_rot, start_trans = standing_pose(
        body, shape, torch.as_tensor(start.position, dtype=dtype)[None],
        torch.tensor([start.heading], dtype=dtype), legs="relaxed")
    regions = body.regions
    soles = [regions.left_sole, regions.right_sole]
    ids = torch.cat(soles).sort().values
    sole_pos = [torch.searchsorted(ids, s.contiguous()) for s in soles]
    rest = body.rest(shape, vertex_ids=ids)
    with torch.no_grad():
        s_out = body.pose(rest, start_rot, start_trans)
        g_out = body.pose(rest, goal_rot, goal_trans)
        wrist = body.roles.index("wrist", "right")
    start_feet = footprints(body, s_out.vertices[0], s_out.joints[0], sole_pos)
    goal_feet = footprints(body, g_out.vertices[0], g_out.joints[0], sole_pos)
    travel = float((g_out.joints[0, wrist] - s_out.joints[0, wrist]).norm())
    steps = None
    library = _library(body, cfg.walk_folder) if cfg.mocap_walks else None
    if library is not None:
        cycle = library.cycle(library.choose(rng), shape[0])
        steps = walk_steps(cycle, start_feet, goal_feet, rng,
                           float(rng.uniform(*cfg.plan.start_delay)))
    plan = plan_motion(start_feet, goal_feet, start_trans[0].double().numpy(),
                       goal_trans[0].double().numpy(), float(heading_angle(start_rot[0, 0])),
                       float(heading_angle(goal_rot[0, 0])), _heights(body, shape),
                       min(travel, 1.0), rng, cfg.plan, steps=steps)
    if steps is not None:
        plan.gait, clip_z = gait_track(steps, plan.frames)
        plan.source = steps.cycle.source
        plan.root_z = plan.root_z + plan.walk * (clip_z - plan.root_z)
    pose = goal.object_pose[g]
    centre = torch.as_tensor(_object_centre(object_mesh, pose), dtype=dtype)
    support = tuple(torch.as_tensor(np.asarray(goal.support[k], np.float64), dtype=dtype)
                    for k in ("centre", "size")) if goal.support else None
    rotations, translation = solve_motion(body, shape, (start_rot, start_trans),
                                          (goal_rot, goal_trans), plan, centre, start_feet,
                                          goal_feet, cfg.solve, support=support)
    frames = plan.frames
    seq = Sequence(
        fps=FPS, body_model=body.name, shape=np.asarray(goal.shape, np.float32),
        rotations=rotations.numpy(), translation=translation.numpy(),
        object_source=goal.object_source, object_name=goal.object_name,
        object_pose=np.repeat(goal.object_pose[g:g + 1], frames, axis=0),
        grasp_frame=frames - 1, contact=None, support=goal.support, split=goal.split,
        meta={"generator": MOTION_GENERATOR,
              "start": {"position": [float(x) for x in start.position],
                        "heading": float(start.heading), "distance": start.distance},
              "goal": goal.meta.get("scene", {}).get("index") if goal.meta else None,
              "plan": {"footfalls": plan.footfalls, "reach_start": plan.reach_start,
                       "step_length": plan.step_length, "cadence": plan.cadence,
                       "steps": len(plan.footfalls), "walk_clip": plan.source}})
    passed, reasons, metrics = motion_gate(body, seq, object_mesh, cfg)
    metrics.update(steps=len(plan.footfalls), frames=frames, distance=start.distance,
                   step_length=plan.step_length, cadence=plan.cadence)
    seq.meta["metrics"] = metrics
    if goal.contact is not None:
        seq.contact = np.zeros((frames, goal.contact.shape[1]), dtype=bool)
        seq.contact[-1] = goal.contact[g]
    return MotionResult(seq if passed else None, passed, reasons, metrics)


def _object_centre(object_mesh, pose: np.ndarray) -> np.ndarray:
    """The canonical bounding-box centre carried by ``pose`` (the look-at point)."""
    lo, hi = object_mesh.vertices.min(0), object_mesh.vertices.max(0)
    return pose[:3, :3] @ ((lo + hi) / 2) + pose[:3, 3]


def motion_gate(body: BodyModel, seq: Sequence, object_mesh, config: MotionConfig | None = None
                ) -> tuple[bool, list[str], dict]:
    """The sequence gate: (passed, reasons, metrics); see the module docstring."""
    cfg = config or MotionConfig()
    dtype = body.dtype
    reasons: list[str] = []
    rot = torch.as_tensor(seq.rotations, dtype=dtype)
    trans = torch.as_tensor(seq.translation, dtype=dtype)
    shape = torch.as_tensor(seq.shape, dtype=dtype)[None]
    if not (torch.isfinite(rot).all() and torch.isfinite(trans).all()):
        return False, ["not finite"], {}
    with torch.no_grad():
        v = body(rot, trans, shape).vertices
    sliding = foot_sliding(v, seq.fps)
    ground = ground_contact(v)
    lowest = v[..., 2].min(dim=1).values
    speed = max_vertex_speed(v, seq.fps)
    metrics = {"foot_sliding": sliding, "lowest_min": float(lowest.min()),
               "lowest_max": float(lowest.max()), "max_speed": speed,
               "ground_penetration_share": float(ground.penetration_share)}
    if sliding > cfg.max_sliding:
        reasons.append("foot sliding")
    if float(lowest.min()) < cfg.ground_low:
        reasons.append("below the ground")
    if float(lowest.max()) > cfg.ground_high:
        reasons.append("floating")
    if speed > cfg.max_speed:
        reasons.append("too fast")
    g = seq.grasp_frame
    placed = place_at_pose(object_mesh, seq.object_pose[g])
    sup = seq.support
    as_t = lambda x: torch.as_tensor(np.asarray(x, np.float64), dtype=dtype)  # noqa: E731
    if sup:
        depth = (-box_signed_distance(v, as_t(sup["centre"]), as_t(sup["size"]))).clamp(min=0)
        metrics["support_penetration_mm"] = float(depth.max()) * 1e3
        if float(depth.max()) > cfg.max_support_depth:
            reasons.append("body inside the support")
    gate = grasp_gate(body, rot[g:g + 1], trans[g:g + 1], shape,
                      ObjectSurface.from_object(placed), as_t(sup["centre"]), as_t(sup["size"]),
                      as_t(placed.centre))
    if not bool(gate.passed[0]):
        reasons.append("final grasp fails the grasp gate")
    metrics.update({f"grasp_{k}": float(val[0]) for k, val in gate.metrics.items()})
    return not reasons, reasons, metrics

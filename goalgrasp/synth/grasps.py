"""Whole-body static grasps for one scene: hand search -> whole-body solve -> quality gate.

:func:`synthesize_scene` is what the corpus command runs per scene; it returns the accepted
grasps as :class:`~goalgrasp.data.Sequence` (one frame each, ``grasp_frame`` 0) and counts
the rejected ones by reason.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.data.sequence import Sequence
from goalgrasp.objects import (
    ObjectMesh,
    ObjectSurface,
    PosedSurfaces,
    SDFGrid,
    builtin_object,
    place_object,
)
from goalgrasp.objects.catalogue import ObjectEntry, load_pool_object
from goalgrasp.synth.gate import grasp_gate
from goalgrasp.synth.grasp_search import GraspSearchConfig, GraspSearchError, search_hand_grasps
from goalgrasp.synth.hand import RightHand
from goalgrasp.synth.scenes import Scene
from goalgrasp.synth.wholebody import WholeBodyConfig, WholeBodyTarget, solve_whole_body

__all__ = ["GraspSynthConfig", "SceneResult", "ObjectCache", "synthesize_scene",
           "synthesize_scenes",
           "GENERATOR_VERSION", "HAND_ERROR_MM"]

GENERATOR_VERSION = "goalgrasp.synth.grasps/1"
#: The solved hand must lie on the searched grasp: mean vertex error at most this, mm.
HAND_ERROR_MM = 5.0


@dataclass
class GraspSynthConfig:
    """Settings of the per-scene grasp synthesis."""

    search: GraspSearchConfig = field(default_factory=GraspSearchConfig)
    wholebody: WholeBodyConfig = field(default_factory=WholeBodyConfig)
    per_scene: int = 6  #: accepted grasps kept per scene (the most natural first)


@dataclass
class SceneResult:
    """What one scene gave: accepted sequences, rejected candidates by reason, figures."""

    sequences: list[Sequence]
    candidates: int
    rejected: Counter
    metrics: list[dict]
    kinds: list[str]


class ObjectCache:
    """Object meshes and their canonical-frame SDF grids, built once per object."""

    def __init__(self, entries: list[ObjectEntry] | None = None) -> None:
        self._entries = {e.source: e for e in entries or []}
        self._objects: dict[str, ObjectMesh] = {}
        self._grids: dict[str, SDFGrid] = {}

    def object(self, source: str) -> ObjectMesh:
        if source not in self._objects:
            if source in self._entries:
                self._objects[source] = load_pool_object(self._entries[source])
            elif source.startswith("builtin:"):
                self._objects[source] = builtin_object(source.split(":", 1)[1])
            else:
                raise ValueError(f"unknown object source {source!r}; pass its pool entry")
        return self._objects[source]

    def grid(self, source: str) -> SDFGrid:
        if source not in self._grids:
            self._grids[source] = SDFGrid.from_object(self.object(source))
        return self._grids[source]


def _json_safe(d: dict) -> dict:
    """NaN (e.g. an unmeasured stature) becomes None, which JSON can hold."""
    return {k: (None if isinstance(v, float) and v != v else v) for k, v in d.items()}


@dataclass
class _Searched:
    """One scene after the hand search: its placed object, its grid and hand grasps."""

    scene: Scene
    placed: object
    grid: SDFGrid
    shape: torch.Tensor
    grasps: list
    rejected: Counter


def _search(scene: Scene, body: BodyModel, cache: ObjectCache, cfg: GraspSynthConfig
            ) -> _Searched:
    obj = cache.object(scene.object_source)
    placed = place_object(obj, scene.object_position, scene.object_yaw)
    grid = cache.grid(scene.object_source)
    shape = torch.as_tensor(scene.shape, dtype=body.dtype)[None]
    rejected: Counter = Counter()
    try:
        grasps = search_hand_grasps(RightHand(body, shape), placed,
                                    PosedSurfaces(grid, placed.pose),
                                    scene.approach_direction, scene.support_centre,
                                    scene.support_size, seed=scene.index or 0,
                                    config=cfg.search)
    except GraspSearchError:
        grasps, rejected["too large for one hand"] = [], 1
    if not grasps and not rejected:
        rejected["no hand grasp found"] += 1
    return _Searched(scene, placed, grid, shape, grasps, rejected)


def synthesize_scene(
    scene: Scene, body: BodyModel, cache: ObjectCache, config: GraspSynthConfig | None = None
) -> SceneResult:
    """Grasps of one scene (see the module docstring). Never raises for a hard scene: an
    ungraspable object is reported in ``rejected``."""
    return synthesize_scenes([scene], body, cache, config)[0]


def synthesize_scenes(
    scenes: list[Scene], body: BodyModel, cache: ObjectCache,
    config: GraspSynthConfig | None = None,
) -> list[SceneResult]:
    """Grasps of several scenes, their whole-body poses solved in one batch (the solver's cost
    per grasp falls with the batch size). One :class:`SceneResult` per scene, in order."""
    cfg = config or GraspSynthConfig()
    dtype = body.dtype
    searched = [_search(scene, body, cache, cfg) for scene in scenes]
    solvable = [s for s in searched if s.grasps]
    results = {id(s): SceneResult([], 0, s.rejected, [], []) for s in searched
               if not s.grasps}
    if solvable:
        as_t = lambda x: torch.as_tensor(np.asarray(x, np.float64), dtype=dtype)  # noqa: E731

        def per_grasp(value_of) -> torch.Tensor:
            return torch.cat([as_t(value_of(s)).reshape(1, -1).expand(len(s.grasps), -1)
                              for s in solvable])

        owner = torch.cat([torch.full((len(s.grasps),), k) for k, s in enumerate(solvable)])
        grasps = [g for s in solvable for g in s.grasps]
        target = WholeBodyTarget(
            shape=per_grasp(lambda s: s.scene.shape),
            hand_rotations=torch.stack([g.rotations for g in grasps]),
            hand_vertices=torch.stack([g.hand_vertices for g in grasps]),
            approach=per_grasp(lambda s: s.scene.approach_direction),
            look_at=per_grasp(lambda s: s.placed.centre),
            support_centre=per_grasp(lambda s: s.scene.support_centre),
            support_size=per_grasp(lambda s: s.scene.support_size),
        )
        sdf = PosedSurfaces([s.grid for s in solvable for _ in s.grasps],
                            np.stack([s.placed.pose for s in solvable for _ in s.grasps]))
        solved = solve_whole_body(body, target, sdf, cfg.wholebody)
        for k, s in enumerate(solvable):
            items = torch.nonzero(owner == k).flatten()
            results[id(s)] = _judge(s, body, cfg, solved.rotations[items],
                                    solved.translation[items],
                                    {name: t[items] for name, t in solved.terms.items()})
    return [results[id(s)] for s in searched]


def _judge(s: _Searched, body: BodyModel, cfg: GraspSynthConfig, rotations: torch.Tensor,
           translation: torch.Tensor, terms: dict[str, torch.Tensor]) -> SceneResult:
    """Gate one scene's solved grasps and keep the most natural that pass."""
    scene, placed, grasps, rejected = s.scene, s.placed, s.grasps, s.rejected
    count = len(grasps)
    as_t = lambda x: torch.as_tensor(np.asarray(x, np.float64), dtype=body.dtype)  # noqa: E731
    support_c, support_s = as_t(scene.support_centre), as_t(scene.support_size)
    surface = ObjectSurface.from_object(placed)
    gate = grasp_gate(body, rotations, translation, s.shape, surface, support_c, support_s,
                      as_t(placed.centre))
    hand_error = terms["hand"].sqrt().numpy() * 1e3
    passed = gate.passed & (hand_error <= HAND_ERROR_MM)
    for i in range(count):
        reasons = gate.reasons[i] + (["hand off the grasp"] if hand_error[i] > HAND_ERROR_MM
                                     else [])
        for r in reasons:
            rejected[r] += 1
        if reasons:
            rejected["rejected grasps"] += 1
    cost = (terms["natural"] + terms["limits"]).numpy()
    order = [i for i in np.argsort(cost, kind="stable") if passed[i]][: cfg.per_scene]
    sequences, figures, kinds = [], [], []
    for i in order:
        figure = {k: float(v[i]) for k, v in gate.metrics.items()}
        figure.update(hand_error_mm=float(hand_error[i]), naturalness=float(cost[i]),
                      kind=grasps[i].kind)
        figures.append(figure)
        kinds.append(grasps[i].kind)
        sequences.append(Sequence(
            fps=30.0, body_model=body.name, shape=scene.shape,
            rotations=rotations[i:i + 1].numpy(),
            translation=translation[i:i + 1].numpy(),
            object_source=scene.object_source, object_name=scene.object_name,
            object_pose=placed.pose[None], grasp_frame=0,
            contact=gate.contact[i:i + 1], support=scene.support, split=scene.split,
            meta={"generator": GENERATOR_VERSION, "scene": _json_safe(scene.to_dict()),
                  "kind": grasps[i].kind, "metrics": figure}))
    return SceneResult(sequences, count, rejected, figures, kinds)

"""The synthetic corpus: scenes, whole-body static grasps, and the grasp-corpus command.

Conventions (DESIGN §2): right-handed world, +z up, ground z = 0, meters, radians.
"""

from goalgrasp.synth.corpus_grasps import run_grasp_corpus
from goalgrasp.synth.gate import GateResult, grasp_gate
from goalgrasp.synth.grasp_search import GraspSearchConfig, HandGrasp, search_hand_grasps
from goalgrasp.synth.grasps import GraspSynthConfig, ObjectCache, SceneResult, synthesize_scene
from goalgrasp.synth.hand import RightHand
from goalgrasp.synth.scenes import (
    STATURE_M,
    VALIDATION_BUILTINS,
    Scene,
    object_split,
    sample_scene,
    sample_shapes,
    scene_at,
    scene_stream,
    split_of,
)

__all__ = [
    "STATURE_M",
    "VALIDATION_BUILTINS",
    "GateResult",
    "GraspSearchConfig",
    "GraspSynthConfig",
    "HandGrasp",
    "ObjectCache",
    "RightHand",
    "Scene",
    "SceneResult",
    "grasp_gate",
    "object_split",
    "run_grasp_corpus",
    "sample_scene",
    "sample_shapes",
    "scene_at",
    "scene_stream",
    "search_hand_grasps",
    "split_of",
    "synthesize_scene",
]

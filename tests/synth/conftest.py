"""Fixtures shared by the corpus tests."""

import pytest


@pytest.fixture(scope="session")
def goal_grasp(anny_body):
    """One accepted whole-body grasp of a built-in object (the grasp corpus's code)."""
    from goalgrasp.objects import builtin_pool
    from goalgrasp.synth.grasp_search import GraspSearchConfig
    from goalgrasp.synth.grasps import GraspSynthConfig, ObjectCache, synthesize_scene
    from goalgrasp.synth.scenes import scene_at

    pool = builtin_pool()
    cache = ObjectCache(pool)
    cfg = GraspSynthConfig(search=GraspSearchConfig(sites=6, rolls=3, keep=3), per_scene=1)
    for index in (2, 0, 5, 4):
        result = synthesize_scene(scene_at(pool, 3, index, anny_body), anny_body, cache, cfg)
        if result.sequences:
            return result.sequences[0]
    pytest.fail("no grasp accepted in the fixture's scenes")

"""`goalgrasp generate` through the command line on the shipped weights, as a user runs it."""

from __future__ import annotations

import numpy as np

from goalgrasp.cli import main
from goalgrasp.motion import load_motion


def test_generate_writes_a_walk_up_and_grasp_on_the_shipped_weights(anny_body, tmp_path):
    out = tmp_path / "out"
    assert main(["generate", "--object", "mug", "--object-position", "0.6", "0.0", "0.8",
                 "--start-position", "-0.4", "0.0", "--seed", "0", "--formats",
                 "npz,glb,html", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["motion.glb", "motion.html", "motion.npz"]
    motion = load_motion(out / "motion.npz")
    assert motion.fps == 30 and motion.num_frames > 15
    assert motion.grasp_frame == motion.num_frames - 1
    assert motion.meta["seed"] == 0 and motion.meta["object_name"] == "mug"
    # It starts where it was told, standing, and ends with the right hand on the mug.
    assert np.linalg.norm(motion.translation[0, :2] - [-0.4, 0.0]) < 0.05
    assert motion.vertices[0, :, 2].min() > -0.02
    hand = motion.vertices[-1, motion.right_hand_vertex_ids]
    gaps = np.linalg.norm(hand[:, None] - motion.object_vertices[None], axis=-1).min(axis=1)
    assert gaps.min() < 0.01
    assert motion.translation[-1, 0] > motion.translation[0, 0] + 0.1  # it moved towards it
    page = (out / "motion.html").read_text()
    assert "<script" in page and 'src="http' not in page  # self-contained: no network

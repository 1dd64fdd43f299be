"""`--hand right|left|auto` through the command line (generate, grasp, evaluate; issue 17)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from goalgrasp.cli import main
from goalgrasp.motion import load_motion

pytestmark = pytest.mark.usefixtures("one_thread")


def _on_object(motion, ids, frame=-1) -> float:
    hand = motion.vertices[frame, ids]
    return float(np.linalg.norm(hand[:, None] - motion.object_vertices[None], axis=-1).min())


def test_generate_left_writes_every_format_with_the_left_hand(anny_body, tmp_path):
    out = tmp_path / "out"
    assert main(["generate", "--object", "mug", "--object-position", "0.6", "0.1", "0.8",
                 "--start-position", "-0.4", "0.0", "--hand", "left", "--formats",
                 "npz,glb,bvh,mp4,gif,html", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "motion.bvh", "motion.gif", "motion.glb", "motion.html", "motion.mp4", "motion.npz"]
    motion = load_motion(out / "motion.npz")
    assert motion.hand == "left" and motion.meta["hand"] == "left"
    assert set(motion.hand_vertex_ids.tolist()) == set(anny_body.regions.left_hand.tolist())
    assert _on_object(motion, motion.hand_vertex_ids) < 0.01  # the left hand holds the mug
    assert _on_object(motion, motion.right_hand_vertex_ids) > 0.05  # the right does not
    glb = trimesh.load(out / "motion.glb")
    assert len(glb.geometry) >= 2
    assert (out / "motion.bvh").read_text().startswith("HIERARCHY")
    assert (out / "motion.mp4").stat().st_size > 1000 and (out / "motion.gif").stat().st_size > 1000
    page = (out / "motion.html").read_text()
    assert '"hand": "left"' in page or '"hand":"left"' in page


def test_grasp_auto_takes_the_left_hand_for_a_handle_on_the_left(anny_body, tmp_path):
    out = tmp_path / "g"
    # The mug turned 90 degrees: its handle points +y, to the left of an approach along +x.
    assert main(["grasp", "--object", "mug", "--object-position", "0.6", "0.0", "0.8",
                 "--object-yaw", "90", "--hand", "auto", "--out", str(out), "--quiet"]) == 0
    motion = load_motion(out / "grasp.npz")
    assert motion.hand == "left"
    assert motion.meta["hand_choice"]["reason"] == "handle"
    centre = motion.object_vertices.mean(0)
    hand = motion.vertices[0, motion.hand_vertex_ids].mean(0)
    assert float(np.linalg.norm(hand - centre)) < 0.2


def test_evaluate_with_the_left_hand_records_it_in_the_rows(anny_body, tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--objects", "mug", "--heights", "0.8", "--distances", "0.5",
                 "1.5", "--hand", "left", "--grid-max", "0", "--out", str(out),
                 "--quiet"]) == 0
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    generated = [r for record in rows for r in record.get("rows", [])]
    assert generated and all(r.get("hand") == "left" for r in generated)
    # Another hand is another configuration: the folder is refused, not mixed.
    assert main(["evaluate", "--objects", "mug", "--heights", "0.8", "--distances", "0.5",
                 "1.5", "--hand", "right", "--grid-max", "0", "--out", str(out),
                 "--quiet"]) == 2

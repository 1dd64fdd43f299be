"""write_bvh -> read_bvh: the project's BVH writer read back by the project's mocap reader."""

from __future__ import annotations

import numpy as np
import pytest

from goalgrasp.data.mocap import read_bvh
from goalgrasp.export.bvh import write_bvh
from tests.conftest import scripted_motion


@pytest.fixture(scope="module")
def motion(anny_body):
    return scripted_motion(anny_body, frames=10)


@pytest.mark.parametrize(("up", "units", "scale"), [("y", "m", 1.0), ("z", "cm", 0.01)])
def test_written_bvh_reads_back_as_the_motions_joints(anny_body, motion, tmp_path, up, units,
                                                      scale):
    path = write_bvh(tmp_path / "m.bvh", motion, anny_body, up=up, units=units)
    clip = read_bvh(path, scale=scale, up=up,
                    roles={"left_ankle": "foot.L", "right_ankle": "foot.R"})
    assert clip.fps == pytest.approx(motion.fps)
    assert clip.positions.shape[0] == motion.num_frames
    index = {name: i for i, name in enumerate(clip.joint_names)}
    assert set(motion.joint_names) <= set(index)
    got = clip.positions[:, [index[n] for n in motion.joint_names]]
    diff = got - motion.joints
    # The reader only shifts the clip vertically (its lowest standing foot point to z = 0).
    shift = np.median(diff[..., 2])
    assert np.abs(diff[..., :2]).max() < 1e-4
    assert np.abs(diff[..., 2] - shift).max() < 1e-4
    assert list(clip.parents[[index[n] for n in motion.joint_names[1:]]]) == [
        index[motion.joint_names[p]] for p in motion.parents[1:]]

"""The standing-pose helper: soles on the ground, position, heading, relaxed arms, legs under
the hips with level, slightly toed-out feet (the figures of the module docstring)."""

import math

import pytest
import torch

from goalgrasp.body.limits import joint_limits
from goalgrasp.body.smplx import SMPLXBody
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.body.standing import KNEE_FLEX, STANCE_RATIO, TOE_OUT, stance_figures, standing_pose

#: Anny phenotypes of the docstring's table: default (1.83 m), short (1.55 m), tall (1.95 m),
#: heavy (weight 1, muscle 0.3); heights found by bisection on ``body.heights``.
ANNY_TABLE = {"default": ((0.5, 0.72, 0.5, 0.5, 0.5, 0.5), 1.834),
              "short": ((0.5, 0.72, 0.5, 0.5, 0.2392, 0.5), 1.55),
              "tall": ((0.5, 0.72, 0.5, 0.5, 0.6064, 0.5), 1.95),
              "heavy": ((0.5, 0.72, 0.3, 1.0, 0.5, 0.5), 1.834)}


@pytest.fixture(scope="module")
def smplx_body(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GOALGRASP_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield SMPLXBody(write_synthetic_smplx(tmp_path_factory.mktemp("smplx")
                                              / "SMPLX_NEUTRAL.npz"))


def _shapes(body):
    shapes = body.default_shape(4)
    shapes[:, 0] = torch.tensor([0.0, 1.0, 0.3, 0.8])
    shapes[:, 4] = torch.tensor([0.2, 0.6, 0.5, 0.35])
    shapes[:, 3] = torch.tensor([0.2, 0.8, 0.5, 0.5])
    return shapes


def _table(body):
    return torch.tensor([shape for shape, _ in ANNY_TABLE.values()], dtype=body.dtype)


def test_soles_touch_ground_at_position_and_heading(anny_body):
    shapes = _shapes(anny_body)
    position = torch.tensor([[0.0, 0.0], [1.0, 2.0], [-0.5, 0.3], [2.0, -1.0]])
    heading = torch.tensor([0.0, math.pi / 2, -2.0, 3.0])
    rot, trans = standing_pose(anny_body, shapes, position, heading)
    out = anny_body(rot, trans, shapes)
    v = out.vertices
    assert torch.allclose(v[..., 2].min(1).values, torch.zeros(4), atol=1e-5)
    sole = v[:, anny_body.regions.soles]
    assert float(sole[..., 2].min(1).values.abs().max()) < 1e-5  # the soles are the lowest
    assert torch.allclose(out.joints[:, 0, :2], position, atol=1e-6)
    back, front = v[:, anny_body.regions.head_pair[0]], v[:, anny_body.regions.head_pair[1]]
    facing = torch.atan2(front[:, 1] - back[:, 1], front[:, 0] - back[:, 0])
    diff = torch.remainder(facing - heading + math.pi, 2 * math.pi) - math.pi
    assert float(diff.abs().max()) < math.radians(5)


def test_arms_hang_beside_the_body(anny_body):
    shapes = _shapes(anny_body)
    rot, trans = standing_pose(anny_body, shapes, heading=torch.full((4,), -math.pi / 2))
    j = anny_body(rot, trans, shapes).joints
    roles = anny_body.roles
    for side in ("right", "left"):
        shoulder = j[:, roles.index("shoulder", side)]
        wrist = j[:, roles.index("wrist", side)]
        hip = j[:, roles.index("hip", side)]
        arm = wrist - shoulder
        assert bool((arm[:, 2] < -0.4).all())                        # well below the shoulder
        assert bool((arm[:, :2].norm(dim=-1) < 0.2).all())            # nearly vertical
        assert bool(((wrist[:, 2] - hip[:, 2]).abs() < 0.2).all())    # hands near the hips
        lateral = wrist[:, 0] - hip[:, 0]
        assert bool((lateral * (1 if side == "left" else -1) > 0).all())  # outside the thigh


def test_docstring_table_statures(anny_body):
    statures = anny_body.heights(_table(anny_body))
    expected = torch.tensor([stature for _, stature in ANNY_TABLE.values()])
    assert float((statures - expected).abs().max()) < 0.01


def test_legs_under_the_hips_feet_flat(anny_body):
    shapes = _table(anny_body)
    f = stance_figures(anny_body, *standing_pose(anny_body, shapes, legs="relaxed"), shapes)
    hips, ankles = f["hip_separation_m"], f["ankle_separation_m"]
    assert 0.12 <= float(ankles[0]) <= 0.25                      # the default adult
    assert torch.allclose(ankles, STANCE_RATIO * hips, rtol=0.01)  # scales with the body
    assert float(ankles[1]) < float(ankles[0]) < float(ankles[2])  # short < default < tall
    for side in ("left", "right"):
        knee = f[f"knee_deg_{side}"]
        assert float((knee - math.degrees(KNEE_FLEX)).abs().max()) < 0.5  # nearly straight
        assert float(f[f"sole_tilt_deg_{side}"].max()) < 0.5               # soles level
        toe = f[f"toe_out_deg_{side}"]
        assert float((toe - math.degrees(TOE_OUT)).abs().max()) < 0.5      # slight out-toe
        assert float(f[f"sole_height_m_{side}"].abs().max()) < 1e-3        # both on the ground


def test_narrower_than_the_reference_a_pose(anny_body):
    shapes = anny_body.default_shape(1)
    before = stance_figures(anny_body, anny_body.identity_pose(1), torch.zeros(1, 3),
                            shapes)["ankle_separation_m"]
    after = stance_figures(anny_body, *standing_pose(anny_body, shapes, legs="relaxed"),
                           shapes)["ankle_separation_m"]
    assert float(before) > 0.35 and float(before - after) > 0.1
    # The default keeps the reference legs (the start pose the shipped networks know).
    kept = stance_figures(anny_body, *standing_pose(anny_body, shapes), shapes)
    assert abs(float(kept["ankle_separation_m"] - before)) < 1e-3
    with pytest.raises(ValueError, match="legs must be 'relaxed' or 'apose', got 'wide'"):
        standing_pose(anny_body, shapes, legs="wide")


def test_figures_do_not_depend_on_heading_or_position(anny_body):
    shapes = anny_body.default_shape(3)
    rot, trans = standing_pose(anny_body, shapes, torch.tensor([[0.0, 0.0], [1.0, -2.0],
                                                                [3.0, 0.5]]),
                               torch.tensor([0.0, 2.0, -1.0]), legs="relaxed")
    f = stance_figures(anny_body, rot, trans, shapes)
    for name, value in f.items():
        assert float((value - value[0]).abs().max()) < 1e-3, name


def test_smplx_stands_too(smplx_body):
    shapes = smplx_body.default_shape(2)
    shapes[1, :3] = torch.tensor([1.0, -1.0, 0.5])  # a random shape: legs of unequal length
    rot, trans = standing_pose(smplx_body, shapes, heading=torch.tensor([0.0, 1.0]),
                               legs="relaxed")
    f = stance_figures(smplx_body, rot, trans, shapes)
    assert torch.allclose(f["ankle_separation_m"], STANCE_RATIO * f["hip_separation_m"],
                          rtol=0.01)
    for side in ("left", "right"):
        assert float(f[f"sole_tilt_deg_{side}"].max()) < 0.5
        assert float((f[f"toe_out_deg_{side}"] - math.degrees(TOE_OUT)).abs().max()) < 0.5
        assert float(f[f"sole_height_m_{side}"].abs().max()) < 2e-3  # the lower foot lifted
    knees = torch.stack([f["knee_deg_left"], f["knee_deg_right"]])  # the lifted leg bends more
    assert float((knees.min(0).values - math.degrees(KNEE_FLEX)).abs().max()) < 0.5
    assert float(knees.max()) < 20.0


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_within_joint_limits(backend, anny_body, smplx_body):
    body = anny_body if backend == "anny" else smplx_body
    rot, _ = standing_pose(body, body.default_shape(1), legs="relaxed")
    assert float(joint_limits(body).violation(rot).max()) < math.radians(0.5)


def test_bad_position_shape(anny_body):
    with pytest.raises(ValueError, match=r"position must have shape \(1, 2\)"):
        standing_pose(anny_body, anny_body.default_shape(), torch.zeros(1, 3))

"""Joint limits: anatomical frames, tables, penalty, checked on posed joints of both backends."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import roma
import torch

from goalgrasp.body.limits import (
    ANGLE_NAMES,
    joint_limits,
    swing_twist_angles,
    swing_twist_matrix,
)
from goalgrasp.body.limits_tables import ANNY_TABLE, SMPLX_TABLE
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.body.standing import standing_pose

RAD = math.pi / 180

# Right-side joints per backend, by role.
NAMES = {
    "anny": dict(hip="upperleg01.R", knee="lowerleg01.R", ankle="foot.R",
                 shoulder="upperarm01.R", elbow="lowerarm01.R", forearm="lowerarm02.R",
                 wrist="wrist.R", index1="finger2-1.R", index2="finger2-2.R",
                 index3="finger2-3.R", middle1="finger3-1.R", pinky1="finger5-1.R",
                 thumb1="finger1-1.R", thumb2="finger1-2.R", thumb3="finger1-3.R",
                 spine="spine01", neck="neck01", head="head", eye="eye.R"),
    "smplx": dict(hip="right_hip", knee="right_knee", ankle="right_ankle",
                  shoulder="right_shoulder", elbow="right_elbow", forearm=None,
                  wrist="right_wrist", index1="right_index1", index2="right_index2",
                  index3="right_index3", middle1="right_middle1", pinky1="right_pinky1",
                  thumb1="right_thumb1", thumb2="right_thumb2", thumb3="right_thumb3",
                  spine="spine3", neck="neck", head="head", eye="right_eye_smplhf"),
}


@pytest.fixture(scope="module")
def smplx_body(tmp_path_factory):
    from goalgrasp.body.smplx import SMPLXBody

    path = write_synthetic_smplx(tmp_path_factory.mktemp("limits") / "SMPLX_NEUTRAL.npz")
    return SMPLXBody(path, dtype=torch.float64)


@pytest.fixture(scope="module")
def bodies(anny_body64, smplx_body):
    return {"anny": (anny_body64, joint_limits(anny_body64)),
            "smplx": (smplx_body, joint_limits(smplx_body))}


def _angles(body, limits, changes: dict[str, tuple[float, float, float]]) -> torch.Tensor:
    """(1, J, 3) radians: neutral everywhere except ``changes`` (degrees)."""
    angles = torch.zeros(1, body.num_joints, 3, dtype=body.dtype)
    for name, values in changes.items():
        angles[0, body.joint_index(name)] = torch.tensor(values, dtype=body.dtype) * RAD
    return angles


def _pose(body, limits, changes: dict[str, tuple[float, float, float]]):
    """Posed body (neutral everywhere except ``changes``, degrees), one sample."""
    rot = limits.from_angles(_angles(body, limits, changes))
    return body(rot, torch.zeros(1, 3, dtype=body.dtype), body.default_shape())


def _moved(body, limits, changes, joint: str) -> torch.Tensor:
    """(3,) displacement of ``joint`` from the neutral pose when ``changes`` are applied."""
    j = body.joint_index(joint)
    return _pose(body, limits, changes).joints[0, j] - _pose(body, limits, {}).joints[0, j]


def _palm(body, names, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Right palm normal and radial direction from posed joints (the documented rule)."""
    w, i, p = (joints[body.joint_index(names[k])] for k in ("wrist", "index1", "pinky1"))
    h = (i + p) / 2 - w
    l = i - p
    n = torch.linalg.cross(l, h)
    return n / n.norm(), l / l.norm()


def _tip_vertices(body, joint: str, count: int = 10) -> torch.Tensor:
    """Ids of the vertices mostly skinned to ``joint`` farthest from it (its bone's tip)."""
    j = body.joint_index(joint)
    weights = torch.zeros(body.num_vertices, dtype=body.dtype).scatter_add_(
        0, torch.arange(body.num_vertices).repeat_interleave(body.skin_indices.shape[1]),
        torch.where(body.skin_indices == j, body.skin_weights, 0).flatten())
    ids = torch.nonzero(weights > 0.7)[:, 0]
    rest = body.rest(body.default_shape())
    dist = (rest.vertices[0, ids] - rest.joints[0, j]).norm(dim=-1)
    return ids[torch.argsort(dist, descending=True)[:count]]


# --- tables --------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_tables_cover_every_joint(bodies, backend):
    body, limits = bodies[backend]
    table = ANNY_TABLE if backend == "anny" else SMPLX_TABLE
    assert set(table) == set(body.joint_names)
    assert limits.num_joints == body.num_joints == (76 if backend == "anny" else 55)
    lower, upper = limits.lower, limits.upper
    assert bool((lower < upper).all())
    limited = torch.isfinite(lower).all(-1)
    assert int((~limited).sum()) == 1 and not bool(limited[0])  # only the root is free
    assert bool((lower[1:] <= 0).all()) and bool((upper[1:] >= 0).all())  # neutral inside
    # The frames are rotations; the distal twist axis is the reference bone direction.
    for frames in (limits.distal, limits.proximal):
        eye = torch.eye(3, dtype=frames.dtype)
        assert torch.allclose(frames @ frames.transpose(-1, -2), eye.expand_as(frames),
                              atol=1e-9)
        assert torch.allclose(torch.linalg.det(frames), torch.ones(len(frames), dtype=frames.dtype))
    ref = body(body.identity_pose(), torch.zeros(1, 3, dtype=body.dtype),
               body.default_shape()).joints[0]
    knee, ankle = (body.joint_index(NAMES[backend][k]) for k in ("knee", "ankle"))
    shin = (ref[ankle] - ref[knee]) / (ref[ankle] - ref[knee]).norm()
    assert torch.allclose(limits.distal[knee][:, 2], shin, atol=1e-6)


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_reference_and_standing_pose_within(bodies, backend):
    body, limits = bodies[backend]
    assert bool(limits.within(body.identity_pose(), tol_deg=0.0).all())
    assert limits.clamp_report(body.identity_pose()) == []
    shape = body.default_shape(3)
    if backend == "anny":
        shape[:, 0] = torch.tensor([0.0, 1.0, 0.3])
        shape[:, 4] = torch.tensor([0.2, 0.6, 0.5])
    else:
        shape[:, :3] = torch.tensor([[0.5, -0.5, 1.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    rot, _ = standing_pose(body, shape, heading=torch.tensor([0.0, 1.0, -2.5], dtype=body.dtype))
    assert bool(limits.within(rot, tol_deg=0.0).all()), limits.clamp_report(rot)
    assert float(limits.penalty(rot).abs().max()) == 0.0


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_neutral_offsets_of_the_reference_pose(bodies, backend):
    """Anny's A-pose and SMPL-X's T-pose measured from the anatomical neutral."""
    body, limits = bodies[backend]
    n = NAMES[backend]
    ang = limits.angles(body.identity_pose())[0] / RAD
    shoulder = ang[body.joint_index(n["shoulder"])]
    elbow = ang[body.joint_index(n["elbow"])]
    if backend == "anny":
        assert 35 < float(shoulder[1]) < 50  # A-pose abduction
        assert 35 < float(elbow[0]) < 50  # forearms bent forward
        assert 5 < float(ang[body.joint_index(n["index2"]), 0]) < 25  # fingers curled
    else:
        assert abs(float(shoulder[1]) - 90) < 2  # T-pose
        assert abs(float(elbow[0])) < 10
    # Neutral: upper arm hanging straight down, forearm in line, thumb forward, fingers straight.
    out = _pose(body, limits, {})
    j = out.joints[0]
    upper = j[body.joint_index(n["elbow"])] - j[body.joint_index(n["shoulder"])]
    fore = j[body.joint_index(n["wrist"])] - j[body.joint_index(n["elbow"])]
    down = torch.tensor([0.0, 0.0, -1.0], dtype=body.dtype)
    assert float(upper @ down / upper.norm()) > math.cos(2 * RAD)
    assert float(fore @ down / fore.norm()) > math.cos(2 * RAD)
    palm, radial = _palm(body, n, j)
    assert float(palm[0]) > 0.9  # right palm faces the body (+x)
    assert float(radial[1]) < -0.9  # thumb side forward
    i1, i2, i3 = (j[body.joint_index(n[k])] for k in ("index1", "index2", "index3"))
    seg1, seg2 = (i2 - i1) / (i2 - i1).norm(), (i3 - i2) / (i3 - i2).norm()
    assert float(seg1 @ seg2) > math.cos(1 * RAD)


# --- directions of the anatomical motions (right side) -----------------------------------
@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_leg_motions(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    moved = _moved(body, limits, {n["knee"]: (60, 0, 0)}, n["ankle"])
    assert float(moved[1]) > 0.2 and float(moved[2]) > 0.1  # heel back and up
    moved = _moved(body, limits, {n["hip"]: (60, 0, 0)}, n["knee"])
    assert float(moved[1]) < -0.2 and float(moved[2]) > 0.1  # thigh forward and up
    moved = _moved(body, limits, {n["hip"]: (0, 30, 0)}, n["knee"])
    assert float(moved[0]) < -0.1  # abduction: the right knee goes to -x
    # Internal rotation of the hip with the knee bent swings the foot outwards.
    bent = {n["knee"]: (90, 0, 0)}
    foot = _pose(body, limits, {**bent, n["hip"]: (0, 0, 30)}).joints[0, body.joint_index(
        n["ankle"])] - _pose(body, limits, bent).joints[0, body.joint_index(n["ankle"])]
    assert float(foot[0]) < -0.1


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_ankle_motions(bodies, backend):
    body, limits = bodies[backend]
    ankle = NAMES[backend]["ankle"]
    vertices = _pose(body, limits, {}).vertices[0]
    foot = _tip_vertices(body, ankle, count=200)
    toes = foot[torch.argsort(vertices[foot, 1])[:20]]  # the most forward foot vertices
    up = _pose(body, limits, {ankle: (15, 0, 0)}).vertices[0]
    assert float((up[toes, 2] - vertices[toes, 2]).mean()) > 0.02  # dorsiflexion lifts toes
    inv = _pose(body, limits, {ankle: (0, 0, 25)}).vertices[0] - vertices
    x = vertices[foot, 0]
    medial, lateral = foot[x > x.mean() + 0.02], foot[x < x.mean() - 0.02]
    assert float(inv[medial, 2].mean() - inv[lateral, 2].mean()) > 0.01  # inversion


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_arm_motions(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    joints0 = _pose(body, limits, {}).joints[0]
    sh = joints0[body.joint_index(n["shoulder"])]
    moved = _moved(body, limits, {n["elbow"]: (90, 0, 0)}, n["wrist"])
    assert float(moved[1]) < -0.15 and float(moved[2]) > 0.15  # hand forward, up
    elbow = _pose(body, limits, {n["shoulder"]: (90, 0, 0)}).joints[0, body.joint_index(n["elbow"])]
    assert float(elbow[1] - sh[1]) < -0.2 and abs(float(elbow[2] - sh[2])) < 0.03  # forward
    elbow = _pose(body, limits, {n["shoulder"]: (0, 90, 0)}).joints[0, body.joint_index(n["elbow"])]
    assert float(elbow[0] - sh[0]) < -0.2 and abs(float(elbow[2] - sh[2])) < 0.03  # to the side
    # Internal rotation with the elbow bent brings the hand across the belly (+x).
    bent = {n["elbow"]: (90, 0, 0)}
    hand = (_pose(body, limits, {**bent, n["shoulder"]: (0, 0, 40)}).joints[0]
            - _pose(body, limits, bent).joints[0])[body.joint_index(n["wrist"])]
    assert float(hand[0]) > 0.1
    # Pronation turns the right palm from facing the body (+x) to facing backwards (+y).
    turn = {n["elbow"]: (0, 0, 30), n["forearm"]: (0, 0, 30)} if n["forearm"] else {
        n["elbow"]: (0, 0, 60)}
    palm, _ = _palm(body, n, _pose(body, limits, turn).joints[0])
    assert float(palm[1]) > 0.8


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_hand_motions(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    palm, radial = _palm(body, n, _pose(body, limits, {}).joints[0])
    ulnar = -radial
    assert float(_moved(body, limits, {n["wrist"]: (40, 0, 0)}, n["middle1"]) @ palm) > 0.03
    assert float(_moved(body, limits, {n["wrist"]: (0, 15, 0)}, n["middle1"]) @ radial) > 0.01
    assert float(_moved(body, limits, {n["index1"]: (60, 0, 0)}, n["index3"]) @ palm) > 0.02
    assert float(_moved(body, limits, {n["index2"]: (60, 0, 0)}, n["index3"]) @ palm) > 0.01
    assert float(_moved(body, limits, {n["index1"]: (0, 15, 0)}, n["index3"]) @ radial) > 0.005
    assert float(_moved(body, limits, {n["thumb1"]: (30, 0, 0)}, n["thumb3"]) @ ulnar) > 0.01
    assert float(_moved(body, limits, {n["thumb1"]: (0, 30, 0)}, n["thumb3"]) @ palm) > 0.01
    assert float(_moved(body, limits, {n["thumb2"]: (40, 0, 0)}, n["thumb3"]) @ ulnar) > 0.005
    # The distal phalanx (a leaf bone): its tip vertices curl towards the palm.
    tips = _tip_vertices(body, n["index3"], count=5)
    curl = (_pose(body, limits, {n["index3"]: (60, 0, 0)}).vertices[0, tips]
            - _pose(body, limits, {}).vertices[0, tips]).mean(0)
    assert float(curl @ palm) > 0.003
    tips = _tip_vertices(body, n["thumb3"], count=5)
    curl = (_pose(body, limits, {n["thumb3"]: (60, 0, 0)}).vertices[0, tips]
            - _pose(body, limits, {}).vertices[0, tips]).mean(0)
    assert float(curl @ ulnar) > 0.003


def test_anny_finger_flexion_turns_about_the_knuckle_line(bodies):
    """Right hand: flexion is (close to) a positive turn about l = little -> index knuckle."""
    body, limits = bodies["anny"]
    j = body(body.identity_pose(), torch.zeros(1, 3, dtype=body.dtype),
             body.default_shape()).joints[0]
    l = j[body.joint_index("finger2-1.R")] - j[body.joint_index("finger5-1.R")]
    l = l / l.norm()
    for finger in range(2, 6):
        for segment in range(1, 4):
            axis = limits.distal[body.joint_index(f"finger{finger}-{segment}.R"), :, 0]
            assert float(axis @ l) > math.cos(35 * RAD)  # the index fans ~20-30 deg radially


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_clavicle_eye_and_jaw_motions(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    clavicle = "clavicle.R" if backend == "anny" else "right_collar"
    assert float(_moved(body, limits, {clavicle: (0, 15, 0)}, n["shoulder"])[2]) > 0.01
    assert float(_moved(body, limits, {clavicle: (15, 0, 0)}, n["shoulder"])[1]) < -0.01
    # Leaf bones: turn their bone axis (the parents are neutral = reference here).
    cases = [(n["eye"], (20, 0, 0), 2, -1),  # look down
             (n["eye"], (0, 20, 0), 0, -1)]  # abduction: the right eye looks to -x
    if backend == "smplx":
        cases.append(("jaw", (20, 0, 0), 2, -1))  # open the mouth: chin down
    for joint, angles, axis, sign in cases:
        j = body.joint_index(joint)
        rot = limits.from_angles(_angles(body, limits, {joint: angles}))[0, j]
        bone = limits.distal[j, :, 2]
        assert float((rot @ bone - bone)[axis]) * sign > 0.1, joint


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_trunk_and_head_motions(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    moved = _moved(body, limits, {n["spine"]: (20, 0, 0)}, n["head"])
    assert float(moved[1]) < -0.03  # forward
    assert float(_moved(body, limits, {n["spine"]: (0, 15, 0)}, n["head"])[0]) > 0.03  # left
    assert float(_moved(body, limits, {n["neck"]: (0, 0, 15)}, n["eye"])[0]) > 0.01  # turn left
    moved = _moved(body, limits, {n["head"]: (20, 0, 0)}, n["eye"])
    assert float(moved[2]) < -0.005  # nod: the eyes go down


# --- limits --------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_knee_limits(bodies, backend):
    body, limits = bodies[backend]
    k = body.joint_index(NAMES[backend]["knee"])
    # Hyper-extension by 30 deg about the world's lateral axis (heel forward): the knee allows
    # 10, so it violates by about 20.
    rot = body.identity_pose()
    rot[0, k] = roma.rotvec_to_rotmat(torch.tensor([-30.0 * RAD, 0.0, 0.0], dtype=body.dtype))
    angle = limits.angles(rot)[0, k] / RAD
    viol = limits.violation(rot)[0, k] / RAD
    assert abs(float(angle[0]) + 30) < 2 and abs(float(viol[0]) - 20) < 2
    assert not bool(limits.within(rot)[0])
    name, angle_name, value, limit = limits.clamp_report(rot)[0]
    assert (name, angle_name, limit) == (NAMES[backend]["knee"], "flexion", pytest.approx(-10))
    assert abs(value + 30) < 2
    assert limits.clamp_report(rot[0]) == limits.clamp_report(rot)  # one pose (J, 3, 3)
    # 90 deg of flexion is fine, 170 is not.
    knee = NAMES[backend]["knee"]
    flexed = limits.from_angles(_angles(body, limits, {knee: (90, 0, 0)}))
    assert bool(limits.within(flexed, tol_deg=0.0)[0]) and float(limits.penalty(flexed)[0]) == 0
    over = limits.from_angles(_angles(body, limits, {knee: (170, 0, 0)}))
    assert abs(float(limits.violation(over)[0, k, 0]) / RAD - 35) < 1e-6
    assert float(limits.penalty(over)[0]) == pytest.approx((35 * RAD) ** 2)


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_limits_of_other_families(bodies, backend):
    body, limits = bodies[backend]
    n = NAMES[backend]
    cases = [  # joint, angles (deg), expected violation (deg) of (flexion, abduction, twist)
        (n["elbow"], (170, 0, 0), (20, 0, 0)),
        (n["elbow"], (-25, 0, 0), (15, 0, 0)),
        (n["wrist"], (0, 40, 0), (0, 20, 0)),  # radial deviation 20 allowed
        (n["wrist"], (0, -40, 0), (0, 10, 0)),  # ulnar deviation 30 allowed
        (n["index1"], (120, 0, 0), (20, 0, 0)),
        (n["index2"], (-25, 0, 0), (20, 0, 0)),
        (n["hip"], (0, -50, 0), (0, 20, 0)),  # adduction 30 allowed
        (n["shoulder"], (-80, 0, 0), (20, 0, 0)),  # extension 60 allowed
        (n["ankle"], (40, 0, 0), (20, 0, 0)),  # dorsiflexion 20 allowed
    ]
    for joint, angles, expected in cases:
        rot = limits.from_angles(_angles(body, limits, {joint: angles}))
        viol = limits.violation(rot)[0] / RAD
        j = body.joint_index(joint)
        assert torch.allclose(viol[j], torch.tensor(expected, dtype=body.dtype), atol=1e-6), joint
        others = torch.cat([viol[:j], viol[j + 1:]])
        assert float(others.abs().max()) < 1e-6, joint


def test_penalty_zero_inside_positive_outside_and_gradient_points_inside(bodies):
    body, limits = bodies["anny"]
    knee = body.joint_index(NAMES["anny"]["knee"])
    inside = limits.from_angles(_angles(body, limits, {NAMES["anny"]["knee"]: (60, 3, 5)}))
    outside = limits.from_angles(_angles(body, limits, {NAMES["anny"]["knee"]: (160, 12, 5)}))
    rot = torch.cat([inside, outside])
    omega = torch.zeros(2, 3, dtype=body.dtype, requires_grad=True)
    turned = rot.clone()
    turned[:, knee] = roma.rotvec_to_rotmat(omega) @ rot[:, knee]
    pen = limits.penalty(turned)
    pen.sum().backward()
    pen = pen.detach()
    assert float(pen[0]) == 0.0 and float(pen[1]) > 0.0
    grad = omega.grad
    assert float(grad[0].abs().max()) == 0.0 and float(grad[1].norm()) > 0
    step = rot.clone()
    step[1, knee] = roma.rotvec_to_rotmat(-0.05 * grad[1] / grad[1].norm()) @ rot[1, knee]
    assert float(limits.penalty(step)[1]) < float(pen[1])
    before, after = limits.violation(rot)[1, knee], limits.violation(step)[1, knee]
    assert float(after[0]) < float(before[0]) and float(after[1]) < float(before[1])
    # Weights scale per joint or per angle.
    w = torch.zeros(body.num_joints, dtype=body.dtype)
    assert float(limits.penalty(outside, weights=w)[0]) == 0.0
    w3 = torch.zeros(body.num_joints, 3, dtype=body.dtype)
    w3[knee, 0] = 2.0
    expected = 2 * float(limits.violation(outside)[0, knee, 0]) ** 2
    assert float(limits.penalty(outside, weights=w3)[0]) == pytest.approx(expected)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gradients_finite_at_identity_and_singularities(anny_body64, dtype):
    limits = joint_limits(anny_body64).to(dtype)
    knee, elbow = anny_body64.joint_index("lowerleg01.R"), anny_body64.joint_index("lowerarm01.R")
    near = torch.zeros(4, limits.num_joints, 3, dtype=dtype)
    near[1, knee, 0] = math.pi - 1e-4  # swing next to the 180 deg singularity
    near[2, knee, 0] = math.pi  # on it
    near[3, elbow, 2] = math.pi  # twist of 180 deg
    rot = limits.from_angles(near)
    rot[0] = torch.eye(3, dtype=dtype)  # the reference pose itself
    rot.requires_grad_(True)
    angles = limits.angles(rot)
    (angles.sum() + limits.penalty(rot).sum()).backward()
    angles = angles.detach()
    assert bool(torch.isfinite(angles).all())
    assert abs(float(angles[1, knee, 0]) - (math.pi - 1e-4)) < 1e-3
    assert abs(abs(float(angles[2, knee, 0])) - math.pi) < 1e-3  # not collapsed to 0
    assert bool(torch.isfinite(rot.grad).all())


def test_swing_twist_round_trip_and_gradcheck():
    gen = torch.Generator().manual_seed(0)
    angles = (torch.rand(500, 3, generator=gen, dtype=torch.float64) - 0.5) * torch.tensor(
        [3.0, 3.0, 6.0], dtype=torch.float64)
    angles = angles[angles[:, :2].norm(dim=-1) < 3.0]
    assert torch.allclose(swing_twist_angles(swing_twist_matrix(angles)), angles, atol=1e-10)
    # Pure flexion is the swing's first component; pure twist the third.
    r = roma.rotvec_to_rotmat(torch.tensor([[0.7, 0.0, 0.0], [0.0, 0.0, -1.2]],
                                           dtype=torch.float64))
    assert torch.allclose(swing_twist_angles(r), torch.tensor([[0.7, 0, 0], [0, 0, -1.2]],
                                                              dtype=torch.float64))
    rot = roma.random_rotmat(4, generator=gen, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda m: swing_twist_angles(roma.special_procrustes(m)),
                                    (rot,))


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_from_angles_round_trip_and_dtypes(bodies, backend):
    body, limits = bodies[backend]
    gen = torch.Generator().manual_seed(1)
    lo = torch.where(torch.isfinite(limits.lower), limits.lower, -1.0)
    hi = torch.where(torch.isfinite(limits.upper), limits.upper, 1.0)
    angles = lo + (hi - lo) * torch.rand(8, body.num_joints, 3, generator=gen,
                                         dtype=torch.float64)
    rot = limits.from_angles(angles)
    assert torch.allclose(limits.angles(rot), angles, atol=1e-9)
    assert bool(limits.within(rot, tol_deg=0.0).all())
    assert float(limits.penalty(rot).abs().max()) == 0.0
    limits32 = joint_limits(body).to(torch.float32)
    assert limits32.lower.dtype == torch.float32
    a32 = limits32.angles(rot.float())
    assert a32.dtype == torch.float32
    assert float((a32.double() - angles).abs().max()) < 1e-3
    # Any number of leading dimensions.
    assert limits.angles(rot.reshape(2, 4, body.num_joints, 3, 3)).shape == (
        2, 4, body.num_joints, 3)
    assert limits.penalty(rot.reshape(2, 4, body.num_joints, 3, 3)).shape == (2, 4)


def test_clamp_report_batch(bodies):
    body, limits = bodies["anny"]
    rot = limits.from_angles(torch.cat([
        _angles(body, limits, {"lowerleg01.R": (150, 0, 0), "wrist.R": (0, 30, 0)}),
        _angles(body, limits, {"lowerleg01.R": (140, 0, 0)}),
    ]))
    report = limits.clamp_report(rot)
    assert [r[:2] for r in report] == [("lowerleg01.R", "flexion"), ("wrist.R", "abduction")]
    assert report[0][2:] == (pytest.approx(150), pytest.approx(135))
    assert report[1][2:] == (pytest.approx(30), pytest.approx(20))
    assert limits.clamp_report(rot, top=1) == report[:1]
    assert limits.clamp_report(rot, tol_deg=12) == report[:1]
    assert set(ANGLE_NAMES) == {"flexion", "abduction", "twist"}
    assert bool(limits.within(rot, tol_deg=20).all()) and not bool(limits.within(rot).any())


def test_bad_inputs(bodies):
    body, limits = bodies["anny"]
    with pytest.raises(ValueError, match=r"rotations must have shape \(\.\.\., 76, 3, 3\)"):
        limits.angles(torch.zeros(2, 75, 3, 3))
    with pytest.raises(ValueError, match=r"got \(76, 3\)"):
        limits.penalty(torch.zeros(76, 3))
    with pytest.raises(ValueError, match=r"angles must have shape \(\.\.\., 76, 3\)"):
        limits.from_angles(torch.zeros(1, 76, 2))
    with pytest.raises(TypeError, match="floating"):
        limits.angles(torch.zeros(1, 76, 3, 3, dtype=torch.long))
    with pytest.raises(TypeError, match="torch.Tensor"):
        limits.angles([[0.0]])
    with pytest.raises(ValueError, match=r"weights must have shape \(76,\) or \(76, 3\)"):
        limits.penalty(body.identity_pose(), weights=torch.ones(3))
    with pytest.raises(ValueError, match=r"No joint limits for body model 'foo'"):
        joint_limits(SimpleNamespace(name="foo", joint_names=["root"]))
    with pytest.raises(ValueError, match="table joints"):
        joint_limits(SimpleNamespace(name="anny", joint_names=["root", "toe1-1.L"]))


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_angle_rates_are_the_derivatives_of_from_angles(bodies, backend):
    body, limits = bodies[backend]
    torch.manual_seed(0)
    for scale in (1.0, 1e-6):  # away from and at the neutral pose (the small-angle branch)
        angles = scale * torch.randn(3, body.num_joints, 3, dtype=torch.float64)
        rot, rates = limits.from_angles(angles), limits.angle_rates(angles)
        for k in range(3):
            step = torch.zeros_like(angles)
            step[..., k] = 1e-6
            d_rot = (limits.from_angles(angles + step) - limits.from_angles(angles - step)) / 2e-6
            skew = d_rot @ rot.transpose(-1, -2)  # skew(xi_k) when R(angles) turns as claimed
            xi = torch.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], -1)
            assert torch.allclose(xi, rates[..., k], atol=1e-6), (backend, scale, k)

"""Joint roles (goalgrasp.body.roles) of every backend: Anny and the synthetic SMPL-X model."""

from __future__ import annotations

import pytest
import torch

from goalgrasp.body.anny_body import ANNY_TOE_BONES, anny_roles
from goalgrasp.body.roles import (
    CENTRE_ROLES,
    OPTIONAL_ROLES,
    ROLES,
    SIDED_ROLES,
    SINGLE_ROLES,
    JointRoles,
)
from goalgrasp.body.smplx import SMPLXBody
from goalgrasp.body.smplx_file import SMPLX_JOINT_NAMES, SMPLX_ROLES
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx


@pytest.fixture(scope="module")
def smplx_body(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GOALGRASP_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        path = write_synthetic_smplx(tmp_path_factory.mktemp("smplx"))
        yield SMPLXBody(path)


@pytest.fixture(params=["anny", "smplx"])
def body(request, anny_body, smplx_body):
    return anny_body if request.param == "anny" else smplx_body


def test_every_role_resolves(body):
    roles = body.roles
    assert roles.backend == body.name and roles.joint_names == tuple(body.joint_names)
    for role in ROLES:
        names = roles.names(role)
        assert names or role in OPTIONAL_ROLES, role
        ids = roles.ids(role)
        assert ids.dtype == torch.long and [body.joint_names[i] for i in ids] == list(names)
        if role in SINGLE_ROLES and role in CENTRE_ROLES:
            assert body.joint_names[roles.index(role)] == names[0]
        elif role in SINGLE_ROLES:
            left, right = roles.pair(role)
            assert (left, right) == (roles.index(role, "left"), roles.index(role, "right"))
    assert roles.index("root") == 0
    for side in ("left", "right"):
        hand = roles.names("hand", side)
        assert hand == (*roles.names("wrist", side), *roles.names("palm", side),
                        *roles.names("fingers", side))
        assert all(len(roles.names(f, side)) == 3 for f in ("thumb", "index", "middle", "ring",
                                                            "pinky"))
        assert roles.names("foot", side) == (*roles.names("ankle", side),
                                             *roles.names("toes", side))
        leg, arm = roles.names("leg", side), roles.names("arm", side)
        assert leg[0] == roles.names("hip", side)[0] and arm[-1] == roles.names("wrist", side)[0]
        # A chain, proximal to distal: every joint's parent is the previous one or above it.
        for chain in (leg, arm):
            ids = [body.joint_index(n) for n in chain]
            assert all(body.parents[b] in ids[:k + 1] for k, b in enumerate(ids[1:]))
    assert roles.mask(*ROLES).all()  # every joint has a role


def test_sides_follow_the_rest_pose_x(body):
    """+x is the body's left: left joints (or their bones' vertices) lie at x > 0, right ones
    at x < 0, centre ones on x = 0, and twins mirror each other."""
    roles = body.roles
    with torch.no_grad():
        rest = body.rest(body.default_shape())
    joints, vertices = rest.joints[0].double(), rest.vertices[0].double()
    owner = body.skin_indices[torch.arange(body.num_vertices), body.skin_weights.argmax(1)]
    for j, name in enumerate(body.joint_names):
        side = roles.side_of(name)
        assert side == roles.side_of(j) == roles.sides[j]
        x = float(joints[j, 0])
        own = vertices[owner == j, 0]
        if side is None:
            assert abs(x) < 0.005, name
            continue
        sign = 1.0 if side == "left" else -1.0
        assert sign * x > -1e-6, name
        if len(own):
            assert sign * float(own.mean()) > 0.01, name
    mirrored = joints[roles.mirror] * joints.new_tensor([-1.0, 1.0, 1.0])
    assert float((mirrored - joints).abs().max()) < 0.005


def test_mirror_is_an_involution(body):
    roles = body.roles
    mirror = roles.mirror
    assert torch.equal(mirror[mirror], torch.arange(body.num_joints))
    for j, name in enumerate(body.joint_names):
        twin = roles.mirror_name(name)
        assert body.joint_index(twin) == int(mirror[j])
        flip = {"left": "right", "right": "left", None: None}
        assert roles.side_of(twin) == flip[roles.side_of(name)]
    for role in SIDED_ROLES:
        assert torch.equal(mirror[roles.ids(role, "left")], roles.ids(role, "right"))


def test_masks_and_sides(anny_body):
    roles = anny_body.roles
    wrists = roles.mask("wrist")
    assert wrists.sum() == 2 and wrists[anny_body.joint_index("wrist.L")]
    right = roles.mask("hand", "eye", side="right")
    assert right.sum() == 1 + 4 + 15 + 1 and not right[anny_body.joint_index("wrist.L")]
    assert roles.names("thumb", "right") == ("finger1-1.R", "finger1-2.R", "finger1-3.R")
    assert roles.names("toes") == ()  # anny-notoes has no toe bones


def test_full_anny_rig_puts_the_toes_in_the_feet(anny_body):
    toes = [f"{t}.{s}" for s in ("L", "R") for t in ANNY_TOE_BONES]
    roles = anny_roles(anny_body.joint_names + toes)
    assert len(roles.names("toes", "left")) == 14 == len(ANNY_TOE_BONES)
    assert roles.names("foot", "right") == ("foot.R", *(f"{t}.R" for t in ANNY_TOE_BONES))
    assert roles.names("leg", "left")[-1] == "toe5-3.L"
    assert roles.mirror_name("toe2-3.L") == "toe2-3.R"


def test_smplx_roles_are_the_bodys(smplx_body):
    assert smplx_body.roles is SMPLX_ROLES
    assert SMPLX_ROLES.names("toes") == ("left_foot", "right_foot")
    assert SMPLX_ROLES.names("jaw") == ("jaw",) and SMPLX_ROLES.names("palm") == ()


@pytest.mark.parametrize("call, message", [
    (lambda r: r.names("knees"), r"^Unknown joint role 'knees'; available: \["),
    (lambda r: r.ids("hands", "right"), r"^Unknown joint role 'hands'"),
    (lambda r: r.mask("wrist", "fingerz"), r"^Unknown joint role 'fingerz'"),
    (lambda r: r.pair("kneecap"), r"^Unknown joint role 'kneecap'"),
    (lambda r: r.names("wrist", "up"), r"^side must be 'left', 'right' or None, got 'up'"),
    (lambda r: r.names("head", "left"), r"^joint role 'head' is on the centre line"),
    (lambda r: r.pair("head"), r"^joint role 'head' is on the centre line; it has no pair"),
    (lambda r: r.index("wrist"), r"^joint role 'wrist' has a joint per side"),
    (lambda r: r.index("spine"), r"^joint role 'spine' holds 3 joints, not one"),
    (lambda r: r.side_of("elbow"), r"^Unknown joint 'elbow' for body model 'smplx'"),
    (lambda r: r.side_of(55), r"^joint must be a name or an index in \[0, 55\), got 55"),
])
def test_bad_queries_give_one_line_errors(call, message):
    with pytest.raises(ValueError, match=message) as err:
        call(SMPLX_ROLES)
    assert "\n" not in str(err.value)


def _tables():
    left = {r: SMPLX_ROLES.left[r] for r in SIDED_ROLES if r not in ("foot", "fingers", "hand")}
    right = {r: SMPLX_ROLES.right[r] for r in left}
    return left, right, dict(SMPLX_ROLES.centre)


@pytest.mark.parametrize("change, message", [
    (lambda left, right, centre: left.pop("elbow"), "the left roles must be"),
    (lambda left, right, centre: left.update(knee=("kneecap",)), r"unknown joints \['kneecap'\]"),
    (lambda left, right, centre: left.update(knee=()), "left 'knee' must be one joint"),
    (lambda left, right, centre: left.update(eye=("left_eye_smplhf", "jaw")), "must be one joint"),
    (lambda left, right, centre: right.update(forearm=()), "'forearm' is empty"),
    (lambda left, right, centre: right.update(palm=("right_wrist",)),
     "has 0 left joints but 1 right ones"),
    (lambda left, right, centre: (left.update(palm=("right_wrist",)),
                                  right.update(palm=("left_wrist",))), "contradict"),
    (lambda left, right, centre: centre.update(jaw=()), r"joints \['jaw'\] have no role"),
    (lambda left, right, centre: centre.update(jaw=("jaw", "left_hip")),
     r"centre joints \['left_hip'\] also have a side"),
])
def test_a_bad_table_is_refused(change, message):
    left, right, centre = _tables()
    change(left, right, centre)
    with pytest.raises(ValueError, match=message) as err:
        JointRoles("smplx", tuple(SMPLX_JOINT_NAMES), left, right, centre)
    assert "\n" not in str(err.value)


def test_the_table_is_frozen():
    with pytest.raises(AttributeError):
        SMPLX_ROLES.backend = "other"
    with pytest.raises(TypeError):
        SMPLX_ROLES.left["wrist"] = ("left_elbow",)

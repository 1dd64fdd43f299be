"""Shared fixtures. The Anny model is built once per test session (its first build on a fresh
machine takes about a minute; later loads take well under a second)."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body import standing_pose
from goalgrasp.body.smplx_file import SMPLX_PARENTS
from goalgrasp.motion import Motion
from goalgrasp.objects import ObjectSurface, builtin_object, place_object

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def anny_body():
    from goalgrasp.body.anny_body import AnnyBody

    return AnnyBody()


@pytest.fixture(scope="session")
def anny_body64():
    from goalgrasp.body.anny_body import AnnyBody

    return AnnyBody(dtype=torch.float64)


@pytest.fixture(scope="session")
def gso_dir() -> Path:
    path = SHARED_DATA / "objects" / "gso"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    path = SHARED_DATA / "mocap" / "cmu"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


def assert_close(actual, expected, atol: float, what: str = ""):
    """Assert closeness of two tensors or arrays of one shape (compared in float64), reporting
    the largest difference and where it is."""
    actual = torch.as_tensor(actual).detach().double()
    expected = torch.as_tensor(expected).detach().double()
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    diff = (actual - expected).abs()
    worst = float(diff.max()) if diff.numel() else 0.0
    if worst > atol:
        where = tuple(int(i) for i in torch.nonzero(diff == diff.max())[0])
        raise AssertionError(f"{what} differs by {worst:.3g} (> {atol:g}) at index {where}")


@pytest.fixture(scope="module")
def one_thread():
    """One torch thread for a module (``pytestmark = pytest.mark.usefixtures("one_thread")``):
    on a shared machine threads only contend."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def isolated_cache(tmp_path_factory):
    """A private region cache and one thread for a module (``pytestmark =
    pytest.mark.usefixtures("isolated_cache")``): its tensors are tiny, and with a busy CPU two
    spinning threads make gradcheck 20x slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GOALGRASP_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield
    torch.set_num_threads(threads)


def find_chromium() -> str | None:
    """The Chromium the browser tests drive: $GOALGRASP_CHROMIUM or one on the PATH."""
    for name in (os.environ.get("GOALGRASP_CHROMIUM"), "chromium", "chromium-browser",
                 "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


# --- shared test workloads ---------------------------------------------------------------------
def scripted_motion(body, frames: int = 60, object_name: str = "mug") -> Motion:
    """The standing body walking 0.3 m forward (+x) while raising the right arm forward and
    swinging the left leg, before a placed built-in object; grasp frame = the last frame."""
    torch.set_num_threads(1)
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape)
    rot, trans = rot.repeat(frames, 1, 1, 1), trans.repeat(frames, 1)
    s = torch.linspace(0.0, 1.0, frames, dtype=rot.dtype)
    ax = torch.zeros(frames, 3, dtype=rot.dtype)
    shoulder = body.roles.index("shoulder", "right")
    ax[:, 0] = -1.3 * s  # about +x: the hanging arm turns toward -y, the rest frame's forward
    rot[:, shoulder] = roma.rotvec_to_rotmat(ax) @ rot[:, shoulder]
    hip = body.roles.index("hip", "left")
    ax = torch.zeros(frames, 3, dtype=rot.dtype)
    ax[:, 0] = 0.4 * torch.sin(2 * math.pi * s)
    rot[:, hip] = roma.rotvec_to_rotmat(ax) @ rot[:, hip]
    trans[:, 0] += 0.3 * s
    placed = place_object(builtin_object(object_name), [0.75, -0.2, 0.8], 0.4)
    return Motion.from_parameters(body, rot, trans, shape[0], placed, grasp_frame=frames - 1,
                                  meta={"seed": 0, "test": True})


def standing_frames(body, frames: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The default body standing at the origin facing +x, held for ``frames`` frames:
    ``(shape (1, S), rotations (T, J, 3, 3), translation (T, 3))``, writable copies."""
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    return shape, rot.expand(frames, -1, -1, -1).clone(), trans.expand(frames, -1).clone()


def tiny_refine_scene(body) -> tuple[tuple, torch.Tensor]:
    """A GNet refinement input: the standing body with its right arm pushed away from a
    sphere beside its palm. Returns ``(args, hand)``: ``refine_grasps``' arguments before
    ``config`` (rotations, translation, shape, hand-to-object offsets, head direction,
    surface, object pose) and (K, 3) the hand-sample vertices of the unpushed arm."""
    r = body.regions
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape)
    hand = body(rot, trans, shape, r.right_hand_sample).vertices[0]
    obj = builtin_object("sphere")
    centre = hand.mean(0) + torch.tensor([0.0, -0.045, 0.0])  # beside the palm
    placed = place_object(obj, [float(centre[0]), float(centre[1]), float(centre[2]) - 0.035])
    surface = ObjectSurface.from_object(obj)
    pose = torch.as_tensor(placed.pose)[None]
    local = (hand[None] - pose[:, :3, 3]) @ pose[0, :3, :3]
    target = surface.nearest(local).points - local
    head = body(rot, trans, shape, r.head_pair).vertices[0]
    bad = rot.clone()
    for name, angle in (("upperarm01.R", 0.15), ("lowerarm01.R", -0.2)):
        bad[0, body.joint_index(name)] = roma.rotvec_to_rotmat(
            torch.tensor([angle, 0.0, angle])) @ bad[0, body.joint_index(name)]
    return (bad, trans + 0.01, shape, target, (head[1] - head[0])[None], surface, pose), hand


# --- SMPL-X written from the published formulas (plain numpy float64, independent of the backend)
def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3), R = I + sin(t) K + (1 - cos(t)) K^2."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = rotvec / np.maximum(angle, 1e-300)
    kx, ky, kz = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(kx)
    k = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], -1).reshape(*kx.shape, 3, 3)
    a = angle[..., None]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def fk_4x4(rotations: np.ndarray, joints: np.ndarray, root_position: np.ndarray) -> np.ndarray:
    """(T, J, 4, 4) world transforms G_j = G_parent [R_j | J_j - J_parent], root at
    ``root_position`` (T, 3)."""
    t, n = rotations.shape[:2]
    g = np.zeros((t, n, 4, 4))
    for j in range(n):
        local = np.zeros((t, 4, 4))
        local[:, :3, :3] = rotations[:, j]
        local[:, 3, 3] = 1.0
        p = SMPLX_PARENTS[j]
        if p < 0:
            local[:, :3, 3] = root_position
            g[:, j] = local
        else:
            local[:, :3, 3] = joints[..., j, :] - joints[..., p, :]
            g[:, j] = g[:, p] @ local
    return g


def dense_lbs(g: np.ndarray, rest_joints: np.ndarray, weights: np.ndarray,
              rest_vertices: np.ndarray) -> np.ndarray:
    """(T, V, 3) = sum_j w_vj (G_j [v - J_j; 1]), with dense (V, J) weights."""
    a = g.copy()
    rest_joints = np.broadcast_to(rest_joints, g.shape[:2] + (3,))
    a[..., :3, 3] -= np.einsum("tjab,tjb->tja", g[..., :3, :3], rest_joints)
    per_vertex = np.einsum("vj,tjab->tvab", weights, a)
    return (np.einsum("tvab,tvb->tva", per_vertex[..., :3, :3], rest_vertices)
            + per_vertex[..., :3, 3])


def smplx_reference(arrays, betas, full_pose, transl, v_template=None):
    """Standard SMPL-X forward in SMPL-X's frame: (T, 55, 3) axis-angle -> vertices, joints."""
    nb = betas.shape[-1]
    template = arrays["v_template"] if v_template is None else v_template
    v_shaped = template + arrays["shapedirs"][:, :, :nb] @ betas
    joints = arrays["J_regressor"] @ v_shaped
    rot = rodrigues(full_pose)
    feature = (rot[:, 1:] - np.eye(3)).reshape(len(rot), -1)
    v_posed = v_shaped + np.einsum("vck,tk->tvc", arrays["posedirs"], feature)
    g = fk_4x4(rot, joints, np.broadcast_to(joints[0], (len(rot), 3)))
    verts = dense_lbs(g, joints, arrays["weights"], v_posed) + transl[:, None]
    return verts, g[..., :3, 3] + transl[:, None]


def arm_lift_motion(body, frames: int = 30):
    """The default body standing and lifting its right arm over ``frames`` frames, the elbow
    bending and straightening again (a curved hand path), and a goal grasp with the arm
    turned 0.15 rad further: ``(shape (1, S), rotations (T, J, 3, 3), translation (T, 3),
    goal rotations (1, J, 3, 3), goal translation (1, 3))``, writable copies."""
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape)
    arm, elbow = body.joint_index("upperarm01.R"), body.joint_index("lowerarm01.R")
    u = torch.linspace(0, 1, frames)
    lift = roma.rotvec_to_rotmat(torch.tensor([-1.2, 0.0, 0.0]) * u[:, None])
    bend = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, 1.2]) * torch.sin(math.pi * u)[:, None])
    motion_r = rot.repeat(frames, 1, 1, 1)
    motion_r[:, arm] = lift @ motion_r[:, arm]
    motion_r[:, elbow] = bend @ motion_r[:, elbow]
    motion_t = trans.repeat(frames, 1)
    goal_r, goal_t = motion_r[-1:].clone(), motion_t[-1:].clone()
    goal_r[0, arm] = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.15, 0.0])) @ goal_r[0, arm]
    return shape, motion_r, motion_t, goal_r, goal_t

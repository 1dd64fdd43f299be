"""Exports of a Motion: GLB read back and evaluated, BVH parsed back, the AMASS-style npz of an
SMPL-X motion, the mp4 preview and the self-contained HTML viewer."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import struct
import subprocess
import zlib

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from goalgrasp.export.amass import write_amass_npz
from goalgrasp.export.bvh import bvh_text, write_bvh
from goalgrasp.export.gltf import write_glb
from goalgrasp.export.skeleton import Z_UP_TO_Y_UP
from goalgrasp.export.video import default_camera, find_ffmpeg, write_video
from goalgrasp.export.viewer import viewer_data, write_viewer
from tests.conftest import find_chromium, scripted_motion

C = Z_UP_TO_Y_UP  # y-up = C @ z-up


@pytest.fixture(scope="module")
def motion(anny_body):
    return scripted_motion(anny_body, frames=12)


# --- GLB -----------------------------------------------------------------------------------
_DTYPES = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_glb(data: bytes):
    """Our own small GLB reader: (gltf JSON, accessor(i) -> numpy array)."""
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, total) == (b"glTF", 2, len(data))
    json_len, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON" and json_len % 4 == 0
    gltf = json.loads(data[20:20 + json_len])
    bin_len, kind = struct.unpack_from("<I4s", data, 20 + json_len)
    assert kind == b"BIN\0" and bin_len % 4 == 0 and 28 + json_len + bin_len == len(data)
    binary = data[28 + json_len:]
    assert gltf["buffers"] == [{"byteLength": len(binary)}]

    def accessor(i):
        a = gltf["accessors"][i]
        view = gltf["bufferViews"][a["bufferView"]]
        assert view["byteOffset"] % 4 == 0
        width = _WIDTH[a["type"]]
        array = np.frombuffer(binary, _DTYPES[a["componentType"]], a["count"] * width,
                              view["byteOffset"] + a.get("byteOffset", 0))
        assert array.nbytes <= view["byteLength"]
        return array.reshape(a["count"], width) if width > 1 else array

    return gltf, accessor


def evaluate_glb(gltf, accessor):
    """Per-frame global node matrices (T, nodes, 4, 4) from the animation at its key times, and
    the skinned body vertices (T, V, 3), both y-up, by the glTF definitions."""
    nodes, anim = gltf["nodes"], gltf["animations"][0]
    frames = len(accessor(anim["samplers"][0]["input"]))
    trans = np.array([n.get("translation", [0, 0, 0]) for n in nodes], float)[None]
    quat = np.array([n.get("rotation", [0, 0, 0, 1]) for n in nodes], float)[None]
    trans, quat = trans.repeat(frames, 0), quat.repeat(frames, 0)
    for ch in anim["channels"]:
        values = accessor(anim["samplers"][ch["sampler"]]["output"]).astype(float)
        target = trans if ch["target"]["path"] == "translation" else quat
        target[:, ch["target"]["node"]] = values
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    glob = np.zeros((frames, len(nodes), 4, 4))
    for i in range(len(nodes)):  # parents come first in our files
        m = np.tile(np.eye(4), (frames, 1, 1))
        m[:, :3, :3] = Rotation.from_quat(quat[:, i]).as_matrix()
        m[:, :3, 3] = trans[:, i]
        glob[:, i] = glob[:, parent[i]] @ m if i in parent else m
    skin = gltf["skins"][0]
    ibm = accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    joint_m = glob[:, skin["joints"]] @ ibm
    prim = gltf["meshes"][0]["primitives"][0]["attributes"]
    rest = accessor(prim["POSITION"]).astype(float)
    verts = np.zeros((frames, len(rest), 3))
    k = 0
    while f"JOINTS_{k}" in prim:
        joints = accessor(prim[f"JOINTS_{k}"]).astype(int)
        weights = accessor(prim[f"WEIGHTS_{k}"]).astype(float)
        for c in range(4):
            m = joint_m[:, joints[:, c]]
            verts += weights[None, :, c, None] * (
                np.einsum("tvab,vb->tva", m[..., :3, :3], rest) + m[..., :3, 3])
        k += 1
    return glob, verts


@pytest.mark.parametrize("influences, vertex_tol", [(8, 1e-3), (4, 3e-2)])
def test_glb_animation_reproduces_the_motion(tmp_path, anny_body, motion, influences,
                                             vertex_tol):
    path = write_glb(tmp_path / "m.glb", motion, anny_body, max_influences=influences)
    gltf, accessor = read_glb(path.read_bytes())
    assert gltf["asset"]["version"] == "2.0"
    assert [n["name"] for n in gltf["nodes"][:motion.num_joints]] == motion.joint_names
    times = accessor(gltf["animations"][0]["samplers"][0]["input"])
    assert np.allclose(np.diff(times), 1 / 30, atol=1e-6) and len(times) == motion.num_frames
    glob, verts = evaluate_glb(gltf, accessor)
    joints = glob[:, :motion.num_joints, :3, 3] @ C  # back to z-up
    assert np.abs(joints - motion.joints).max() < 1e-4
    error = np.linalg.norm(verts @ C - motion.vertices, axis=-1).max()
    assert error < vertex_tol, f"{influences} influences: skinned vertices off by {error} m"
    sets = [k for k in gltf["meshes"][0]["primitives"][0]["attributes"] if "JOINTS" in k]
    assert len(sets) == influences // 4
    weights = accessor(gltf["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"])
    if influences == 4:
        assert np.allclose(weights.sum(1), 1.0, atol=1e-6)
    # The default (bind) pose is the rest mesh: node translations chain to the rest joints.
    pos = accessor(gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    acc = gltf["accessors"][gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert np.allclose(acc["min"], pos.min(0)) and np.allclose(acc["max"], pos.max(0))
    obj = accessor(gltf["meshes"][1]["primitives"][0]["attributes"]["POSITION"])
    assert np.allclose(obj @ C, motion.object_vertices, atol=1e-6)


def test_glb_reads_in_other_libraries(tmp_path, anny_body, motion):
    path = write_glb(tmp_path / "m.glb", motion, anny_body)
    import trimesh

    scene = trimesh.load(path, force="scene")
    counts = sorted(len(g.vertices) for g in scene.geometry.values())
    assert counts == sorted([motion.num_vertices, len(motion.object_vertices)])
    pygltflib = pytest.importorskip("pygltflib")
    g = pygltflib.GLTF2().load(str(path))
    assert len(g.skins[0].joints) == motion.num_joints and len(g.animations[0].channels) == 77


def _node_validator() -> str | None:
    node = shutil.which("node")
    if node is None:
        return None
    probe = subprocess.run([node, "-e", "require.resolve('gltf-validator')"], capture_output=True)
    return node if probe.returncode == 0 else None


def test_glb_passes_the_khronos_validator(tmp_path, anny_body, motion):
    """Runs where the npm package gltf-validator is resolvable (e.g. NODE_PATH); skips else."""
    node = _node_validator()
    if node is None:
        pytest.skip("gltf-validator (npm) not found; npm install gltf-validator, set NODE_PATH")
    path = write_glb(tmp_path / "m.glb", motion, anny_body)
    script = ("const v=require('gltf-validator');const fs=require('fs');"
              "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1])))"
              ".then(r=>console.log(JSON.stringify(r.issues)));")
    out = subprocess.run([node, "-e", script, str(path)], capture_output=True, text=True,
                         timeout=60)
    issues = json.loads(out.stdout)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


def test_exports_refuse_a_mismatched_body(tmp_path, anny_body, motion):
    import dataclasses

    with pytest.raises(ValueError, match="max_influences must be 4 or 8"):
        write_glb(tmp_path / "m.glb", motion, anny_body, max_influences=6)
    other = dataclasses.replace(motion, body_model="smplx")
    with pytest.raises(ValueError, match="made with body model 'smplx'"):
        write_glb(tmp_path / "m.glb", other, anny_body)
    taller = dataclasses.replace(motion, shape=np.clip(motion.shape + 0.3, 0, 1))
    with pytest.raises(ValueError, match="misses the motion's joints by"):
        write_bvh(tmp_path / "m.bvh", taller, anny_body)
    with pytest.raises(ValueError, match="folder .* does not exist"):
        write_glb(tmp_path / "none" / "m.glb", motion, anny_body)
    assert not list(tmp_path.iterdir())


# --- BVH -----------------------------------------------------------------------------------
def parse_bvh(text: str):
    """Our own small BVH reader -> names, parents, offsets, channels, frame time, values."""
    tokens = text.split()
    assert tokens[0] == "HIERARCHY"
    names, parents, offsets, channels, ends, stack = [], [], [], [], [], []
    i = 1
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            i += 2
        elif t == "{":
            stack.append(len(names) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            offsets.append([float(x) for x in tokens[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            channels.append(tokens[i + 2:i + 2 + n])
            i += 2 + n
        elif t == "End":
            assert tokens[i + 1:i + 4] == ["Site", "{", "OFFSET"] and tokens[i + 7] == "}"
            ends.append(len(names) - 1)
            i += 8
        else:
            raise AssertionError(f"unexpected BVH token {t!r}")
    assert tokens[i + 1] == "Frames:" and tokens[i + 3:i + 5] == ["Frame", "Time:"]
    frames, frame_time = int(tokens[i + 2]), float(tokens[i + 5])
    values = np.array(tokens[i + 6:], float).reshape(frames, -1)
    return names, np.array(parents), np.array(offsets), channels, ends, frame_time, values


def bvh_joint_positions(text: str):
    names, parents, offsets, channels, ends, frame_time, values = parse_bvh(text)
    frames, col = len(values), 0
    rot = np.zeros((frames, len(names), 3, 3))
    root_pos = np.zeros((frames, 3))
    for j, ch in enumerate(channels):
        block = values[:, col:col + len(ch)]
        col += len(ch)
        order = "".join(c[0] for c in ch if c.endswith("rotation"))
        angles = np.stack([block[:, k] for k, c in enumerate(ch) if c.endswith("rotation")], -1)
        rot[:, j] = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        for k, c in enumerate(ch):
            if c.endswith("position"):
                root_pos[:, "XYZ".index(c[0])] = block[:, k]
    assert col == values.shape[1]
    glob, pos = np.zeros_like(rot), np.zeros((frames, len(names), 3))
    for j, p in enumerate(parents):
        if p < 0:
            glob[:, j], pos[:, j] = rot[:, j], offsets[j] + root_pos
        else:
            glob[:, j] = glob[:, p] @ rot[:, j]
            pos[:, j] = pos[:, p] + glob[:, p] @ offsets[j]
    return names, pos, frame_time, ends, parents


@pytest.mark.parametrize("up, units, euler", [("y", "m", None), ("z", "cm", "XYZ"),
                                               ("y", "cm", "ZXY")])
def test_bvh_reproduces_the_joint_positions(tmp_path, anny_body, motion, up, units, euler):
    path = write_bvh(tmp_path / "m.bvh", motion, anny_body, up=up, units=units, euler=euler)
    names, pos, frame_time, ends, parents = bvh_joint_positions(path.read_text())
    assert names == motion.joint_names and frame_time == pytest.approx(1 / 30)
    assert sorted(ends) == [j for j in range(len(parents)) if j not in parents]
    pos = pos / (100.0 if units == "cm" else 1.0)
    if up == "y":
        pos = pos @ C
    assert np.abs(pos - motion.joints).max() < 2e-5


def test_bvh_rest_offsets_and_continuous_angles(anny_body, motion):
    text = bvh_text(motion, anny_body, up="z")
    names, parents, offsets, channels, *_ , values = parse_bvh(text)
    rest = anny_body.rest(torch.as_tensor(motion.shape[None])).joints[0].numpy()
    assert np.allclose(offsets[1:], (rest - rest[np.maximum(parents, 0)])[1:], atol=2e-6)
    assert channels[0][:3] == ["Xposition", "Yposition", "Zposition"]
    assert np.abs(np.diff(values[:, 3:], axis=0)).max() < 90.0  # unwrapped: no 360 jumps
    with pytest.raises(ValueError, match="euler must be one of"):
        bvh_text(motion, anny_body, euler="ZZY")


# --- AMASS-style npz (SMPL-X) --------------------------------------------------------------
@pytest.fixture(scope="module")
def smplx_body(tmp_path_factory):
    from goalgrasp.body.smplx import SMPLXBody
    from goalgrasp.body.smplx_synthetic import write_synthetic_smplx

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GOALGRASP_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        path = write_synthetic_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_FEMALE.npz",
                                     seed=1)
        body = SMPLXBody(path, num_betas=10)
        body.regions  # noqa: B018  (computed while the cache folder is the temporary one)
    return body


def test_amass_npz_round_trips_through_smplx_params(tmp_path, smplx_body):
    from goalgrasp.body.smplx import smplx_params_to_pose

    m = scripted_motion(smplx_body, frames=6)
    path = write_amass_npz(tmp_path / "m.npz", m, smplx_body)
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    assert data["poses"].shape == (6, 165) and data["trans"].shape == (6, 3)
    assert data["betas"].shape == (10,) and str(data["gender"]) == "female"
    assert float(data["mocap_framerate"]) == 30.0 and str(data["surface_model_type"]) == "smplx"
    assert np.array_equal(np.concatenate([data["root_orient"], data["pose_body"],
                                          data["pose_jaw"], data["pose_eye"],
                                          data["pose_hand"]], 1), data["poses"])
    p = data["poses"]
    rot, trans = smplx_params_to_pose(smplx_body, p[:, :3], p[:, 3:66], data["trans"],
                                      data["betas"], p[:, 66:69], p[:, 69:72], p[:, 72:75],
                                      p[:, 75:120], p[:, 120:])
    with torch.no_grad():
        out = smplx_body(rot, trans, torch.as_tensor(m.shape[None]))
    assert np.abs(out.vertices.numpy() - m.vertices).max() < 1e-4
    assert np.abs(trans.numpy() - m.translation).max() < 1e-5


def test_glb_and_bvh_of_an_smplx_motion(tmp_path, smplx_body):
    m = scripted_motion(smplx_body, frames=3)
    gltf, accessor = read_glb(write_glb(tmp_path / "m.glb", m, smplx_body).read_bytes())
    glob, _ = evaluate_glb(gltf, accessor)
    assert np.abs(glob[:, :55, :3, 3] @ C - m.joints).max() < 1e-4
    names, pos, *_ = bvh_joint_positions(bvh_text(m, smplx_body))
    order = [names.index(n) for n in m.joint_names]  # BVH lists joints depth-first
    assert order != list(range(55)) and np.abs(pos[:, order] @ C - m.joints).max() < 2e-5


def test_amass_refuses_other_body_models(tmp_path, anny_body, motion):
    with pytest.raises(ValueError, match="holds SMPL-X parameters but this motion's body model "
                                         "is 'anny'"):
        write_amass_npz(tmp_path / "m.npz", motion, anny_body)


# --- video ---------------------------------------------------------------------------------
def test_video_is_an_mp4_of_every_frame(tmp_path, motion):
    if find_ffmpeg() is None:
        pytest.skip("no ffmpeg: pip install imageio-ffmpeg")
    short = _frames(motion, 4)
    path = write_video(tmp_path / "m.mp4", short, size=(96, 72), progress=False)
    data = path.read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8) for f in reader]
    assert meta["size"] == (96, 72) and len(frames) == 4
    assert frames[0].std() > 10  # not a blank picture
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]
    camera = default_camera(motion)  # front-right of a body facing +x: +x and -y of it
    offset = np.subtract(camera.position, camera.target)
    assert offset[0] > 0 and offset[1] < 0 and offset[2] > 0


def test_gif_preview_holds_every_frame(tmp_path, motion):
    if find_ffmpeg() is None:
        pytest.skip("no ffmpeg: pip install imageio-ffmpeg")
    path = write_video(tmp_path / "m.gif", _frames(motion, 3), size=(64, 48), progress=False)
    data = path.read_bytes()
    assert data[:6] == b"GIF89a" and data.count(b"\x21\xf9\x04") == 3   # 3 frame headers
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]


def test_video_falls_back_to_png_frames(tmp_path, motion, monkeypatch):
    import goalgrasp.export.video as video

    monkeypatch.setattr(video, "find_ffmpeg", lambda: None)
    with pytest.warns(UserWarning, match="no ffmpeg found"):
        out = write_video(tmp_path / "m.mp4", _frames(motion, 2), size=(32, 24), progress=False)
    assert out == tmp_path / "m_frames"
    files = sorted(p.name for p in out.iterdir())
    assert files == ["frame_00000.png", "frame_00001.png"]
    assert (out / files[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="fps must be a positive number"):
        write_video(tmp_path / "m.mp4", motion, fps=0)


def test_hand_view_insets_a_close_up_and_keeps_the_size(motion):
    from goalgrasp.export.video import hand_camera, inset_size, render_frames

    short = _frames(motion, 2)  # grasp at frame 1: the right arm raised forward
    size = (160, 120)
    camera = default_camera(short, size)
    w, h = inset_size(size)
    hand = hand_camera(short, (w, h))
    plain = list(render_frames(short, camera))
    both = list(render_frames(short, camera, hand=hand))
    chosen = list(render_frames(short, camera, frames=[1, 0]))  # only these, in this order
    assert len(chosen) == 2
    assert np.array_equal(chosen[0], plain[1]) and np.array_equal(chosen[1], plain[0])
    for a, b in zip(plain, both, strict=True):
        assert a.shape == b.shape == (120, 160, 3)
        rows, cols = np.nonzero(np.abs(a.astype(int) - b).max(-1))
        assert len(rows) > w * h / 2  # the inset replaced a corner...
        assert cols.min() >= 160 - 2 - w - 2 and rows.max() < 2 + h + 2  # ...and nothing else
    # The close-up shows the hand at the grasp much larger, relative to the picture, than the
    # whole view does, and it is drawn (skin pixels in the inset).
    inset = both[1][2:2 + h, 160 - 2 - w:160 - 2]
    hand_ids = short.right_hand_vertex_ids
    extent = np.ptp(camera.project(short.vertices[1, hand_ids])[0], axis=0) / size
    close = np.ptp(hand.project(short.vertices[1, hand_ids])[0], axis=0) / (w, h)
    assert close.max() > 3 * extent.max() and _skin(inset).mean() > 0.05
    with pytest.raises(ValueError, match="build it with size=inset_size"):
        next(render_frames(short, camera, hand=hand_camera(short, size)))


def test_video_with_hand_view_keeps_its_size(tmp_path, motion):
    if find_ffmpeg() is None:
        pytest.skip("no ffmpeg: pip install imageio-ffmpeg")
    import imageio_ffmpeg

    short = _frames(motion, 2)
    videos = {}
    for hand_view in (False, True):
        path = write_video(tmp_path / f"m{int(hand_view)}.mp4", short, size=(96, 72),
                           hand_view=hand_view, progress=False)
        reader = imageio_ffmpeg.read_frames(str(path))
        assert next(reader)["size"] == (96, 72)
        videos[hand_view] = np.stack([np.frombuffer(f, np.uint8) for f in reader])
    assert videos[True].shape == videos[False].shape == (2, 72 * 96 * 3)
    diff = np.abs(videos[True].astype(int) - videos[False]).reshape(2, 72, 96, 3).max(-1)
    assert diff[:, :30, 55:].mean() > 10 * max(diff[:, 40:, :40].mean(), 0.1)  # the corner


def _frames(motion, count):
    import dataclasses

    keep = slice(0, count)
    return dataclasses.replace(motion, vertices=motion.vertices[keep],
                               joints=motion.joints[keep], rotations=motion.rotations[keep],
                               translation=motion.translation[keep], grasp_frame=count - 1)


# --- HTML viewer ---------------------------------------------------------------------------
def _embedded(html: str) -> dict:
    found = re.search(r'<script type="application/json" id="goalgrasp-motion">(.*?)</script>',
                      html, re.S)
    assert found
    return json.loads(found.group(1))


def decode_positions(data: dict) -> np.ndarray:
    """The viewer's decoding, in numpy: (T, V, 3) vertices."""
    raw = base64.b64decode(data["body"]["positions"])
    raw = zlib.decompress(raw) if data["encoding"] == "deflate" else raw
    t, v = data["frames"], data["body"]["vertices"]
    planes = np.frombuffer(raw, np.uint8).reshape(2, -1).astype(np.uint16)
    delta = (planes[0] | (planes[1] << 8)).reshape(t, 3, v)
    q = np.cumsum(delta, axis=0, dtype=np.uint16)  # modulo 2^16
    return (np.asarray(data["body"]["origin"]) + np.asarray(data["body"]["step"])
            * q.transpose(0, 2, 1))


_THREE_SCRIPT = re.compile(r'<script id="three-bundle">\n(.*?)\n</script>', re.S)


@pytest.mark.parametrize("compress", [True, False])
def test_viewer_is_self_contained_and_holds_the_motion(tmp_path, motion, compress):
    from importlib import resources

    path = write_viewer(tmp_path / "m.html", motion, compress=compress)
    html = path.read_text()
    # three.js is inlined as built; its one URL is the XHTML namespace name, never fetched.
    found = _THREE_SCRIPT.search(html)
    assets = resources.files("goalgrasp.export") / "assets"
    assert found and found.group(1) == (assets / "vendor" / "three.bundle.min.js").read_text()
    assert set(re.findall(r"https?://[^\s\"'`)]+", found.group(1))) <= {
        "http://www.w3.org/1999/xhtml"}
    assert "Three.js Authors" in found.group(1) and (assets / "vendor" / "THREE_LICENSE").is_file()
    page = html[:found.start(1)] + html[found.end(1):]
    assert not re.search(r"https?://|<link|\bsrc\s*=|@import|\bimport\s*\(", page)
    data = _embedded(html)
    assert (data["frames"], data["grasp_frame"], data["fps"]) == (12, 11, 30.0)
    step = np.asarray(data["body"]["step"])
    assert step.max() < 1e-4  # quantisation under 0.1 mm
    error = np.abs(decode_positions(data) - motion.vertices).max(axis=(0, 1))
    assert (error <= step / 2 + 1e-6).all()

    def blob(key, dtype):
        raw = base64.b64decode(key)
        return np.frombuffer(zlib.decompress(raw) if compress else raw, dtype)

    assert np.array_equal(blob(data["body"]["faces"], "<u4").reshape(-1, 3), motion.faces)
    assert np.array_equal(blob(data["object"]["vertices"], "<f4").reshape(-1, 3),
                          motion.object_vertices)
    assert np.array_equal(blob(data["object"]["faces"], "<u4").reshape(-1, 3),
                          motion.object_faces)


def test_viewer_data_escapes_the_title(motion):
    from goalgrasp.export.viewer import viewer_html

    html = viewer_html(motion, title="</script><b>mug</b>")
    assert "</script><b>" not in html and _embedded(html)["title"] == "</script><b>mug</b>"
    assert viewer_data(motion)["title"] == "mug"
    # A title that looks like a placeholder is not expanded (the page is filled in one pass).
    html = viewer_html(motion, title="@THREE@ @SCRIPT@")
    assert html.count("window.OrbitControls=") == 1 and _embedded(html)["title"] == (
        "@THREE@ @SCRIPT@")




_DECODE_PNG = """async (b64) => {
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const bitmap = await createImageBitmap(new Blob([bytes], { type: "image/png" }),
    { colorSpaceConversion: "none", premultiplyAlpha: "none" });
  const ctx = new OffscreenCanvas(bitmap.width, bitmap.height).getContext("2d");
  ctx.drawImage(bitmap, 0, 0);
  const px = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
  let text = "";
  for (let i = 0; i < px.length; i += 8192) {
    text += String.fromCharCode.apply(null, px.subarray(i, i + 8192));
  }
  return [bitmap.width, bitmap.height, btoa(text)];
}"""


def _pixels(decoder, png: bytes) -> np.ndarray:
    """(H, W, 3) uint8 of a PNG screenshot, decoded by the browser (no imaging package)."""
    w, h, raw = decoder.evaluate(_DECODE_PNG, base64.b64encode(png).decode("ascii"))
    return np.frombuffer(base64.b64decode(raw), np.uint8).reshape(h, w, 4)[..., :3]


def _skin(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of the body's skin colour (red well above blue; the background,
    grid and shadow are grey, the object blue)."""
    rgb = image.astype(np.int32)
    return (rgb[..., 0] - rgb[..., 2] > 35) & (rgb[..., 0] > 60)


def test_viewer_renders_in_headless_chromium(tmp_path, motion):
    """Runs where playwright (PyPI) and a Chromium are installed; skips otherwise."""
    from goalgrasp.export.camera import look_at_camera

    try:
        from playwright import sync_api
    except ImportError:
        pytest.skip("no playwright: pip install playwright (it uses the system Chromium)")
    browser_path = find_chromium()
    if browser_path is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set GOALGRASP_CHROMIUM)")
    path = write_viewer(tmp_path / "m.html", motion)
    width, height = 480, 360
    args = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run"]
    viewer = "window.goalgraspViewer"
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_path, args=args)
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            errors, requests = [], []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("request", lambda r: requests.append(r.url))
            page.goto(path.as_uri())
            page.wait_for_function(f"{viewer}.ready || {viewer}.error", timeout=60000)
            assert page.evaluate(f"{viewer}.error") is None
            revision = page.evaluate("[window.THREE.REVISION, typeof window.OrbitControls]")
            page.evaluate(f"{viewer}.setFrame(7)")
            shown = np.array([page.evaluate(f"{viewer}.vertex({i})") for i in (0, 5000, 13000)])
            page.wait_for_timeout(100)  # a redraw after setFrame (next animation frame)
            frame7 = page.screenshot()
            page.evaluate(f"{viewer}.setFrame(0)")
            page.wait_for_timeout(100)
            frame0 = page.screenshot()
            # Orbit with a drag (OrbitControls), then R resets the view.
            page.mouse.move(240, 150)
            page.mouse.down()
            page.mouse.move(330, 170, steps=5)
            page.mouse.up()
            page.wait_for_timeout(100)
            orbited = page.screenshot()
            page.keyboard.press("r")
            page.wait_for_timeout(100)
            reset = page.screenshot()
            decoder = browser.new_page()
            images = {k: _pixels(decoder, v) for k, v in (("frame7", frame7), ("frame0", frame0),
                                                          ("orbited", orbited), ("reset", reset))}
        finally:
            browser.close()
    assert errors == [] and requests == [path.as_uri()]
    assert revision[0].isdigit() and revision[1] == "function"  # three.js draws the page
    assert np.abs(shown - motion.vertices[7, [0, 5000, 13000]]).max() < 1e-4

    # Body vertices projected with the project's camera from the embedded view land on skin
    # pixels (3x3 neighbourhood: silhouette vertices are anti-aliased), and skin lies only
    # near the body's projected extent.
    view = viewer_data(motion)["view"]
    camera = look_at_camera(view["target"], view["distance"], view["azimuth_deg"],
                            view["elevation_deg"], fov_deg=view["fov_deg"], width=width,
                            height=height)
    for t, name in ((7, "frame7"), (0, "frame0")):
        image = images[name]
        assert image.shape == (height, width, 3)
        skin = _skin(image)
        xy, depth = camera.project(motion.vertices[t][::97])
        keep = (depth > 0) & (xy[:, 0] > 2) & (xy[:, 0] < width - 3) & (xy[:, 1] > 45) & (
            xy[:, 1] < height - 60)  # clear of the help text and the control bar
        assert keep.sum() > 50
        j, i = np.floor(xy[keep]).astype(int).T
        near = np.zeros(len(i), bool)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                near |= skin[i + di, j + dj]
        assert near.mean() > 0.95, f"{name}: {near.mean():.0%} of body vertices on skin pixels"
        xy_all, _ = camera.project(motion.vertices[t])
        lo, hi = np.floor(xy_all.min(0)).astype(int) - 3, np.ceil(xy_all.max(0)).astype(int) + 3
        outside = skin.copy()
        outside[max(lo[1], 0):hi[1], max(lo[0], 0):hi[0]] = False
        assert outside.sum() < 20, f"{name}: {outside.sum()} skin pixels away from the body"

    # Scrubbing changes the picture; orbiting changes it; R brings the first view back.
    def changed(a, b):
        return (np.abs(a.astype(int) - b.astype(int)).max(-1) > 24).mean()

    assert changed(images["frame7"], images["frame0"]) > 0.01
    assert changed(images["orbited"], images["frame0"]) > 0.02
    assert changed(images["reset"], images["frame0"]) < 0.001

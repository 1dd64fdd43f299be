"""GRAB reader on files written in GRAB's exact layout (synthetic: no licensed data).

The scripted sequence (120 frames at 120 fps): both elbows still until frame 30, then the right
one turns at 1 rad/s; the object rests at 0.8 m until frame 60, then rises 1.5 mm and drifts
2.1 mm in x per frame (more than 4 mm up first at frame 63, more than 5 mm from frame 64, 10 cm
away in x from frame 108); right index / ring fingers touch it over frames 50..99, the thumb
alone over 100..119, a left finger over 80..84.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.data import load_sequence, resolve_object
from goalgrasp.data.grab import (
    GRAB_FPS,
    convert_grab,
    grab_split,
    grab_to_sequences,
    list_grab_sequences,
    motion_segment,
    read_grab_sequence,
    static_grasp_frames,
)
from tests.conftest import assert_close, rodrigues, smplx_reference

T = 120
GNET_FRAMES = [*range(64, 80), *range(85, 100)]
MNET_FRAMES = list(range(31, 64, 4))  # onset 30 .. grasp frame 63, every 4th counted back
TABLE_T = np.array([0.5, 0.1, 0.375])


pytestmark = pytest.mark.usefixtures("isolated_cache")


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("smplx")
    write_synthetic_smplx(folder / "SMPLX_MALE.npz", seed=1)
    return folder


@pytest.fixture(scope="module")
def arrays(model_dir):
    with np.load(model_dir / "SMPLX_MALE.npz") as data:
        return {k: data[k] for k in data.files}


def _export(path, vertices, faces) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(vertices, faces, process=False).export(path)


def _template(arrays, subject: str) -> np.ndarray:
    scale = {"s1": 1.03, "s2": 0.97}[subject]
    v = arrays["v_template"]
    return v * scale + 0.004 * np.sin(7.0 * v[:, [1, 2, 0]])


def _object_mesh(name: str) -> trimesh.Trimesh:
    """A mesh around (not on) its own origin, like GRAB's."""
    mesh = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=12)
    mesh.apply_translation([0.01, -0.02, 0.005])
    return mesh


def _params(rng) -> dict[str, np.ndarray]:
    t = np.arange(T)
    body_pose = np.tile(rng.normal(scale=0.15, size=63), (T, 1))
    elbow = 0.3 + np.clip(t - 30, 0, None) / GRAB_FPS  # right elbow: 1 rad/s from frame 30
    body_pose[:, 54] = elbow  # joint 19 (right_elbow) is body_pose[18]
    go = np.stack([np.full(T, np.pi / 2), 0.002 * t, 0.1 + 0.001 * t], axis=1)
    return {
        "transl": np.stack([0.1 + 0.001 * t, np.full(T, -0.6), np.full(T, 0.05)], axis=1),
        "global_orient": go, "body_pose": body_pose,
        "jaw_pose": np.tile(rng.normal(scale=0.05, size=3), (T, 1)),
        "leye_pose": np.zeros((T, 3)), "reye_pose": np.zeros((T, 3)),
        "left_hand_pose": np.tile(rng.normal(scale=0.5, size=24), (T, 1)),
        "right_hand_pose": rng.normal(scale=0.5, size=(T, 24)),
        "fullpose": np.zeros((T, 165)), "expression": np.zeros((T, 10)),
    }


def _write_sequence(root, subject, name, num_object_vertices, num_body_vertices, seed,
                    lift=True, gender="male", drop=()):
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    after = np.clip(t - 60, 0, None) if lift else np.zeros(T)
    obj_t = np.stack([0.6 + 0.0021 * after, np.full(T, 0.05), 0.8 + 0.0015 * after], axis=1)
    obj_go = np.stack([np.full(T, 0.1), np.full(T, -0.2), 0.3 + 0.01 * t], axis=1)
    labels = np.zeros((T, num_object_vertices), np.int8)
    labels[50:100, 3], labels[50:100, 7] = 41, 50  # right index1, right ring2
    labels[100:, 5] = 53  # right thumb1
    labels[80:85, 9] = 30  # a left finger
    contact_body = np.where(rng.random((T, num_body_vertices)) < 0.2, 42, 0).astype(np.int8)
    obj_name = name.split("_")[0]
    entries = {
        "gender": np.array(gender), "sbj_id": np.array(subject), "obj_name": np.array(obj_name),
        "motion_intent": np.array(name.split("_")[1]), "framerate": np.array(GRAB_FPS),
        "n_frames": np.array(T), "n_comps": np.array(24),
        "body": {"params": _params(rng), "vtemp": f"tools/subject_meshes/{gender}/{subject}.ply"},
        "lhand": {"params": {}, "vtemp": ""}, "rhand": {"params": {}, "vtemp": ""},
        "object": {"params": {"transl": obj_t, "global_orient": obj_go},
                   "object_mesh": f"tools/object_meshes/contact_meshes/{obj_name}.ply"},
        "table": {"params": {"transl": np.tile(TABLE_T, (T, 1)),
                             "global_orient": np.tile([0.0, 0.0, np.pi / 2], (T, 1))},
                  "table_mesh": "tools/object_meshes/contact_meshes/table.ply"},
        "contact": {"body": contact_body, "object": labels},
    }
    for key in drop:
        head, _, tail = key.partition(".")
        if tail:
            del entries["body"]["params"][tail.split(".")[-1]]
        else:
            del entries[head]
    path = root / "grab" / subject / f"{name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: np.array(v, dtype=object) if isinstance(v, dict) else v
                      for k, v in entries.items()})
    return path


def _make_grab(root, arrays, sequences=(("s1", "mug_drink_1", True),)):
    faces = arrays["f"].astype(np.int64)
    for subject in {s for s, _, _ in sequences}:
        _export(root / "tools/subject_meshes/male" / f"{subject}.ply",
                _template(arrays, subject), faces)
    meshes = root / "tools/object_meshes/contact_meshes"
    for _, name, _ in sequences:
        mesh = _object_mesh(name)
        _export(meshes / f"{name.split('_')[0]}.ply", mesh.vertices, mesh.faces)
    table = trimesh.creation.box(extents=(1.0, 0.6, 0.75))
    _export(meshes / "table.ply", table.vertices, table.faces)
    count = len(_object_mesh("").vertices)
    for i, (subject, name, lift) in enumerate(sequences):
        _write_sequence(root, subject, name, count, len(arrays["v_template"]), seed=i, lift=lift)
    return root


@pytest.fixture(scope="module")
def grab_root(tmp_path_factory, arrays):
    return _make_grab(tmp_path_factory.mktemp("data") / "GRAB", arrays, (
        ("s1", "mug_drink_1", True), ("s1", "toothbrush_brush_1", True),
        ("s2", "cubesmall_lift", False)))


@pytest.fixture(scope="module")
def seq(grab_root, model_dir):
    return read_grab_sequence(grab_root / "grab/s1/mug_drink_1.npz", grab_root, model_dir,
                              dtype=torch.float64)


def test_body_matches_an_independent_smplx_forward(seq, grab_root, arrays):
    """Vertices of the converted pose equal a plain SMPL-X forward of the raw parameters
    (personal template, PCA hands plus mean), and translation is the pelvis, not transl."""
    raw = np.load(grab_root / "grab/s1/mug_drink_1.npz", allow_pickle=True)["body"].item()
    p = raw["params"]
    template = np.asarray(trimesh.load(seq.subject_mesh, process=False).vertices)  # as stored
    assert_close(template, _template(arrays, "s1"), 1e-6, "template")
    frames = [0, 45, 119]

    def hand(side, key):
        return p[key][frames] @ arrays[f"hands_components{side}"][:24] + arrays[f"hands_mean{side}"]

    full = np.concatenate([p["global_orient"][frames], p["body_pose"][frames],
                           p["jaw_pose"][frames], p["leye_pose"][frames], p["reye_pose"][frames],
                           hand("l", "left_hand_pose"), hand("r", "right_hand_pose")], axis=1)
    expected, _ = smplx_reference(arrays, np.zeros(10), full.reshape(-1, 55, 3),
                                  p["transl"][frames], v_template=template)
    out = seq.body(torch.as_tensor(seq.rotations[frames]), torch.as_tensor(seq.translation[frames]),
                   torch.zeros(len(frames), 10, dtype=torch.float64))
    assert_close(out.vertices, expected, 1e-9, "vertices")
    pelvis = arrays["J_regressor"][0] @ template
    assert_close(seq.translation - p["transl"], np.tile(pelvis, (T, 1)), 1e-12, "root joint")
    assert seq.shape.shape == (10,) and not seq.shape.any()
    assert seq.num_frames == T and seq.fps == GRAB_FPS
    assert (seq.subject, seq.gender, seq.object_name, seq.intent) == ("s1", "male", "mug",
                                                                      "drink")


def test_object_pose_places_the_canonical_mesh_as_grab_does(seq, grab_root):
    """resolve_object + object_pose give GRAB's own placement (v @ R(global_orient) + t)."""
    raw_mesh = trimesh.load(grab_root / "tools/object_meshes/contact_meshes/mug.ply",
                            process=False)
    raw = np.load(grab_root / "grab/s1/mug_drink_1.npz", allow_pickle=True)["object"].item()
    gnet = grab_to_sequences(seq, "gnet")[0]
    canon = resolve_object(gnet).vertices.astype(np.float64)
    for t in (0, 70, 119):
        rot = rodrigues(raw["params"]["global_orient"][t])
        grab_world = np.asarray(raw_mesh.vertices) @ rot + raw["params"]["transl"][t]
        pose = seq.object_pose[t]
        ours = canon @ pose[:3, :3].T + pose[:3, 3]
        dist = np.linalg.norm(ours[:, None] - grab_world[None], axis=-1)
        assert dist.min(axis=1).max() < 1e-6 and dist.min(axis=0).max() < 1e-6, t
    assert_close(seq.object_pose[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)), 0, "last row")


def test_static_grasp_frames_follow_the_paper_rules(seq):
    assert static_grasp_frames(seq).tolist() == GNET_FRAMES


def test_motion_segment_and_downsampling_to_30_fps(seq):
    assert motion_segment(seq) == (30, 63)
    (mnet,) = grab_to_sequences(seq, "mnet")
    assert mnet.fps == 30.0 and mnet.num_frames == len(MNET_FRAMES) == 9
    assert mnet.grasp_frame == 8 and mnet.meta["source_frames"] == MNET_FRAMES
    assert np.array_equal(mnet.rotations, seq.rotations[MNET_FRAMES].astype(np.float32))
    assert np.array_equal(mnet.translation, seq.translation[MNET_FRAMES].astype(np.float32))
    assert np.array_equal(mnet.object_pose, seq.object_pose[MNET_FRAMES].astype(np.float32))
    # 4 mm first exceeded at the last frame; the frame before is still under it
    rise = seq.object_transl[:, 2] - seq.object_transl[0, 2]
    assert rise[63] > 0.004 >= rise[62]


def test_gnet_sequences_split_contact_and_support(seq):
    gnet = grab_to_sequences(seq, "gnet", stride=5)
    assert [s.meta["source_frames"] for s in gnet] == [[t] for t in GNET_FRAMES[::5]]
    right_hand = seq.body.regions.right_hand.numpy()
    first = gnet[0]
    first.validate()
    assert first.num_frames == 1 and first.grasp_frame == 0 and first.split == "test"
    assert first.body_model == "smplx" and first.shape.shape == (10,)
    expected = seq.contact_body[GNET_FRAMES[0]][right_hand] > 0
    assert first.contact.shape == (1, len(right_hand)) and expected.any()
    assert np.array_equal(first.contact[0], expected)
    # the 1 x 0.6 x 0.75 m table turned 90 degrees about z, centred at TABLE_T
    assert_close(first.support["size"], np.array([0.6, 1.0, 0.75]), 1e-6, "table size")
    assert_close(first.support["centre"], TABLE_T, 1e-6, "table centre")
    assert first.object_source.endswith("mug.ply") and first.meta["subject_mesh"].endswith(
        "s1.ply")


def test_official_split():
    assert [grab_split(n) for n in ("mug", "toothpaste", "fryingpan", "hand", "banana")] == [
        "test", "test", "validation", "validation", "train"]


def test_convert_grab_writes_files_per_split(grab_root, model_dir, tmp_path):
    assert [p.stem for p in list_grab_sequences(grab_root)] == [
        "mug_drink_1", "toothbrush_brush_1", "cubesmall_lift"]
    summary = convert_grab(grab_root, model_dir, tmp_path / "mnet", kind="mnet", progress=False)
    assert summary["sequences"] == 3 and summary["converted"] == 2 and summary["skipped"] == 1
    assert summary["files"] == {"train": 0, "validation": 1, "test": 1}
    assert summary["frames"] == 18
    loaded = load_sequence(tmp_path / "mnet/test/s1_mug_drink_1_31.npz")
    assert loaded.meta["source_frames"] == MNET_FRAMES and loaded.split == "test"
    assert (tmp_path / "mnet/validation/s1_toothbrush_brush_1_31.npz").is_file()
    summary = convert_grab(grab_root, model_dir, tmp_path / "gnet", stride=10, progress=False)
    assert summary["files"] == {"train": 0, "validation": 4, "test": 4}
    names = sorted(p.name for p in (tmp_path / "gnet/test").iterdir())
    assert names == sorted(f"s1_mug_drink_1_{t}.npz" for t in GNET_FRAMES[::10])


# --- errors ----------------------------------------------------------------------------------
@pytest.fixture
def small_root(tmp_path, arrays):
    return _make_grab(tmp_path / "GRAB", arrays)


def test_root_without_grab_or_tools(tmp_path, model_dir):
    (tmp_path / "tools").mkdir()
    with pytest.raises(FileNotFoundError, match="has no grab/ folder"):
        convert_grab(tmp_path, model_dir, tmp_path / "out", progress=False)
    with pytest.raises(FileNotFoundError, match="has no grab/ or tools/ folder"):
        list_grab_sequences(tmp_path / "nowhere")


def test_missing_meshes(small_root, model_dir, tmp_path):
    npz = small_root / "grab/s1/mug_drink_1.npz"
    (small_root / "tools/object_meshes/contact_meshes/mug.ply").unlink()
    with pytest.raises(FileNotFoundError, match="object mesh of 'mug'.*object_meshes"):
        read_grab_sequence(npz, small_root, model_dir)
    with pytest.raises(FileNotFoundError, match="object mesh of 'mug'"):
        convert_grab(small_root, model_dir, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()  # checked before anything is written
    shutil.rmtree(small_root / "tools/subject_meshes")
    with pytest.raises(FileNotFoundError, match="subject mesh of s1.*subject_meshes"):
        read_grab_sequence(npz, small_root, model_dir)


def test_malformed_npz(small_root, model_dir, arrays):
    npz = small_root / "grab/s1/mug_drink_1.npz"
    _write_sequence(small_root, "s1", "mug_drink_1", 10, len(arrays["v_template"]), 0,
                    drop=("contact",))
    with pytest.raises(ValueError, match=r"missing keys \['contact'\]"):
        read_grab_sequence(npz, small_root, model_dir)
    _write_sequence(small_root, "s1", "mug_drink_1", 10, len(arrays["v_template"]), 0,
                    drop=("body.params.body_pose",))
    with pytest.raises(ValueError, match=r"malformed GRAB sequence, missing \['body.params"):
        read_grab_sequence(npz, small_root, model_dir)


def test_missing_smplx_model_and_wrong_template(small_root, model_dir, arrays, tmp_path):
    npz = small_root / "grab/s1/mug_drink_1.npz"
    with pytest.raises(FileNotFoundError, match="SMPL-X model file not found.*SMPLX_MALE"):
        read_grab_sequence(npz, small_root, tmp_path / "empty")
    _export(small_root / "tools/subject_meshes/male/s1.ply", arrays["v_template"][:-3],
            np.zeros((1, 3), np.int64))
    with pytest.raises(ValueError, match="subject mesh .* has 3327 vertices"):
        read_grab_sequence(npz, small_root, model_dir)


def test_convert_grab_leaves_no_partial_sequence(grab_root, model_dir, tmp_path, monkeypatch):
    """A write failing half-way through a sequence removes that sequence's files."""
    import goalgrasp.data.grab.convert as grab_module

    calls, real = [], grab_module.save_sequence

    def failing(path, seq):
        calls.append(path)
        if len(calls) == 3:
            raise OSError("disk full")
        return real(path, seq)

    monkeypatch.setattr(grab_module, "save_sequence", failing)
    with pytest.raises(OSError, match="disk full"):
        convert_grab(grab_root, model_dir, tmp_path / "out", stride=10, progress=False)
    assert len(calls) == 3 and not list((tmp_path / "out").rglob("*.npz"))
    with pytest.raises(ValueError, match="stride must be a positive int"):
        convert_grab(grab_root, model_dir, tmp_path / "out", stride=0, progress=False)

"""The sequence file format: round trips, atomic and deterministic writes, validation errors."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from goalgrasp.data import (
    SCHEMA_VERSION,
    Sequence,
    load_sequence,
    resolve_object,
    save_sequence,
)
from goalgrasp.objects import GSO_DIR_ENV

J, K = 76, 99


def make_sequence(frames: int = 40, seed: int = 0, **overrides) -> Sequence:
    rng = np.random.default_rng(seed)
    rotations = Rotation.random(frames * J, random_state=seed).as_matrix()
    pose = np.tile(np.eye(4), (frames, 1, 1))
    pose[:, :3, :3] = Rotation.random(frames, random_state=seed + 1).as_matrix()
    pose[:, :3, 3] = rng.normal(size=(frames, 3))
    fields = dict(
        fps=30.0,
        body_model="anny",
        shape=rng.uniform(size=6),
        rotations=rotations.reshape(frames, J, 3, 3),
        translation=rng.normal(size=(frames, 3)),
        object_source="builtin:mug",
        object_name="mug",
        object_pose=pose,
        grasp_frame=frames - 1,
        contact=rng.uniform(size=(frames, K)) < 0.2,
        support={"centre": [0.1, 0.2, 0.4], "size": [1.2, 0.8, 0.8]},
        split="validation",
        meta={"seed": [3, 7], "generator": "test-1", "metrics": {"penetration_mm": 1.5}},
    )
    fields.update(overrides)
    return Sequence(**fields)


def assert_same(a: Sequence, b: Sequence) -> None:
    for key in ("fps", "body_model", "object_source", "object_name", "grasp_frame", "split",
                "meta"):
        assert getattr(a, key) == getattr(b, key), key
    for key in ("shape", "rotations", "translation", "object_pose", "contact"):
        x, y = getattr(a, key), getattr(b, key)
        if x is None or y is None:
            assert x is None and y is None, key
            continue
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), key
    if a.support is None or b.support is None:
        assert a.support is None and b.support is None
    else:
        for key in ("centre", "size"):
            assert np.array_equal(a.support[key], b.support[key])


@pytest.mark.parametrize("frames", [1, 40])
def test_round_trip(tmp_path: Path, frames: int):
    seq = make_sequence(frames, grasp_frame=0 if frames == 1 else 25)
    path = save_sequence(tmp_path / "seq.npz", seq)
    back = load_sequence(path)
    assert_same(seq, back)
    assert back.num_frames == frames and back.num_joints == J
    for key in ("shape", "rotations", "translation", "object_pose"):
        assert getattr(back, key).dtype == np.float32
    assert back.contact.dtype == np.bool_
    assert back.support["centre"].dtype == np.float32
    assert back.meta == {"seed": [3, 7], "generator": "test-1",
                         "metrics": {"penetration_mm": 1.5}}
    with np.load(path) as raw:  # a plain npz, no pickles
        assert int(raw["schema_version"]) == SCHEMA_VERSION


def test_round_trip_without_optional_fields(tmp_path: Path):
    seq = make_sequence(5, contact=None, support=None, meta={}, split="train", grasp_frame=2)
    back = load_sequence(save_sequence(tmp_path / "seq.npz", seq))
    assert_same(seq, back)
    assert back.contact is None and back.support is None


def test_smplx_and_numpy_meta(tmp_path: Path):
    frames = 3
    rotations = np.tile(np.eye(3), (frames, 55, 1, 1))
    seq = make_sequence(frames, body_model="smplx", shape=np.zeros(10), rotations=rotations,
                        meta={"seed": np.int64(4), "errors": np.array([1.0, 2.0])})
    back = load_sequence(save_sequence(tmp_path / "s.npz", seq))
    assert back.body_model == "smplx" and back.shape.shape == (10,)
    assert back.meta == {"seed": 4, "errors": [1.0, 2.0]}


def test_atomic_write_replaces_whole_and_leaves_no_temp(tmp_path: Path):
    path = tmp_path / "seq.npz"
    path.write_bytes(b"x" * 1_000_000)  # a larger old file
    save_sequence(path, make_sequence(2))
    assert os.listdir(tmp_path) == ["seq.npz"]
    assert path.stat().st_size < 1_000_000
    assert_same(load_sequence(path), make_sequence(2))
    save_sequence(path, make_sequence(40))
    assert os.listdir(tmp_path) == ["seq.npz"]
    assert load_sequence(path).num_frames == 40


def test_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch):
    path = tmp_path / "seq.npz"
    save_sequence(path, make_sequence(2))
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        save_sequence(path, make_sequence(40))
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["seq.npz"]


def test_deterministic_bytes(tmp_path: Path):
    a = save_sequence(tmp_path / "a.npz", make_sequence(10))
    seq = make_sequence(10)
    seq.meta = {"metrics": {"penetration_mm": 1.5}, "generator": "test-1", "seed": [3, 7]}
    seq.rotations = seq.rotations.astype(np.float64)  # converted back to float32 on save
    os.utime(a, (0, 0))
    b = save_sequence(tmp_path / "b.npz", seq)
    assert a.read_bytes() == b.read_bytes()
    c = save_sequence(tmp_path / "c.npz", make_sequence(10, grasp_frame=3))
    assert c.read_bytes() != a.read_bytes()


def test_save_refuses_invalid(tmp_path: Path):
    with pytest.raises(ValueError, match="grasp_frame 5 is outside 0..4"):
        save_sequence(tmp_path / "bad.npz", make_sequence(5, grasp_frame=5))
    assert os.listdir(tmp_path) == []


def test_missing_file(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_sequence(tmp_path / "nope.npz")


def _rewrite(path: Path, change) -> None:
    with np.load(path) as raw:
        data = dict(raw)
    change(data)
    with open(path, "wb") as fh:
        np.savez(fh, **data)


def _set(key, value):
    def change(data):
        data[key] = value
    return change


def _nan_at(key, index):
    def change(data):
        data[key] = data[key].copy()
        data[key][index] = np.nan
    return change


def _drop(*keys):
    def change(data):
        for key in keys:
            del data[key]
    return change


def _rotations_scaled(data):
    data["rotations"] = data["rotations"] * 2.0


CORRUPTIONS = [
    (_drop("meta", "split"), r"missing keys \['split', 'meta'\]"),
    (_set("schema_version", np.array(99)), "unknown schema_version 99; this goalgrasp reads"),
    (_set("translation", np.zeros((39, 3), np.float32)), "translation has 39 frames, "
     "rotations has 40"),
    (_set("object_pose", np.tile(np.eye(4, dtype=np.float32), (41, 1, 1))),
     "object_pose has 41 frames, rotations has 40"),
    (_set("contact", np.zeros((12, K), bool)), "contact has 12 frames, rotations has 40"),
    (_set("translation", np.zeros((40, 2), np.float32)), r"translation must have shape \(T, 3\)"),
    (_set("rotations", np.tile(np.eye(3, dtype=np.float32), (40, 50, 1, 1))),
     "rotations has J = 50 joints; anny has 76 or 104"),
    (_set("rotations", np.zeros((40, J, 3), np.float32)), r"rotations must have shape "
     r"\(T, J, 3, 3\)"),
    (_set("shape", np.zeros(5, np.float32)), "shape has S = 5 values; anny has 6"),
    (_nan_at("translation", (3, 1)), "translation holds 1 NaN or infinite values"),
    (_nan_at("shape", 2), "shape holds 1 NaN or infinite values"),
    (_nan_at("rotations", (0, 0, 0, 0)), "rotations holds 1 NaN or infinite values"),
    (_set("grasp_frame", np.array(40)), r"grasp_frame 40 is outside 0..39"),
    (_set("grasp_frame", np.array(-1)), r"grasp_frame -1 is outside 0..39"),
    (_rotations_scaled, "rotations are not rotation matrices"),
    (_set("body_model", np.array("mano")), "unknown body_model 'mano'"),
    (_set("split", np.array("dev")), "split must be one of"),
    (_set("meta", np.array("{not json")), "meta is not valid JSON"),
    (_set("meta", np.array("[1, 2]")), "meta must be a dict, got list"),
    (_drop("support_size"), "support_centre and support_size must come together"),
]


@pytest.mark.parametrize("change,message", CORRUPTIONS)
def test_validation_errors(tmp_path: Path, change, message):
    path = save_sequence(tmp_path / "seq.npz", make_sequence(40, grasp_frame=10))
    _rewrite(path, change)
    with pytest.raises(ValueError, match=message) as info:
        load_sequence(path)
    text = str(info.value)
    assert text.startswith(str(path)) and "\n" not in text


def test_not_a_sequence_file(tmp_path: Path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a goalgrasp sequence file"):
        load_sequence(path)


def test_validate_names_the_label():
    seq = make_sequence(4)
    seq.validate()
    seq.translation = seq.translation[:3]
    with pytest.raises(ValueError, match="^mine: translation has 3 frames, rotations has 4$"):
        seq.validate(label="mine")


def test_resolve_builtin():
    obj = resolve_object(make_sequence(1, grasp_frame=0))
    assert obj.name == "mug" and obj.watertight
    with pytest.raises(ValueError, match="unknown built-in object 'spoon'"):
        resolve_object(make_sequence(1, grasp_frame=0, object_source="builtin:spoon"))


def test_resolve_path(tmp_path: Path):
    import trimesh

    mesh_path = tmp_path / "block.ply"
    trimesh.creation.box(extents=(0.05, 0.06, 0.07)).export(mesh_path)
    seq = make_sequence(1, grasp_frame=0, object_source=str(mesh_path), object_name="block")
    obj = resolve_object(seq)
    assert obj.name == "block"
    np.testing.assert_allclose(obj.extents, [0.05, 0.06, 0.07], atol=1e-6)


def test_resolve_gso_errors(tmp_path: Path, monkeypatch):
    monkeypatch.delenv(GSO_DIR_ENV, raising=False)
    seq = make_sequence(1, grasp_frame=0, object_source="gso:5_HTP", object_name="5_HTP")
    with pytest.raises(ValueError, match=f"pass gso_dir=... or set \\${GSO_DIR_ENV}"):
        resolve_object(seq)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_object(seq, gso_dir=tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no mesh for 'gso:5_HTP'"):
        resolve_object(seq, gso_dir=tmp_path)


def test_resolve_gso(gso_dir: Path, monkeypatch):
    seq = make_sequence(1, grasp_frame=0, object_source="gso:5_HTP", object_name="5_HTP")
    obj = resolve_object(seq, gso_dir=gso_dir)
    assert obj.name == "5_HTP"
    assert 0.02 < float(obj.extents.max()) < 0.3
    monkeypatch.setenv(GSO_DIR_ENV, str(gso_dir))
    assert resolve_object(seq).vertices.shape == obj.vertices.shape
